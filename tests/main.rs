//! The integration suite: one test binary, a module per area. Shared helpers
//! (run the binary, parse its JSON, tmux, a pty emulator, a kill-on-drop
//! child) live in `support`.

mod support;

mod bad_inputs;
mod calibration;
mod cli;
mod contract;
mod control;
mod docs;
mod export;
mod ident;
mod models;
mod profile;
mod rig;
mod roundtrip;
mod tui;
mod vision;
