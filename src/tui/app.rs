//! The console's state and the one place it changes: `App::apply(Action)` for
//! what the operator asks and `App::ingest(Update)` for what the rig and the
//! workers report. Rig commands leave through the rig worker's request
//! channel; nothing here blocks or does terminal I/O, so every pane renders
//! from `&State` and tests drive the whole console with key sequences.

use super::action::{Action, PaneId};
use super::friction::{FrictionFit, FrictionPoint, SweepPhase, SweepPlan, SweepStatus};
use super::keymap::{Keymap, Mode};
use super::replay::{ReplayControl, ReplayStatus, READ_ONLY};
use super::series::{AxisSeries, Channel};
use super::vision::{Bitmap, LaunchFit, TrackPoint, VisionStats, VisionUpdate};
use super::worker::{Request, Update};
use crate::model::ball::BallModel;
use crate::profile::{LoadedProfile, Profile};
use crate::rig::{AxisId, BallEvent, Command, ControllerKind, GainSet, Health, Trip};
use crossbeam_channel::Sender;
use crossterm::event::KeyEvent;
use std::path::PathBuf;
use std::sync::Arc;

/// Chart time windows the zoom keys step through, seconds.
pub const WINDOWS_S: [f64; 8] = [0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0];
/// How long the encoder charts keep data.
pub const RETENTION_S: f64 = 60.0;
/// Step sizes the `<` / `>` keys step through, rad.
pub const STEP_SIZES_RAD: [f64; 6] = [0.01, 0.05, 0.1, 0.2, 0.5, 1.0];

/// What the console says when a replay reaches the end of its recording.
const END_OF_REPLAY: &str = "end of the recording: Home or 0 plays it again, , goes back 5 s";

/// How serious a status-line message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Ok,
    Warn,
    Error,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    pub text: String,
    pub level: Level,
}

/// A yes/no question the console is waiting on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Confirm {
    Quit,
    SaveGains,
    SaveFriction,
}

impl Confirm {
    pub fn question(self) -> &'static str {
        match self {
            Confirm::Quit => "The rig is armed. Disarm and quit?",
            Confirm::SaveGains => "Write the live gains into the profile file?",
            Confirm::SaveFriction => "Write the fitted friction into the profile file?",
        }
    }
}

/// Which value a text entry is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputTarget {
    SetPoint(AxisId),
    Friction(FrictionField),
    Gain(GainField),
    Strike(StrikeField),
}

/// A value being typed.
#[derive(Debug, Clone, PartialEq)]
pub struct TextInput {
    pub target: InputTarget,
    pub buffer: String,
    /// Why the last commit was rejected.
    pub error: Option<String>,
}

/// Everything the status bar shows.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StatusInfo {
    pub rig_name: String,
    pub health: Health,
    pub armed: bool,
    /// A latched e-stop or trip (cleared when the loop reports it clear).
    pub latched: Option<Trip>,
    /// The rig worker said the rig is gone.
    pub rig_gone: Option<String>,
    pub profile_label: String,
    pub log_path: Option<PathBuf>,
    /// Rig time of the newest sample.
    pub rig_t_s: f64,
    /// What each axis is doing, from the newest sample.
    pub modes: [crate::rig::AxisMode; 2],
}

// ------------------------------------------------------------------ encoders

#[derive(Debug, Clone)]
pub struct EncodersState {
    pub series: AxisSeries,
    pub paused: bool,
    /// Samples not shown because the charts were paused.
    pub skipped: u64,
    pub window_index: usize,
    pub autoscale: bool,
    /// Y ranges frozen when autoscale was turned off: [axis][chart].
    pub fixed_ranges: [[Option<(f64, f64)>; 3]; 2],
    pub axis: AxisId,
    pub step_index: usize,
    pub controller: [ControllerKind; 2],
}

impl EncodersState {
    pub fn window_s(&self) -> f64 {
        WINDOWS_S[self.window_index.min(WINDOWS_S.len() - 1)]
    }
    pub fn step_size_rad(&self) -> f64 {
        STEP_SIZES_RAD[self.step_index.min(STEP_SIZES_RAD.len() - 1)]
    }
    /// The time span the charts show.
    pub fn view_span(&self) -> (f64, f64) {
        let t1 = self.series.latest_t_s().unwrap_or(0.0);
        (t1 - self.window_s(), t1)
    }
}

// -------------------------------------------------------------------- vision

#[derive(Debug, Clone, Default)]
pub struct VisionState {
    pub source: Option<String>,
    pub stats: Option<VisionStats>,
    pub preview: Option<Bitmap>,
    pub track: Vec<TrackPoint>,
    pub fit: Option<LaunchFit>,
    pub error: Option<String>,
}

// ------------------------------------------------------------------ friction

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrictionField {
    Axis,
    MinVoltage,
    MaxVoltage,
    Steps,
}

impl FrictionField {
    pub const ALL: [FrictionField; 4] = [
        FrictionField::Axis,
        FrictionField::MinVoltage,
        FrictionField::MaxVoltage,
        FrictionField::Steps,
    ];
    pub fn label(self) -> &'static str {
        match self {
            FrictionField::Axis => "axis",
            FrictionField::MinVoltage => "lowest |V|",
            FrictionField::MaxVoltage => "highest |V|",
            FrictionField::Steps => "steps",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct FrictionState {
    pub axis: AxisId,
    pub v_min_v: f64,
    pub v_max_v: f64,
    pub steps: usize,
    pub selected: usize,
    pub status: Option<SweepStatus>,
    pub points: Vec<FrictionPoint>,
    /// The fit shown (the last finished sweep's).
    pub fit: Option<FrictionFit>,
    pub saved: bool,
}

impl FrictionState {
    pub fn running(&self) -> bool {
        self.status
            .as_ref()
            .is_some_and(|s| s.phase == SweepPhase::Running)
    }
    pub fn field(&self) -> FrictionField {
        FrictionField::ALL[self.selected.min(FrictionField::ALL.len() - 1)]
    }
    /// The ident module's default plan for an axis: (lowest, highest, steps).
    pub fn default_range(p: &Profile, axis: AxisId) -> (f64, f64, usize) {
        let cfg = crate::ident::sweep::SweepConfig::for_axis(axis, p);
        let lo = cfg.voltages_v.first().copied().unwrap_or(1.0);
        let hi = cfg.voltages_v.last().copied().unwrap_or(lo);
        (round2(lo), round2(hi), cfg.voltages_v.len().max(3))
    }
}

fn round2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

// --------------------------------------------------------------------- gains

/// One editable gain or weight.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GainField {
    Kp(usize),
    Ki(usize),
    Kd(usize),
    DerivativePole(usize),
    IntegratorLimit(usize),
    LqrQPosition,
    LqrQVelocity,
    LqrRTorque,
    KalmanProcess,
    KalmanMeasurement,
}

impl GainField {
    pub const ALL: [GainField; 15] = [
        GainField::Kp(0),
        GainField::Ki(0),
        GainField::Kd(0),
        GainField::DerivativePole(0),
        GainField::IntegratorLimit(0),
        GainField::Kp(1),
        GainField::Ki(1),
        GainField::Kd(1),
        GainField::DerivativePole(1),
        GainField::IntegratorLimit(1),
        GainField::LqrQPosition,
        GainField::LqrQVelocity,
        GainField::LqrRTorque,
        GainField::KalmanProcess,
        GainField::KalmanMeasurement,
    ];

