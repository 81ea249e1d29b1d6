//! The physics and closed-loop commands through the real binary.
mod physics;
mod servo;
