//! Controllers, Riccati design and the servo loop.
mod design;
mod loops;
mod servo;
