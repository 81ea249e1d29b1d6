//! Control: controllers, Riccati design, trajectories, and the servo loop.
pub mod gains;
pub mod kalman;
pub mod lqg;
pub mod lqr;
pub mod metrics;
pub mod pid;
pub mod riccati;
pub mod safety;
pub mod servo;
pub mod tilt;
pub mod trajectory;
