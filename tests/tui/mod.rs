//! The console: on the TestBackend, in replay, and in a real terminal (tmux).
mod calibrate;
mod console;
mod e2e;
mod replay;
mod sizes;
