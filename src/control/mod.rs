//! Control: controllers, Riccati design, trajectories, and the servo loop.
pub mod trajectory;
