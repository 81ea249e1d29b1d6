//! What feeds the console, each on its own thread behind a channel: the rig
//! worker (`rig`: telemetry in, commands out, the sweep runner driven from
//! it), the friction sweep itself (`sweep`), the camera pipeline (`camera`,
//! reporting the `vision` values the panes show; a webcam held in `turn`
//! with the strikes and steps),
//! plot exports (`export`), the Calibrate pane's steps (`steps`, which the
//! Vision pane's `L` and `C` start too), the console's run log (`runlog`) and the playback
//! of a recorded session (`replay`). Feeds know nothing of the panes or the
//! app; they speak in `rig::Update`s and take `rig::Request`s.

pub mod camera;
pub mod export;
pub mod replay;
pub mod rig;
pub mod runlog;
pub mod steps;
pub mod strike;
pub mod sweep;
pub mod turn;
pub mod vision;