    /// Group heading, name and unit.
    pub fn describe(self) -> (&'static str, &'static str, &'static str) {
        let axis = |i: usize| if i == 0 { "pan PID" } else { "tilt PID" };
        match self {
            GainField::Kp(i) => (axis(i), "kp", "N·m/rad"),
            GainField::Ki(i) => (axis(i), "ki", "N·m/(rad·s)"),
            GainField::Kd(i) => (axis(i), "kd", "N·m·s/rad"),
            GainField::DerivativePole(i) => (axis(i), "derivative pole", "rad/s"),
            GainField::IntegratorLimit(i) => (axis(i), "integrator limit", "N·m"),
            GainField::LqrQPosition => ("pan LQR", "q position", ""),
            GainField::LqrQVelocity => ("pan LQR", "q velocity", ""),
            GainField::LqrRTorque => ("pan LQR", "r torque", ""),
            GainField::KalmanProcess => ("pan Kalman", "process σ", "N·m"),
            GainField::KalmanMeasurement => ("pan Kalman", "measurement σ", "rad"),
        }
    }

    /// Where the value lives in a profile: table path and key.
    pub fn profile_key(self) -> (&'static str, &'static str) {
        let pid = |i: usize| {
            if i == 0 {
                "control.pid_pan"
            } else {
                "control.pid_tilt"
            }
        };
        match self {
            GainField::Kp(i) => (pid(i), "kp_nm_per_rad"),
            GainField::Ki(i) => (pid(i), "ki_nm_per_rad_s"),
            GainField::Kd(i) => (pid(i), "kd_nm_s_per_rad"),
            GainField::DerivativePole(i) => (pid(i), "derivative_pole_rad_s"),
            GainField::IntegratorLimit(i) => (pid(i), "integrator_limit_nm"),
            GainField::LqrQPosition => ("control.lqr_pan", "q_position"),
            GainField::LqrQVelocity => ("control.lqr_pan", "q_velocity"),
            GainField::LqrRTorque => ("control.lqr_pan", "r_torque"),
            GainField::KalmanProcess => ("control.kalman_pan", "process_torque_sigma_nm"),
            GainField::KalmanMeasurement => ("control.kalman_pan", "measurement_sigma_rad"),
        }
    }

    pub fn get(self, g: &GainSet) -> f64 {
        match self {
            GainField::Kp(i) => g.pid[i.min(1)].kp_nm_per_rad,
            GainField::Ki(i) => g.pid[i.min(1)].ki_nm_per_rad_s,
            GainField::Kd(i) => g.pid[i.min(1)].kd_nm_s_per_rad,
            GainField::DerivativePole(i) => g.pid[i.min(1)].derivative_pole_rad_s,
            GainField::IntegratorLimit(i) => g.pid[i.min(1)].integrator_limit_nm,
            GainField::LqrQPosition => g.lqr_pan.q_position,
            GainField::LqrQVelocity => g.lqr_pan.q_velocity,
            GainField::LqrRTorque => g.lqr_pan.r_torque,
            GainField::KalmanProcess => g.kalman_pan.process_torque_sigma_nm,
            GainField::KalmanMeasurement => g.kalman_pan.measurement_sigma_rad,
        }
    }

    pub fn set(self, g: &mut GainSet, v: f64) {
        match self {
            GainField::Kp(i) => g.pid[i.min(1)].kp_nm_per_rad = v,
            GainField::Ki(i) => g.pid[i.min(1)].ki_nm_per_rad_s = v,
            GainField::Kd(i) => g.pid[i.min(1)].kd_nm_s_per_rad = v,
            GainField::DerivativePole(i) => g.pid[i.min(1)].derivative_pole_rad_s = v,
            GainField::IntegratorLimit(i) => g.pid[i.min(1)].integrator_limit_nm = v,
            GainField::LqrQPosition => g.lqr_pan.q_position = v,
            GainField::LqrQVelocity => g.lqr_pan.q_velocity = v,
            GainField::LqrRTorque => g.lqr_pan.r_torque = v,
            GainField::KalmanProcess => g.kalman_pan.process_torque_sigma_nm = v,
            GainField::KalmanMeasurement => g.kalman_pan.measurement_sigma_rad = v,
        }
    }

    /// The value's own rule (the design check comes after).
    pub fn check(self, v: f64) -> Result<(), String> {
        if !v.is_finite() {
            return Err(format!("{v} is not a finite number"));
        }
        let strictly = matches!(
            self,
            GainField::DerivativePole(_)
                | GainField::LqrRTorque
                | GainField::KalmanProcess
                | GainField::KalmanMeasurement
        );
        if strictly && v <= 0.0 {
            return Err(format!("must be positive, got {v}"));
        }
        if v < 0.0 {
            return Err(format!("must be zero or positive, got {v}"));
        }
        Ok(())
    }

    /// Is this a weight of the pan LQG design (so a change needs a new Riccati solution)?
    pub fn is_lqg(self) -> bool {
        matches!(
            self,
            GainField::LqrQPosition
                | GainField::LqrQVelocity
                | GainField::LqrRTorque
                | GainField::KalmanProcess
                | GainField::KalmanMeasurement
        )
    }
}

/// The gains an LQG design produced, for display.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignSummary {
    /// Named values, e.g. ("K position", 250.0).
    pub values: Vec<(String, f64)>,
}

/// Designs the pan LQG for a gain set: the resulting gains, or why it failed.
pub type Designer = Arc<dyn Fn(&Profile, &GainSet) -> Result<DesignSummary, String> + Send + Sync>;

#[derive(Debug, Clone, PartialEq)]
pub struct GainsState {
    pub selected: usize,
    /// Being edited, not yet in the loop.
    pub draft: GainSet,
    /// Sent to the servo loop last.
    pub applied: GainSet,
    /// The profile's (what saving compares against).
    pub profile: GainSet,
    /// Snapshots (draft, applied) before each change, newest last.
    pub undo: Vec<(GainSet, GainSet)>,
    pub diff: bool,
    /// The draft's LQG design.
    pub design: Result<DesignSummary, String>,
    /// The last rejected value and why.
    pub rejected: Option<String>,
}

impl GainsState {
    pub fn field(&self) -> GainField {
        GainField::ALL[self.selected.min(GainField::ALL.len() - 1)]
    }
    pub fn draft_pending(&self) -> bool {
        self.draft != self.applied
    }
    /// Fields whose live value differs from the profile's: (field, profile, live).
    pub fn diff_rows(&self) -> Vec<(GainField, f64, f64)> {
        GainField::ALL
            .iter()
            .filter_map(|f| {
                let (a, b) = (f.get(&self.profile), f.get(&self.applied));
                (a != b).then_some((*f, a, b))
            })
            .collect()
    }
}

