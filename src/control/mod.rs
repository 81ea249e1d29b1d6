//! Control: controllers, Riccati design, trajectories, and the servo loop.
pub mod trajectory;
pub mod riccati;
pub mod lqr;
pub mod kalman;
pub mod pid;
pub mod lqg;
pub mod metrics;
pub mod safety;
pub mod servo;
