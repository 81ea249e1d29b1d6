//! ballstriker: a terminal lab console and headless CLI for an automated
//! ping pong ball-striking rig (pan-tilt paddle, spring launcher, webcam).
//!
//! Module map:
pub mod checklist; // the calibration checklist: steps, what each rests on, records, states
pub mod control; // controllers, Riccati design, trajectories, the servo loop
pub mod export; // run logs and plot export (PNG/SVG)
pub mod ident; // friction identification: sweeps, fit, save
pub mod inputs; // guards on user input: echo length, config files, output paths
pub mod logging; // tracing into the run folder (console) or stderr (--log-level)
pub mod model; // pan-tilt dynamics, ball flight, paddle impact
pub mod profile; // rig profiles: load, override, validate
pub mod rig; // the Rig trait, the simulated rig
pub mod signals; // SIGINT, SIGTERM, SIGHUP as a flag the run loops poll
pub mod sim; // the simulated world: its truth, its cameras, the scorers against it
pub mod strike; // the strike: planner, sequence, feedback
pub mod tui; // the interactive console
pub mod vision; // frame sources, ball detector, calibration, tracking