// -------------------------------------------------------------------- strike

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StrikeField {
    TargetDistance,
    ZoneHeight,
}

impl StrikeField {
    pub const ALL: [StrikeField; 2] = [StrikeField::TargetDistance, StrikeField::ZoneHeight];
    pub fn label(self) -> &'static str {
        match self {
            StrikeField::TargetDistance => "target distance (m)",
            StrikeField::ZoneHeight => "strike-zone height (m)",
        }
    }
}

/// One launch test: what was predicted from the camera and what happened.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LaunchTest {
    pub number: u32,
    pub zone_height_m: f64,
    pub target_distance_m: f64,
    /// Rig time of the launch and the speed the rig says it fired at.
    pub launched_t_s: Option<f64>,
    pub rig_speed_mps: Option<f64>,
    pub fit: Option<LaunchFit>,
    /// Predicted fall through the zone: seconds after launch, and speed.
    pub predicted_t_s: Option<f64>,
    pub predicted_speed_mps: Option<f64>,
    /// Where the prediction could not be made (e.g. the apex is below the zone).
    pub prediction_error: Option<String>,
    /// When the ball really crossed (rig time since launch) and how fast.
    pub crossed_t_s: Option<f64>,
    pub crossed_speed_mps: Option<f64>,
    /// The height the rig reports crossings at, when it differs from ours.
    pub rig_zone_height_m: f64,
    pub landed: bool,
}

impl LaunchTest {
    /// Predicted minus actual crossing time, ms.
    pub fn time_error_ms(&self) -> Option<f64> {
        Some((self.predicted_t_s? - self.crossed_t_s?) * 1000.0)
    }
    pub fn finished(&self) -> bool {
        self.crossed_t_s.is_some() || self.landed
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct StrikeState {
    pub target_distance_m: f64,
    pub zone_height_m: f64,
    pub selected: usize,
    pub current: Option<LaunchTest>,
    pub history: Vec<LaunchTest>,
    pub launches: u32,
}

impl StrikeState {
    pub fn field(&self) -> StrikeField {
        StrikeField::ALL[self.selected.min(StrikeField::ALL.len() - 1)]
    }
}

// --------------------------------------------------------------------- state

/// The whole console state; panes render from `&State`.
#[derive(Debug, Clone)]
pub struct State {
    pub pane: PaneId,
    pub help: bool,
    pub confirm: Option<Confirm>,
    pub input: Option<TextInput>,
    pub message: Option<Message>,
    pub status: StatusInfo,
    pub profile: Profile,
    pub profile_path: Option<PathBuf>,
    pub encoders: EncodersState,
    pub vision: VisionState,
    pub friction: FrictionState,
    pub gains: GainsState,
    pub strike: StrikeState,
    pub quit: bool,
    /// Exports started and not yet finished.
    pub exports_pending: usize,
    /// Set when the console plays a recorded session back.
    pub replay: Option<ReplayStatus>,
}

impl State {
    pub fn new(loaded: &LoadedProfile, rig_name: &str) -> Self {
        let p = loaded.profile.clone();
        let gains = GainSet::from_profile(&p);
        let (lo, hi, steps) = FrictionState::default_range(&p, AxisId::Pan);
        Self {
            pane: PaneId::Encoders,
            help: false,
            confirm: None,
            input: None,
            message: None,
            status: StatusInfo {
                rig_name: rig_name.to_string(),
                profile_label: format!("{} ({})", p.meta.name, loaded.source),
                ..Default::default()
            },
            profile_path: loaded.path.clone(),
            encoders: EncodersState {
                series: AxisSeries::new(RETENTION_S, 200_000),
                paused: false,
                skipped: 0,
                window_index: 3,
                autoscale: true,
                fixed_ranges: [[None; 3]; 2],
                axis: AxisId::Pan,
                step_index: 2,
                controller: [ControllerKind::Pid; 2],
            },
            vision: VisionState::default(),
            friction: FrictionState {
                axis: AxisId::Pan,
                v_min_v: lo,
                v_max_v: hi,
                steps,
                selected: 0,
                status: None,
                points: Vec::new(),
                fit: None,
                saved: false,
            },
            gains: GainsState {
                selected: 0,
                draft: gains.clone(),
                applied: gains.clone(),
                profile: gains,
                undo: Vec::new(),
                diff: false,
                design: Err("not designed yet".into()),
                rejected: None,
            },
            strike: StrikeState {
                target_distance_m: p.strike.target_distance_m,
                zone_height_m: p.strike.zone_height_m,
                selected: 0,
                current: None,
                history: Vec::new(),
                launches: 0,
            },
            profile: p,
            quit: false,
            exports_pending: 0,
            replay: None,
        }
    }

    /// What the keyboard is talking to.
    pub fn mode(&self) -> Mode {
        if self.confirm.is_some() {
            Mode::Confirm
        } else if self.input.is_some() {
            Mode::Input
        } else if self.help {
            Mode::Help
        } else {
            Mode::Normal(self.pane)
        }
    }

    pub fn estop_latched(&self) -> bool {
        self.status.latched.is_some()
    }

    fn say(&mut self, level: Level, text: impl Into<String>) {
        self.message = Some(Message {
            text: text.into(),
            level,
        });
    }
}

/// What the console needs to export a plot.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportJob {
    /// The export module's plot kind.
    pub kind: String,
    pub title: String,
    /// Named columns of equal length.
    pub columns: Vec<(String, Vec<f64>)>,
    /// The run result the plot kind reads (e.g. the friction fit).
    pub result: serde_json::Value,
    pub path: PathBuf,
}

/// Writes an export job's PNG (run on a job thread; returns the file written).
pub type Exporter = Arc<dyn Fn(&ExportJob) -> Result<PathBuf, String> + Send + Sync>;

/// The console: its state plus the channels to the rig worker and jobs.
pub struct App {
    pub state: State,
    pub keymap: Keymap,
    requests: Sender<Request>,
    /// For job threads (exports) to report back on the update channel.
    jobs: Sender<Update>,
    designer: Designer,
    exporter: Exporter,
    export_dir: PathBuf,
    /// The playback, when the rig is a session replay.
    replay: Option<ReplayControl>,
    /// Something changed since the last redraw.
    pub dirty: bool,
}

impl App {
    pub fn new(
        state: State,
        requests: Sender<Request>,
        jobs: Sender<Update>,
        designer: Designer,
        exporter: Exporter,
        export_dir: PathBuf,
    ) -> Self {
        let mut app = Self {
            state,
            keymap: Keymap::default(),
            requests,
            jobs,
            designer,
            exporter,
            export_dir,
            replay: None,
            dirty: true,
        };
        app.redesign();
        app
    }

    /// The rig is a session replay played through `control`: the replay
    /// keys are bound and everything that would drive the rig is refused.
    pub fn with_replay(mut self, control: ReplayControl) -> Self {
        let st = control.status();
        self.keymap = Keymap::replay();
        let notes = control.notes();
        let s = &mut self.state;
        s.status.log_path = None;
        if s.vision.error.is_none() {
            s.vision.error = Some("replay: the session's camera was not recorded".into());
        }
        match notes.first() {
            Some(n) => s.say(Level::Warn, n.clone()),
            None => s.say(
                Level::Info,
                format!(
                    "replaying {} ({:.1} s, read-only): P pauses, [ ] speed, , . seek",
                    st.source, st.duration_s
                ),
            ),
        }
        s.replay = Some(st);
        self.replay = Some(control);
        self.dirty = true;
        self
    }

