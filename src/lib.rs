//! ballstriker: a terminal lab console and headless CLI for an automated
//! ping pong ball-striking rig (pan-tilt paddle, spring launcher, webcam).
//!
//! Module map:
pub mod control; // controllers, Riccati design, trajectories, the servo loop
pub mod model; // pan-tilt dynamics, ball flight, paddle impact
pub mod profile; // rig profiles: load, override, validate
pub mod rig; // the Rig trait, the simulated rig
