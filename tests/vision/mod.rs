//! Detection, calibration, tracking, sources, the saver and the worker.
mod calib;
mod cli;
mod saver;
mod sim;
mod sources;
mod track;
mod worker;