    /// Copy the playback's state into `State`; true when it changed.
    fn refresh_replay(&mut self) -> bool {
        let Some(c) = &self.replay else { return false };
        let now = c.status();
        let was = self.state.replay.replace(now.clone());
        if now.finished && !was.as_ref().is_some_and(|w| w.finished) {
            self.state.say(Level::Info, END_OF_REPLAY);
        }
        was.as_ref() != Some(&now)
    }

    /// Playback keys.
    fn apply_replay(&mut self, action: Action) {
        let Some(c) = self.replay.clone() else {
            return;
        };
        match action {
            Action::ReplayTogglePause => c.toggle_pause(),
            Action::ReplaySlower => c.slower(),
            Action::ReplayFaster => c.faster(),
            Action::ReplaySeek(dt) => c.seek_by(dt),
            Action::ReplayRestart => c.restart(),
            _ => return,
        }
        let st = c.status();
        let text = match action {
            Action::ReplayTogglePause if st.paused => {
                format!("replay paused at {:.1} s", st.position_s)
            }
            Action::ReplayTogglePause => "replay playing".to_string(),
            Action::ReplaySlower | Action::ReplayFaster => format!("replay speed ×{}", st.speed),
            _ if st.finished => END_OF_REPLAY.to_string(),
            _ => format!("replay at {:.1} s of {:.1} s", st.position_s, st.duration_s),
        };
        self.state.say(Level::Info, text);
        // After the message: reaching the end says so instead.
        self.refresh_replay();
        if matches!(action, Action::ReplaySeek(_) | Action::ReplayRestart) {
            // The worker answers with the history at the new position, after
            // whatever it streamed before the seek.
            self.request(Request::ReplayRebuild {
                span_s: self.state.encoders.series.retention_s(),
            });
        }
    }

    /// What a refused action says in a replay.
    fn refuse_in_replay(&mut self, action: &Action) {
        let what = match action {
            Action::EStop => "no rig to e-stop",
            Action::Arm | Action::Disarm | Action::Rearm => "no rig to arm or disarm",
            Action::StartSweep => "no rig to sweep",
            Action::ApplyGains => "no servo loop to apply gains to",
            Action::Launch => "no launcher",
            _ => "the recording cannot be driven",
        };
        self.state.say(Level::Warn, format!("{READ_ONLY}: {what}"));
    }

    fn request(&mut self, r: Request) {
        if self.requests.send(r).is_err() {
            self.state.say(
                Level::Error,
                "the rig worker has stopped; restart the console",
            );
        }
    }

    fn command(&mut self, c: Command) {
        self.request(Request::Rig(c));
    }

    /// A key from the terminal: mapped through the keymap, then applied.
    pub fn handle_key(&mut self, key: &KeyEvent) {
        if let Some(a) = self.keymap.resolve(self.state.mode(), key) {
            self.apply(a);
        }
    }

