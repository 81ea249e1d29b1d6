//! The strike in the console: the library's [`Sequence`] run by the rig
//! worker against the rig it owns, fed the rig's telemetry and the strike
//! camera's frames as the rig's clock passes them. The console's pane only
//! starts, watches and cancels it.

use crate::rig::{Command, HostClock, Telemetry};
use crate::strike::camera::{Recorded, StrikeCamera};
use crate::strike::live_camera::{LiveInput, LiveStrikeCamera};
use crate::strike::run::{feed_frames, feed_telemetry};
use crate::strike::sequence::{
    AbortReason, Sequence, StrikeRecord, StrikeState as SeqState, TypedLanding,
};
use crate::strike::{Corrections, SwingPlan, TiltChoice};
use crate::vision::VisionError;

/// Why no strike could be set up.
#[derive(Debug, thiserror::Error)]
pub enum StrikeSetupError {
    #[error("this rig has no strike camera: {}", NO_CAMERA_HINT)]
    NoStrikeCamera,
    #[error("two cameras are for the simulated rig (its world has the second camera); this rig has one live camera")]
    TwoCamerasNeedSim,
    #[error(transparent)]
    Plan(#[from] crate::strike::PlanError),
    #[error(transparent)]
    Camera(#[from] VisionError),
}

/// How a console on a rig that is not simulated is given its strike camera.
pub const NO_CAMERA_HINT: &str = "start the console with --camera-dir DIR (a folder another program writes frames into, e.g. `emulate --camera-dir`) or --device /dev/videoN (a webcam)";

/// What the console's strikes see with, as the pane shows it.
#[derive(Debug, Clone, PartialEq)]
pub enum StrikeCameras {
    /// The simulated world's cameras; `second`: the profile has a
    /// `[camera2]`, so a strike may use both.
    Simulated { second: bool },
    /// A live camera on a rig that is not simulated (its description).
    Live(String),
    /// A rig that is not simulated and was given no camera.
    Missing,
}

/// What one strike is asked for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrikeOrder {
    pub target_m: f64,
    pub corrections: Corrections,
    /// Both simulated cameras (`[camera]` and `[camera2]`): the planner
    /// uses the second's reading of the radial offset.
    pub two_cameras: bool,
}

/// Where a strike's landing comes from besides the technician's prompt:
/// asked while the strike awaits its landing (none: the prompt asks).
pub type LandingSource = Box<dyn FnMut() -> Option<TypedLanding> + Send>;

/// A strike set up: its sequence, its camera, and where its landing comes from.
pub struct StrikeSetup {
    pub seq: Sequence,
    pub camera: Box<dyn StrikeCamera + Send>,
    pub landing: Option<LandingSource>,
}

/// Builds a strike for an order, or says why not.
pub type StrikeFactory = Box<dyn Fn(StrikeOrder) -> Result<StrikeSetup, StrikeSetupError> + Send>;

/// What the pane is told as the strike goes.
#[derive(Debug, Clone, PartialEq)]
pub struct StrikeUpdate {
    pub state: SeqState,
    pub choice: TiltChoice,
    pub plan: Option<SwingPlan>,
    pub record: StrikeRecord,
    pub finished: bool,
    /// The strike used both simulated cameras.
    pub two_cameras: bool,
}

impl From<&crate::export::session::StrikeStep> for StrikeUpdate {
    /// A recorded step as the pane was told it (a replay's).
    fn from(s: &crate::export::session::StrikeStep) -> Self {
        Self {
            state: s.state,
            choice: s.choice,
            plan: s.plan,
            record: s.record.clone(),
            finished: s.finished,
            two_cameras: s.two_cameras,
        }
    }
}

/// A strike in progress in the rig worker.
pub struct ConsoleStrike {
    seq: Sequence,
    camera: Box<dyn StrikeCamera + Send>,
    landing: Option<LandingSource>,
    obs: Vec<crate::strike::sequence::Observation>,
    last: Option<(SeqState, bool, bool)>,
    two_cameras: bool,
}

impl ConsoleStrike {
    /// Start: the commands that arm the rig and set the face.
    pub fn start(setup: StrikeSetup, two_cameras: bool, now_s: f64) -> (Self, Vec<Command>) {
        let StrikeSetup {
            mut seq,
            camera,
            landing,
        } = setup;
        let cmds = seq.start(now_s);
        (
            Self {
                seq,
                camera,
                landing,
                obs: Vec::new(),
                last: None,
                two_cameras,
            },
            cmds,
        )
    }

