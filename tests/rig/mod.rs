//! The simulated rig in process and the serial rig over a pty.
mod serial;
mod sim;