    /// Apply one action.
    pub fn apply(&mut self, action: Action) {
        self.dirty = true;
        if self.replay.is_some() && action.drives_rig() {
            self.refuse_in_replay(&action);
            return;
        }
        let s = &mut self.state;
        match action {
            Action::Quit => {
                // A replay's "armed" is the recording's: nothing to disarm.
                if s.status.armed && s.replay.is_none() {
                    s.confirm = Some(Confirm::Quit);
                } else {
                    self.command(Command::Disarm);
                    self.state.quit = true;
                }
            }
            Action::Confirm(yes) => {
                let Some(c) = s.confirm.take() else { return };
                if !yes {
                    s.say(Level::Info, "cancelled");
                    return;
                }
                match c {
                    Confirm::Quit => {
                        self.command(Command::Disarm);
                        self.state.quit = true;
                    }
                    Confirm::SaveGains => self.save_gains(),
                    Confirm::SaveFriction => self.save_friction(),
                }
            }
            Action::FocusPane(p) => {
                s.pane = p;
                s.help = false;
            }
            Action::NextPane => s.pane = s.pane.next(),
            Action::PrevPane => s.pane = s.pane.prev(),
            Action::ToggleHelp => s.help = !s.help,
            Action::EStop => {
                // The latch lives in the servo loop; the console only asks.
                s.say(
                    Level::Error,
                    "E-STOP requested: R clears the latch, then A arms",
                );
                self.command(Command::EStop);
            }
            Action::Arm => {
                if let Some(t) = s.status.latched {
                    s.say(
                        Level::Warn,
                        format!(
                            "latched ({}): press R to clear it first",
                            t.reason.describe()
                        ),
                    );
                } else {
                    s.say(Level::Info, "arming");
                    self.command(Command::Arm);
                }
            }
            Action::Disarm => {
                s.say(Level::Info, "disarming");
                self.command(Command::Disarm);
            }
            Action::Rearm => {
                s.say(
                    Level::Info,
                    "clearing the latch (the rig stays disarmed: A arms)",
                );
                self.command(Command::Rearm);
            }
            Action::Export => self.export(),
            Action::SelectPrev | Action::SelectNext => {
                let down = action == Action::SelectNext;
                let (sel, n) = match s.pane {
                    PaneId::Friction => (&mut s.friction.selected, FrictionField::ALL.len()),
                    PaneId::Gains => (&mut s.gains.selected, GainField::ALL.len()),
                    PaneId::Strike => (&mut s.strike.selected, StrikeField::ALL.len()),
                    _ => return,
                };
                *sel = if down {
                    (*sel + 1) % n
                } else {
                    (*sel + n - 1) % n
                };
            }
            Action::Edit => self.begin_edit(),
            Action::InputChar(c) => {
                if let Some(i) = &mut s.input {
                    if i.buffer.len() < 24 {
                        i.buffer.push(c);
                    }
                    i.error = None;
                }
            }
            Action::InputBackspace => {
                if let Some(i) = &mut s.input {
                    i.buffer.pop();
                    i.error = None;
                }
            }
            Action::InputCancel => s.input = None,
            Action::InputCommit => self.commit_input(),
            Action::TogglePause => {
                let e = &mut s.encoders;
                e.paused = !e.paused;
                if !e.paused {
                    e.skipped = 0;
                }
            }
            Action::ZoomIn => {
                s.encoders.window_index = s.encoders.window_index.saturating_sub(1);
            }
            Action::ZoomOut => {
                s.encoders.window_index = (s.encoders.window_index + 1).min(WINDOWS_S.len() - 1);
            }
            Action::ToggleAutoscale => {
                let e = &mut s.encoders;
                e.autoscale = !e.autoscale;
                if !e.autoscale {
                    // Freeze the ranges the charts show now.
                    let (t0, t1) = e.view_span();
                    for axis in 0..2 {
                        e.fixed_ranges[axis] = [
                            super::panes::encoders::chart_bounds(&e.series, axis, 0, t0, t1),
                            super::panes::encoders::chart_bounds(&e.series, axis, 1, t0, t1),
                            super::panes::encoders::chart_bounds(&e.series, axis, 2, t0, t1),
                        ];
                    }
                }
            }
            Action::ToggleAxis => {
                s.encoders.axis = match s.encoders.axis {
                    AxisId::Pan => AxisId::Tilt,
                    AxisId::Tilt => AxisId::Pan,
                }
            }
            Action::BeginSetPoint => {
                let axis = s.encoders.axis;
                let current = s
                    .encoders
                    .series
                    .latest(axis.index(), Channel::ReferencePosition)
                    .unwrap_or(0.0);
                s.input = Some(TextInput {
                    target: InputTarget::SetPoint(axis),
                    buffer: format!("{current:.3}"),
                    error: None,
                });
            }
            Action::Step(sign) => {
                let axis = s.encoders.axis;
                if !s.status.armed {
                    s.say(Level::Warn, "arm the rig first (A)");
                    return;
                }
                let e = &s.encoders;
                let base = e
                    .series
                    .latest(axis.index(), Channel::ReferencePosition)
                    .filter(|_| {
                        // Idle axes report a stale reference: step from where it is.
                        e.series
                            .latest(axis.index(), Channel::Torque)
                            .is_some_and(|t| t != 0.0)
                    })
                    .or_else(|| e.series.latest(axis.index(), Channel::Position))
                    .unwrap_or(0.0);
                let target = base + sign.signum() * e.step_size_rad();
                self.set_point(axis, target);
            }
            Action::StepSizeUp => {
                s.encoders.step_index = (s.encoders.step_index + 1).min(STEP_SIZES_RAD.len() - 1)
            }
            Action::StepSizeDown => s.encoders.step_index = s.encoders.step_index.saturating_sub(1),
            Action::ToggleController => {
                let axis = s.encoders.axis;
                if axis != AxisId::Pan {
                    // The servo loop would refuse it: say so before asking.
                    s.say(
                        Level::Warn,
                        "the tilt runs PID only (the LQG is designed for the pan)",
                    );
                    return;
                }
                let k = &mut s.encoders.controller[axis.index()];
                *k = match *k {
                    ControllerKind::Pid => ControllerKind::Lqg,
                    ControllerKind::Lqg => ControllerKind::Pid,
                };
                let kind = *k;
                s.say(Level::Info, format!("{}: controller {kind:?}", axis.name()));
                self.command(Command::SetController { axis, kind });
            }
            Action::IdleAxis => {
                let axis = s.encoders.axis;
                s.say(Level::Info, format!("{}: idle", axis.name()));
                self.command(Command::Idle { axis });
            }
            Action::StartSweep => self.start_sweep(),
            Action::CancelSweep => {
                if s.friction.running() {
                    s.say(Level::Info, "cancelling the sweep");
                    self.request(Request::CancelSweep);
                }
            }
            Action::SaveFriction => {
                if s.friction.fit.is_some() {
                    s.confirm = Some(Confirm::SaveFriction);
                } else {
                    s.say(Level::Warn, "no fit to save: run a sweep first (r)");
                }
            }
            Action::ApplyGains => self.apply_gains(),
            Action::Undo => self.undo_gains(),
            Action::ToggleDiff => s.gains.diff = !s.gains.diff,
            Action::RevertDraft => {
                let g = &mut s.gains;
                if g.draft_pending() {
                    g.undo.push((g.draft.clone(), g.applied.clone()));
                    g.draft = g.applied.clone();
                    g.rejected = None;
                    self.redesign();
                }
            }
            Action::SaveGains => {
                if s.gains.draft_pending() {
                    s.say(
                        Level::Warn,
                        "the draft is not applied: apply (a) or revert (r) it first; save writes the live gains",
                    );
                } else if s.gains.applied == s.gains.profile {
                    s.say(
                        Level::Info,
                        "the live gains are the profile's: nothing to save",
                    );
                } else {
                    s.confirm = Some(Confirm::SaveGains);
                }
            }
            Action::Launch => self.launch(),
            Action::ClearHistory => s.strike.history.clear(),
            Action::ReplayTogglePause
            | Action::ReplaySlower
            | Action::ReplayFaster
            | Action::ReplaySeek(_)
            | Action::ReplayRestart => self.apply_replay(action),
        }
    }

    fn set_point(&mut self, axis: AxisId, position_rad: f64) {
        self.state.say(
            Level::Info,
            format!("{}: set point {position_rad:.3} rad", axis.name()),
        );
        self.command(Command::SetPoint { axis, position_rad });
    }

    fn begin_edit(&mut self) {
        let s = &mut self.state;
        let (target, value) = match s.pane {
            PaneId::Friction => {
                if s.friction.running() {
                    s.say(
                        Level::Warn,
                        "a sweep is running: cancel it (c) to change the plan",
                    );
                    return;
                }
                let f = s.friction.field();
                match f {
                    FrictionField::Axis => {
                        s.friction.axis = match s.friction.axis {
                            AxisId::Pan => AxisId::Tilt,
                            AxisId::Tilt => AxisId::Pan,
                        };
                        let (lo, hi, n) = FrictionState::default_range(&s.profile, s.friction.axis);
                        s.friction.v_min_v = lo;
                        s.friction.v_max_v = hi;
                        s.friction.steps = n;
                        return;
                    }
                    FrictionField::MinVoltage => (InputTarget::Friction(f), s.friction.v_min_v),
                    FrictionField::MaxVoltage => (InputTarget::Friction(f), s.friction.v_max_v),
                    FrictionField::Steps => (InputTarget::Friction(f), s.friction.steps as f64),
                }
            }
            PaneId::Gains => {
                let f = s.gains.field();
                (InputTarget::Gain(f), f.get(&s.gains.draft))
            }
            PaneId::Strike => {
                let f = s.strike.field();
                let v = match f {
                    StrikeField::TargetDistance => s.strike.target_distance_m,
                    StrikeField::ZoneHeight => s.strike.zone_height_m,
                };
                (InputTarget::Strike(f), v)
            }
            _ => return,
        };
        s.input = Some(TextInput {
            target,
            buffer: format!("{value}"),
            error: None,
        });
    }

    fn commit_input(&mut self) {
        let Some(input) = self.state.input.clone() else {
            return;
        };
        let text = input.buffer.trim();
        let value = match text.parse::<f64>() {
            Ok(v) if v.is_finite() => v,
            Ok(v) => return self.reject_input(format!("{v} is not a finite number")),
            Err(_) => return self.reject_input(format!("'{text}' is not a number")),
        };
        let result = match input.target {
            InputTarget::SetPoint(axis) => self.commit_set_point(axis, value),
            InputTarget::Friction(f) => self.commit_friction(f, value),
            InputTarget::Gain(f) => self.commit_gain(f, value),
            InputTarget::Strike(f) => self.commit_strike(f, value),
        };
        match result {
            Ok(()) => self.state.input = None,
            Err(e) => self.reject_input(e),
        }
    }