    pub fn is_finished(&self) -> bool {
        self.seq.is_finished()
    }

    /// One telemetry message from the rig.
    pub fn feed(&mut self, t: &Telemetry, now_s: f64) -> Result<Vec<Command>, VisionError> {
        feed_telemetry(&mut self.seq, self.camera.as_mut(), t, now_s)
    }

    /// The clock moved: new frames (each batch also handed to `record`:
    /// the camera, 1 or 2, and its frames), timeouts.
    pub fn poll(
        &mut self,
        now_s: f64,
        record: &mut dyn FnMut(u8, &[crate::strike::sequence::Observation]),
    ) -> Vec<Command> {
        let mut camera = Recorded::new(
            self.camera.as_mut(),
            Box::new(|cam, frames| record(cam, frames)),
        );
        let mut cmds = match feed_frames(&mut self.seq, &mut camera, &mut self.obs, now_s) {
            Ok(c) => c,
            Err(e) => {
                return self
                    .seq
                    .abort(AbortReason::NoFit(format!("the camera failed: {e}")), now_s)
            }
        };
        if self.seq.awaits_landing() {
            if let Some(l) = self.landing.as_mut().and_then(|src| src()) {
                cmds.extend(self.seq.landing_typed(l, now_s));
            }
        }
        cmds.extend(self.seq.tick(now_s));
        cmds
    }

    /// The landing typed at the console's prompt for this strike.
    pub fn landing_typed(&mut self, landing: TypedLanding, now_s: f64) -> Vec<Command> {
        self.seq.landing_typed(landing, now_s)
    }

    /// Stop it (the operator, an e-stop, the console closing).
    pub fn abort(&mut self, reason: AbortReason, now_s: f64) -> Vec<Command> {
        self.seq.abort(reason, now_s)
    }

    /// The update to send when something the pane shows changed.
    pub fn update_if_changed(&mut self) -> Option<StrikeUpdate> {
        let r = self.seq.record();
        let key = (self.seq.state(), r.plan.is_some(), r.landing_m.is_some());
        if self.last == Some(key) {
            return None;
        }
        self.last = Some(key);
        Some(StrikeUpdate {
            state: self.seq.state(),
            choice: *self.seq.tilt_choice(),
            plan: r.plan,
            record: r.clone(),
            finished: self.seq.is_finished(),
            two_cameras: self.two_cameras,
        })
    }
}

/// Strikes on a rig that is not simulated, with the live camera the CLI's
/// `strike --camera-dir DIR | --device /dev/videoN` uses, opened afresh for
/// each strike (a folder's earlier files are not taken) on the rig's clock
/// (`clock`: `Rig::host_clock`), the swing started `command_lead_s` ahead
/// (`Rig::command_lead_s`). With `background` the adaptive detector runs
/// on it, else the report's fixed threshold. With `turn` (a webcam the
/// Vision pane's feed also shows) each strike takes its turn with the
/// camera before opening it and gives it back when its camera is dropped.
pub fn live_factory(
    p: crate::profile::Profile,
    input: LiveInput,
    clock: HostClock,
    command_lead_s: f64,
    background: Option<crate::vision::detect::BackgroundModel>,
    turn: Option<super::turn::CameraTurn>,
) -> StrikeFactory {
    use crate::strike::sequence::SequenceConfig;
    Box::new(move |order: StrikeOrder| {
        if order.two_cameras {
            return Err(StrikeSetupError::TwoCamerasNeedSim);
        }
        let cfg = SequenceConfig {
            start_lead_s: command_lead_s,
            ..SequenceConfig::from_profile(&p)
        };
        let seq = Sequence::new(&p, cfg, order.target_m, order.corrections)?;
        let held = turn.as_ref().map(|t| t.take(super::turn::TURN_WAIT));
        let cam =
            LiveStrikeCamera::open_with(&p, input.clone(), clock.clone(), background.clone())?;
        let camera: Box<dyn StrikeCamera + Send> = match held {
            Some(t) => Box::new(super::turn::WithTurn::new(cam, t)),
            None => Box::new(cam),
        };
        Ok(StrikeSetup {
            seq,
            camera,
            landing: None,
        })
    })
}
