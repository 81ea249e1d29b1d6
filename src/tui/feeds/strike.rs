//! The strike in the console: the library's [`Sequence`] run by the rig
//! worker against the rig it owns, fed the rig's telemetry and the strike
//! camera's frames as the rig's clock passes them. The console's pane only
//! starts, watches and cancels it.

use crate::rig::{Command, Telemetry};
use crate::strike::camera::StrikeCamera;
use crate::strike::run::{feed_frames, feed_telemetry};
use crate::strike::sequence::{AbortReason, Sequence, StrikeRecord, StrikeState as SeqState};
use crate::strike::{Corrections, SwingPlan, TiltChoice};
use crate::vision::VisionError;

/// Why no strike could be set up.
#[derive(Debug, thiserror::Error)]
pub enum StrikeSetupError {
    #[error("this rig has no strike camera (the simulated rig's is the one wired so far)")]
    NoStrikeCamera,
    #[error(transparent)]
    Plan(#[from] crate::strike::PlanError),
    #[error(transparent)]
    Camera(#[from] VisionError),
}

/// Builds a strike for a target with the learned corrections, or says why not.
pub type StrikeFactory = Box<
    dyn Fn(f64, Corrections) -> Result<(Sequence, Box<dyn StrikeCamera + Send>), StrikeSetupError>
        + Send,
>;

/// What the pane is told as the strike goes.
#[derive(Debug, Clone, PartialEq)]
pub struct StrikeUpdate {
    pub state: SeqState,
    pub choice: TiltChoice,
    pub plan: Option<SwingPlan>,
    pub record: StrikeRecord,
    pub finished: bool,
}

/// A strike in progress in the rig worker.
pub struct ConsoleStrike {
    seq: Sequence,
    camera: Box<dyn StrikeCamera + Send>,
    obs: Vec<crate::strike::sequence::Observation>,
    last: Option<(SeqState, bool, bool)>,
}

impl ConsoleStrike {
    /// Start: the commands that arm the rig and set the face.
    pub fn start(
        mut seq: Sequence,
        camera: Box<dyn StrikeCamera + Send>,
        now_s: f64,
    ) -> (Self, Vec<Command>) {
        let cmds = seq.start(now_s);
        (
            Self {
                seq,
                camera,
                obs: Vec::new(),
                last: None,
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

    /// The clock moved: new frames, timeouts.
    pub fn poll(&mut self, now_s: f64) -> Vec<Command> {
        let mut cmds = match feed_frames(&mut self.seq, self.camera.as_mut(), &mut self.obs, now_s)
        {
            Ok(c) => c,
            Err(e) => {
                return self
                    .seq
                    .abort(AbortReason::NoFit(format!("the camera failed: {e}")), now_s)
            }
        };
        cmds.extend(self.seq.tick(now_s));
        cmds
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
        })
    }
}

/// Strikes on the simulated rig: each with the world's camera rendering
/// the launch and the profile's detector finding the ball.
pub fn sim_factory(
    p: crate::profile::Profile,
    world: std::sync::Arc<crate::rig::world::World>,
    seed: u64,
) -> StrikeFactory {
    use crate::strike::camera::SimStrikeCamera;
    use crate::strike::sequence::SequenceConfig;
    let count = std::sync::atomic::AtomicU64::new(0);
    Box::new(move |target_m, corrections| {
        let n = count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let seq = Sequence::new(&p, SequenceConfig::from_profile(&p), target_m, corrections)?;
        let cam = SimStrikeCamera::new(&p, world.clone(), true, seed.wrapping_add(n))?;
        Ok((seq, Box::new(cam) as Box<dyn StrikeCamera + Send>))
    })
}