    fn reject_input(&mut self, why: String) {
        if let Some(i) = &mut self.state.input {
            i.error = Some(why.clone());
        }
        if let Some(InputTarget::Gain(f)) = self.state.input.as_ref().map(|i| i.target) {
            self.state.gains.rejected = Some(format!("{}: {why}", f.describe().1));
        }
        self.state.say(Level::Error, format!("rejected: {why}"));
    }

    fn commit_set_point(&mut self, axis: AxisId, v: f64) -> Result<(), String> {
        let a = match axis {
            AxisId::Pan => &self.state.profile.pan,
            AxisId::Tilt => &self.state.profile.tilt,
        };
        if v < a.position_min_rad || v > a.position_max_rad {
            return Err(format!(
                "{v} rad is outside the {} limits [{}, {}] rad",
                axis.name(),
                a.position_min_rad,
                a.position_max_rad
            ));
        }
        if !self.state.status.armed {
            return Err("the rig is not armed (Esc, then A to arm)".into());
        }
        self.set_point(axis, v);
        Ok(())
    }

    fn commit_friction(&mut self, f: FrictionField, v: f64) -> Result<(), String> {
        let fr = &mut self.state.friction;
        match f {
            FrictionField::MinVoltage => {
                if v <= 0.0 {
                    return Err(format!("must be positive, got {v}"));
                }
                fr.v_min_v = v;
            }
            FrictionField::MaxVoltage => {
                if v <= 0.0 {
                    return Err(format!("must be positive, got {v}"));
                }
                fr.v_max_v = v;
            }
            FrictionField::Steps => {
                if v.fract() != 0.0 || !(3.0..=50.0).contains(&v) {
                    return Err(format!("a whole number from 3 to 50, got {v}"));
                }
                fr.steps = v as usize;
            }
            FrictionField::Axis => {}
        }
        Ok(())
    }

    fn commit_gain(&mut self, f: GainField, v: f64) -> Result<(), String> {
        f.check(v)?;
        let g = &mut self.state.gains;
        let mut trial = g.draft.clone();
        f.set(&mut trial, v);
        if f.is_lqg() {
            // A weight is only accepted when the Riccati equations still solve.
            let design = (self.designer)(&self.state.profile, &trial)
                .map_err(|e| format!("LQG design failed: {e}"))?;
            g.design = Ok(design);
        }
        if trial != g.draft {
            g.undo.push((g.draft.clone(), g.applied.clone()));
            g.draft = trial;
        }
        g.rejected = None;
        self.state.say(
            Level::Info,
            format!("{} = {v} (draft: a applies)", f.describe().1),
        );
        Ok(())
    }

    fn commit_strike(&mut self, f: StrikeField, v: f64) -> Result<(), String> {
        let st = &mut self.state.strike;
        match f {
            StrikeField::TargetDistance => {
                if v <= 0.0 || v > 20.0 {
                    return Err(format!("must be within (0, 20] m, got {v}"));
                }
                st.target_distance_m = v;
            }
            StrikeField::ZoneHeight => {
                if v <= 0.0 || v > 3.0 {
                    return Err(format!(
                        "must be within (0, 3] m above the launch point, got {v}"
                    ));
                }
                st.zone_height_m = v;
                if let Some(cur) = &mut st.current {
                    if !cur.finished() {
                        cur.zone_height_m = v;
                    }
                }
                self.repredict();
            }
        }
        Ok(())
    }

    fn redesign(&mut self) {
        self.state.gains.design = (self.designer)(&self.state.profile, &self.state.gains.draft);
    }

    fn apply_gains(&mut self) {
        let g = &mut self.state.gains;
        if !g.draft_pending() {
            self.state.say(Level::Info, "the draft is already live");
            return;
        }
        if let Err(e) = &g.design {
            let msg = format!("not applied: the draft's LQG design fails: {e}");
            self.state.say(Level::Error, msg);
            return;
        }
        g.undo.push((g.draft.clone(), g.applied.clone()));
        g.applied = g.draft.clone();
        let set = g.applied.clone();
        self.state.say(Level::Ok, "gains applied to the servo loop");
        self.command(Command::SetGains(Box::new(set)));
    }

    fn undo_gains(&mut self) {
        let g = &mut self.state.gains;
        let Some((draft, applied)) = g.undo.pop() else {
            self.state.say(Level::Info, "nothing to undo");
            return;
        };
        let resend = applied != g.applied;
        g.draft = draft;
        g.applied = applied;
        g.rejected = None;
        let set = g.applied.clone();
        self.redesign();
        if resend {
            self.state
                .say(Level::Ok, "undone: previous gains re-applied");
            self.command(Command::SetGains(Box::new(set)));
        } else {
            self.state.say(Level::Info, "undone");
        }
    }

    fn save_gains(&mut self) {
        let g = &self.state.gains;
        let values: Vec<(String, f64)> = GainField::ALL
            .iter()
            .map(|f| {
                let (table, key) = f.profile_key();
                (format!("{table}.{key}"), f.get(&g.applied))
            })
            .collect();
        match self.write_profile(&values) {
            Ok(path) => {
                self.state.gains.profile = self.state.gains.applied.clone();
                self.state
                    .say(Level::Ok, format!("gains saved to {}", path.display()));
            }
            Err(e) => self.state.say(Level::Error, format!("not saved: {e}")),
        }
    }

    fn save_friction(&mut self) {
        let Some(fit) = self.state.friction.fit.clone() else {
            return;
        };
        let (Some(pos), Some(neg)) = (fit.positive, fit.negative) else {
            self.state
                .say(Level::Warn, "the fit lacks a direction: nothing saved");
            return;
        };
        let Some(path) = self.state.profile_path.clone() else {
            self.state.say(
                Level::Error,
                "not saved: the profile is the built-in copy; start with --profile FILE to save into a file",
            );
            return;
        };
        let b = fit.breakaway_v;
        let update = crate::ident::save::FrictionUpdate {
            coulomb_positive_nm: pos.coulomb_nm,
            viscous_positive_nm_s_per_rad: pos.viscous_nm_s_per_rad,
            coulomb_negative_nm: neg.coulomb_nm,
            viscous_negative_nm_s_per_rad: neg.viscous_nm_s_per_rad,
            breakaway_voltage_v: match b {
                [Some(a), Some(c)] => Some(a.max(c)),
                [Some(a), None] | [None, Some(a)] => Some(a),
                [None, None] => None,
            },
        };
        match crate::ident::save::save(&path, fit.axis, &update) {
            Ok(backup) => {
                self.state.friction.saved = true;
                update_profile_friction(&mut self.state.profile, &fit);
                self.state.say(
                    Level::Ok,
                    format!(
                        "friction saved to {} (backup {})",
                        path.display(),
                        backup.display()
                    ),
                );
            }
            Err(e) => self.state.say(Level::Error, format!("not saved: {e}")),
        }
    }

