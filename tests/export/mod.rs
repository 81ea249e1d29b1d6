//! Run logs, their export to plots, and what a killed writer leaves.
mod cli;
mod plots;
mod runlog;
mod sweep_kill;
