//! The simulated rig in process, the serial rig over a pty, and a fake board.
mod fake_board;
mod serial;
mod sim;