    /// Write values into the profile file (comments kept, atomic), then check
    /// that the result still loads.
    fn write_profile(&self, values: &[(String, f64)]) -> Result<PathBuf, String> {
        let path = self.state.profile_path.clone().ok_or_else(|| {
            "the profile is the built-in copy; start with --profile FILE to save into a file"
                .to_string()
        })?;
        super::profile_edit::write_values(&path, values).map_err(|e| e.to_string())?;
        Ok(path)
    }

    fn start_sweep(&mut self) {
        let s = &mut self.state;
        if s.friction.running() {
            s.say(Level::Warn, "a sweep is already running (c cancels it)");
            return;
        }
        if !s.status.armed {
            s.say(
                Level::Warn,
                "arm the rig first (A): the sweep drives the motor",
            );
            return;
        }
        let plan = SweepPlan {
            axis: s.friction.axis,
            v_min_v: s.friction.v_min_v,
            v_max_v: s.friction.v_max_v,
            steps: s.friction.steps,
            profile: Box::new(s.profile.clone()),
        };
        if let Err(e) = plan.check() {
            s.say(Level::Error, format!("sweep not started: {e}"));
            return;
        }
        s.friction.points.clear();
        s.friction.saved = false;
        s.friction.status = Some(SweepStatus {
            phase: SweepPhase::Running,
            axis: Some(plan.axis),
            progress: 0.0,
            label: "starting".into(),
            fit: None,
            message: None,
        });
        s.say(
            Level::Info,
            format!(
                "sweeping {} from {} to {} V in {} steps",
                plan.axis.name(),
                plan.v_min_v,
                plan.v_max_v,
                plan.steps
            ),
        );
        self.request(Request::StartSweep(plan));
    }

    fn launch(&mut self) {
        let s = &mut self.state;
        if !s.status.armed {
            s.say(Level::Warn, "arm the rig first (A)");
            return;
        }
        if let Some(cur) = &s.strike.current {
            if !cur.finished() {
                s.say(Level::Warn, "a ball is still in flight");
                return;
            }
        }
        s.strike.launches += 1;
        s.strike.current = Some(LaunchTest {
            number: s.strike.launches,
            zone_height_m: s.strike.zone_height_m,
            target_distance_m: s.strike.target_distance_m,
            rig_zone_height_m: s.profile.strike.zone_height_m,
            ..Default::default()
        });
        s.vision.track.clear();
        s.vision.fit = None;
        s.say(Level::Info, format!("launch test #{}", s.strike.launches));
        self.command(Command::Launch { speed_mps: None });
    }

    /// Predict the current launch's fall through the zone from its fit.
    fn repredict(&mut self) {
        let model = BallModel::from_profile(&self.state.profile);
        if let Some(cur) = &mut self.state.strike.current {
            let Some(fit) = cur.fit else { return };
            // Compare where the rig reports crossings (the profile's zone height).
            match model.predict(fit.v0_mps, cur.rig_zone_height_m) {
                Ok(p) => {
                    cur.predicted_t_s = Some(p.strike_time_s);
                    cur.predicted_speed_mps = Some(p.strike_speed_mps);
                    cur.prediction_error = None;
                }
                Err(e) => {
                    cur.predicted_t_s = None;
                    cur.predicted_speed_mps = None;
                    cur.prediction_error = Some(e.to_string());
                }
            }
        }
    }

    fn export(&mut self) {
        let s = &mut self.state;
        let stamp = export_stamp();
        let path = self
            .export_dir
            .join(format!("{}-{stamp}.png", s.pane.slug()));
        let job = match super::export::job_for(s, path) {
            Ok(j) => j,
            Err(e) => {
                s.say(Level::Warn, format!("nothing to export: {e}"));
                return;
            }
        };
        s.exports_pending += 1;
        s.say(Level::Info, format!("exporting {} …", job.path.display()));
        let exporter = self.exporter.clone();
        let tx = self.jobs.clone();
        let spawned = std::thread::Builder::new()
            .name("export".into())
            .spawn(move || {
                let r = exporter(&job);
                let _ = tx.send(Update::Exported(r));
            });
        if let Err(e) = spawned {
            self.state.exports_pending -= 1;
            self.state
                .say(Level::Error, format!("cannot start the export: {e}"));
        }
    }

    /// Apply one report from the rig worker or a job.
    pub fn ingest(&mut self, u: Update) {
        let s = &mut self.state;
        match u {
            Update::Samples(batch) => {
                // Redraw only for what shows: the charts, the armed state,
                // the latch, and the status bar's rig clock (whole seconds).
                let mut visible = false;
                if let Some(last) = batch.last() {
                    visible |= last.t_s.floor() != s.status.rig_t_s.floor();
                    s.status.rig_t_s = last.t_s;
                    visible |= s.status.modes != last.mode;
                    s.status.modes = last.mode;
                    visible |= s.status.armed != last.armed;
                    s.status.armed = last.armed;
                    if !last.tripped && s.status.latched.is_some() {
                        s.status.latched = None;
                        s.say(Level::Ok, "latch cleared");
                        visible = true;
                    }
                }
                if s.encoders.paused {
                    s.encoders.skipped += batch.len() as u64;
                } else {
                    for smp in &batch {
                        s.encoders.series.push(smp);
                    }
                    visible |= s.pane == PaneId::Encoders;
                }
                visible |= self.refresh_replay();
                self.dirty |= visible;
                return;
            }
            Update::ReplayHistory(history) => {
                let e = &mut s.encoders;
                e.series.clear();
                e.skipped = 0;
                for smp in &history {
                    e.series.push(smp);
                }
                if let Some(last) = history.last() {
                    s.status.rig_t_s = last.t_s;
                    s.status.armed = last.armed;
                    s.status.modes = last.mode;
                }
                if let Some(c) = &self.replay {
                    // Launches after the new position have not happened yet.
                    let t = c.session_t_s();
                    let st = &mut s.strike;
                    st.history
                        .retain(|l| l.launched_t_s.is_none_or(|l0| l0 <= t));
                    if st
                        .current
                        .as_ref()
                        .is_some_and(|l| l.launched_t_s.is_none_or(|l0| l0 > t))
                    {
                        st.current = None;
                    }
                }
                self.refresh_replay();
            }
            Update::Trip(t) if s.replay.is_some() => {
                // Recorded: shown, not latched (there is nothing to re-arm).
                let axis = t
                    .axis
                    .map(|a| format!(" on {}", a.name()))
                    .unwrap_or_default();
                s.say(
                    Level::Error,
                    format!(
                        "recorded TRIP: {}{axis} at t={:.3} s",
                        t.reason.describe(),
                        t.t_s
                    ),
                );
            }
            Update::Refused(r) if s.replay.is_some() => {
                if r == READ_ONLY {
                    s.say(Level::Warn, READ_ONLY);
                } else {
                    s.say(Level::Error, format!("recorded refusal: {r}"));
                }
            }
            Update::Trip(t) => {
                s.status.latched = Some(t);
                s.status.armed = false;
                let axis = t
                    .axis
                    .map(|a| format!(" on {}", a.name()))
                    .unwrap_or_default();
                s.say(
                    Level::Error,
                    format!(
                        "TRIP: {}{axis} at t={:.3} s (R clears)",
                        t.reason.describe(),
                        t.t_s
                    ),
                );
            }
            Update::Ball(b) => self.ball_event(b),
            Update::Refused(r) => {
                if r.contains("LQG") && !r.contains("gains") {
                    // A refused switch to the LQG: the loop kept the PID.
                    s.encoders.controller[AxisId::Pan.index()] = ControllerKind::Pid;
                }
                s.say(Level::Error, format!("refused: {r}"));
            }
            Update::SendFailed(r) => s.say(Level::Error, format!("not sent: {r}")),
            Update::Health(h) => {
                let changed = s.status.health != h;
                s.status.health = h;
                if h.tripped.is_some() && s.status.latched.is_none() {
                    s.status.latched = h.tripped;
                }
                if !changed {
                    return;
                }
            }
            Update::Sweep(st) => {
                match st.phase {
                    SweepPhase::Done => {
                        s.friction.fit = st.fit.clone();
                        s.say(
                            Level::Ok,
                            "sweep done: fit ready (s saves it to the profile)",
                        );
                    }
                    SweepPhase::Cancelled => s.say(
                        Level::Warn,
                        format!(
                            "sweep cancelled: {}",
                            st.message.as_deref().unwrap_or("by request")
                        ),
                    ),
                    SweepPhase::Failed => s.say(
                        Level::Error,
                        format!(
                            "sweep failed: {}",
                            st.message.as_deref().unwrap_or("no reason given")
                        ),
                    ),
                    SweepPhase::Running => {}
                }
                s.friction.status = Some(st);
            }
            Update::SweepPoints(p) => s.friction.points.extend(p),
            Update::Vision(v) => {
                let shown = matches!(s.pane, PaneId::Vision | PaneId::Strike);
                self.vision_update(v);
                if !shown {
                    return;
                }
            }
            Update::Exported(r) => {
                s.exports_pending = s.exports_pending.saturating_sub(1);
                match r {
                    Ok(p) => s.say(Level::Ok, format!("exported {}", p.display())),
                    Err(e) => s.say(Level::Error, format!("export failed: {e}")),
                }
            }
            Update::RigGone(why) => {
                if s.status.rig_gone.is_none() {
                    s.say(Level::Error, format!("rig lost: {why}"));
                }
                s.status.rig_gone = Some(why);
                s.status.armed = false;
            }
        }
        self.dirty = true;
    }

