//! Physical models: the pan-tilt dynamics, the ball's drag flight and the paddle impact.
pub mod ball;
pub mod dynamics;
pub mod impact;
pub mod struck_flight;
pub mod validation;
