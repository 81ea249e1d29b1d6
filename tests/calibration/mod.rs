//! The calibrations against the simulated world's truth.
mod coverage;