    fn ball_event(&mut self, b: BallEvent) {
        if self.replay.is_some() && matches!(b, BallEvent::Launched { .. }) {
            // A recorded launch: a new test in the Strike pane (no camera
            // fit was recorded, so no prediction).
            let rig_zone = self.state.profile.strike.zone_height_m;
            let st = &mut self.state.strike;
            st.launches += 1;
            st.current = Some(LaunchTest {
                number: st.launches,
                zone_height_m: st.zone_height_m,
                target_distance_m: st.target_distance_m,
                rig_zone_height_m: rig_zone,
                ..Default::default()
            });
        }
        let st = &mut self.state.strike;
        let Some(cur) = &mut st.current else { return };
        match b {
            BallEvent::Launched { t_s, speed_mps, .. } => {
                cur.launched_t_s = Some(t_s);
                cur.rig_speed_mps = Some(speed_mps);
            }
            BallEvent::CrossedZone { t_s, speed_mps, .. } => {
                if let Some(t0) = cur.launched_t_s {
                    cur.crossed_t_s = Some(t_s - t0);
                    cur.crossed_speed_mps = Some(speed_mps);
                }
            }
            BallEvent::Landed { .. } => cur.landed = true,
            BallEvent::Struck { .. } => {}
        }
        if cur.finished() && !st.history.iter().any(|h| h.number == cur.number) {
            let done = cur.clone();
            let msg = match done.time_error_ms() {
                Some(e) => format!(
                    "launch #{}: predicted {:.3} s, crossed {:.3} s ({e:+.1} ms)",
                    done.number,
                    done.predicted_t_s.unwrap_or(f64::NAN),
                    done.crossed_t_s.unwrap_or(f64::NAN)
                ),
                None => format!("launch #{}: no prediction to compare", done.number),
            };
            st.history.push(done);
            if st.history.len() > 200 {
                st.history.remove(0);
            }
            self.state.say(Level::Info, msg);
        }
    }

    fn vision_update(&mut self, v: VisionUpdate) {
        let vs = &mut self.state.vision;
        match v {
            VisionUpdate::Source(s) => vs.source = Some(s),
            VisionUpdate::Stats(st) => vs.stats = Some(st),
            VisionUpdate::Preview(b) => vs.preview = Some(b),
            VisionUpdate::TrackReset => {
                vs.track.clear();
                vs.fit = None;
            }
            VisionUpdate::Detection(p) => {
                vs.track.push(p);
                if vs.track.len() > 2000 {
                    vs.track.remove(0);
                }
            }
            VisionUpdate::Fit(f) => {
                vs.fit = Some(f);
                if let Some(cur) = &mut self.state.strike.current {
                    if !cur.finished() {
                        cur.fit = Some(f);
                    }
                }
                self.repredict();
            }
            VisionUpdate::Error(e) => vs.error = Some(e),
        }
    }
}

/// Put a fit's coefficients into the in-memory profile (after a save).
fn update_profile_friction(p: &mut Profile, fit: &FrictionFit) {
    let f = match fit.axis {
        AxisId::Pan => &mut p.pan.friction,
        AxisId::Tilt => &mut p.tilt.friction,
    };
    if let Some(d) = fit.positive {
        f.coulomb_positive_nm = d.coulomb_nm;
        f.viscous_positive_nm_s_per_rad = d.viscous_nm_s_per_rad;
    }
    if let Some(d) = fit.negative {
        f.coulomb_negative_nm = d.coulomb_nm;
        f.viscous_negative_nm_s_per_rad = d.viscous_nm_s_per_rad;
    }
}

/// A file-name stamp: seconds since the epoch and a counter within the second.
fn export_stamp() -> String {
    use std::sync::atomic::{AtomicU32, Ordering};
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    format!("{secs}-{}", COUNTER.fetch_add(1, Ordering::Relaxed))
}

/// The console's LQG designer: the control module's pan LQG at the profile's
/// tilt set point, its gains for display.
pub fn lqg_designer() -> Designer {
    Arc::new(|p: &Profile, g: &GainSet| {
        let model = crate::model::dynamics::PanTiltModel::from_profile(p);
        let lqg = crate::control::lqg::PanLqg::design(
            &model,
            p.control.tilt_setpoint_rad,
            &g.lqr_pan,
            &g.kalman_pan,
            p.servo.period_s,
        )
        .map_err(|e| e.to_string())?;
        let k = lqg.gains();
        Ok(DesignSummary {
            values: vec![
                ("K pos (N·m/rad)".into(), k.k[0]),
                ("K vel (N·m·s/rad)".into(), k.k[1]),
                ("L pos".into(), k.m[0]),
                ("L vel".into(), k.m[1]),
                ("L dist".into(), k.m[2]),
                ("J (kg·m²)".into(), k.inertia_kg_m2),
            ],
        })
    })
}
