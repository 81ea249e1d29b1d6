//! The profile's schema: one struct per TOML table, field names carrying
//! units, and the small derived quantities of one table (an axis's torque
//! per volt, a link's inertia tensor).

use super::*;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Meta {
    pub name: String,
    pub description: String,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct World {
    pub gravity_mps2: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Servo {
    pub period_s: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Friction {
    pub coulomb_positive_nm: f64,
    pub viscous_positive_nm_s_per_rad: f64,
    pub coulomb_negative_nm: f64,
    pub viscous_negative_nm_s_per_rad: f64,
    pub breakaway_voltage_v: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    pub gear_ratio: f64,
    pub motor_torque_constant_nm_per_a: f64,
    pub amplifier_gain_a_per_v: f64,
    pub motor_inertia_kg_m2: f64,
    pub encoder_counts_per_rev: u32,
    pub max_voltage_v: f64,
    pub torque_limit_nm: f64,
    pub velocity_limit_rad_s: f64,
    pub continuous_rotation: bool,
    pub position_min_rad: f64,
    pub position_max_rad: f64,
    pub following_error_limit_rad: f64,
    pub friction: Friction,
}

impl Axis {
    /// Joint torque per amplifier volt (report eq. E7): N · Kmtr · amplifier gain.
    pub fn torque_per_volt_nm_per_v(&self) -> f64 {
        self.gear_ratio * self.motor_torque_constant_nm_per_a * self.amplifier_gain_a_per_v
    }
    /// Motor inertia reflected to the joint, Im · N².
    pub fn reflected_inertia_kg_m2(&self) -> f64 {
        self.motor_inertia_kg_m2 * self.gear_ratio * self.gear_ratio
    }
    /// One encoder count in radians.
    pub fn rad_per_count(&self) -> f64 {
        std::f64::consts::TAU / self.encoder_counts_per_rev as f64
    }
    /// Break-away (static friction) torque, from the break-away voltage.
    pub fn stiction_nm(&self) -> f64 {
        self.friction.breakaway_voltage_v * self.torque_per_volt_nm_per_v()
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Link {
    pub mass_kg: f64,
    pub com_x_m: f64,
    pub com_y_m: f64,
    pub com_z_m: f64,
    pub ixx_kg_m2: f64,
    pub ixy_kg_m2: f64,
    pub ixz_kg_m2: f64,
    pub iyy_kg_m2: f64,
    pub iyz_kg_m2: f64,
    pub izz_kg_m2: f64,
}

impl Link {
    pub fn inertia(&self) -> nalgebra::Matrix3<f64> {
        nalgebra::Matrix3::new(
            self.ixx_kg_m2,
            self.ixy_kg_m2,
            self.ixz_kg_m2,
            self.ixy_kg_m2,
            self.iyy_kg_m2,
            self.iyz_kg_m2,
            self.ixz_kg_m2,
            self.iyz_kg_m2,
            self.izz_kg_m2,
        )
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Pid {
    pub kp_nm_per_rad: f64,
    pub ki_nm_per_rad_s: f64,
    pub kd_nm_s_per_rad: f64,
    pub derivative_pole_rad_s: f64,
    pub integrator_limit_nm: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LqrWeights {
    pub q_position: f64,
    pub q_velocity: f64,
    pub r_torque: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct KalmanWeights {
    pub process_torque_sigma_nm: f64,
    pub measurement_sigma_rad: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryLimits {
    pub pan_velocity_max_rad_s: f64,
    pub pan_accel_max_rad_s2: f64,
}

/// The tilt's model-based controller (`control::tilt`): the closed-loop
/// design and the planner's budget. kp, kd, ki follow from these and the
/// profile's tilt inertia.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ModelTilt {
    pub natural_frequency_rad_s: f64,
    pub damping_ratio: f64,
    pub integral_time_s: f64,
    pub integral_dead_band_rad: f64,
    pub integrator_limit_nm: f64,
    pub observer_bandwidth_rad_s: f64,
    pub friction_smoothing_rad_s: f64,
    pub torque_budget_fraction: f64,
    pub min_move_s: f64,
}

impl Default for ModelTilt {
    /// The embedded profile's values (see `profiles/rpi-2006.toml` for why),
    /// for profiles written before the section existed.
    fn default() -> Self {
        Self {
            natural_frequency_rad_s: 60.0,
            damping_ratio: 1.0,
            integral_time_s: 0.05,
            integral_dead_band_rad: 0.0008,
            integrator_limit_nm: 0.25,
            observer_bandwidth_rad_s: 200.0,
            friction_smoothing_rad_s: 0.02,
            torque_budget_fraction: 0.8,
            min_move_s: 0.05,
        }
    }
}

pub(super) fn default_tilt_controller() -> rigloop::ControllerKind {
    rigloop::ControllerKind::Model
}

pub(super) fn default_pan_controller() -> rigloop::ControllerKind {
    rigloop::ControllerKind::Model
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Control {
    pub tilt_setpoint_rad: f64,
    /// The pan's controller when a rig starts: "model" (`control::tilt`'s
    /// controller on the pan), "lqg" or "pid" (the report's PID, `pid_pan`).
    #[serde(default = "default_pan_controller")]
    pub pan_controller: rigloop::ControllerKind,
    /// The tilt's controller when a rig starts: "model" (`control::tilt`)
    /// or "pid" (the report's PID, `pid_tilt`).
    #[serde(default = "default_tilt_controller")]
    pub tilt_controller: rigloop::ControllerKind,
    pub pid_pan: Pid,
    pub pid_tilt: Pid,
    #[serde(default)]
    pub model_tilt: ModelTilt,
    /// The pan's model-based controller: the tilt's design with no gravity
    /// and the pan's inertia M11 at the tilt set point.
    #[serde(default)]
    pub model_pan: ModelTilt,
    pub lqr_pan: LqrWeights,
    pub kalman_pan: KalmanWeights,
    pub trajectory: TrajectoryLimits,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Ball {
    pub mass_kg: f64,
    pub diameter_m: f64,
    pub drag_coefficient: f64,
    pub air_density_kg_m3: f64,
    /// One σ of a ball's own drag about `drag_coefficient`, relative: the
    /// one-camera track fit's prior on it (0 holds every ball to it).
    #[serde(default = "default_drag_spread_sigma")]
    pub drag_spread_sigma: f64,
    /// The model's Magnus lift coefficient C_L of a struck, spinning ball
    /// (lift = ½ρA·C_L·|v|², along ω × v), held constant (0: no lift).
    #[serde(default)]
    pub lift_coefficient: f64,
    /// The model's spin decay after the strike: dω/dt = −rate·ω, 1/s.
    #[serde(default)]
    pub spin_decay_per_s: f64,
}

pub(super) fn default_drag_spread_sigma() -> f64 {
    0.02
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Impact {
    pub restitution: f64,
    pub tangential_friction: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Paddle {
    pub radius_from_pan_axis_m: f64,
    pub face_radius_m: f64,
    pub face_offset_from_tilt_axis_m: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Launcher {
    pub speed_mean_mps: f64,
    pub speed_sigma_mps: f64,
    pub angle_sigma_rad: f64,
    pub height_above_floor_m: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Strike {
    pub zone_height_m: f64,
    pub pan_strike_angle_rad: f64,
    pub target_distance_m: f64,
    /// Where the paddle waits, clear of the launch column, rad.
    #[serde(default = "default_pan_rest_rad")]
    pub pan_rest_rad: f64,
    /// The face angles the planner may choose from, rad.
    #[serde(default = "default_tilt_min_rad")]
    pub tilt_min_rad: f64,
    #[serde(default = "default_tilt_max_rad")]
    pub tilt_max_rad: f64,
    /// The slowest swing the planner uses (the paddle must meet the ball).
    #[serde(default = "default_paddle_speed_min_mps")]
    pub paddle_speed_min_mps: f64,
    /// How long before the predicted strike the plan is made, s.
    #[serde(default = "default_plan_lead_s")]
    pub plan_lead_s: f64,
    /// How each strike's errors move the learned corrections: `bayes` (a
    /// Kalman filter per bias, from the priors below) or `fixed` (a fixed
    /// share of each error, `feedback_gain`).
    #[serde(default)]
    pub feedback_filter: FeedbackFilterKind,
    /// With `feedback_filter = "fixed"`: the share of each observed error
    /// taken into the learned correction.
    #[serde(default = "default_feedback_gain")]
    pub feedback_gain: f64,
    /// The range bias (landing distance less target): its prior σ before
    /// any strike, one strike's scatter about it, its drift per strike, m.
    #[serde(default = "default_feedback_range_m")]
    pub feedback_range_m: BiasPrior,
    /// The lateral bias as a strike-angle error (a lateral error at D is
    /// D·angle), rad.
    #[serde(default = "default_feedback_angle_rad")]
    pub feedback_angle_rad: BiasPrior,
    /// The ball's timing bias (the camera's latency and the zone
    /// prediction's), s.
    #[serde(default = "default_feedback_timing_s")]
    pub feedback_timing_s: BiasPrior,
    /// Where the camera looks from, relative to the paddle's swing.
    #[serde(default)]
    pub camera_line_of_sight: LineOfSight,
    /// How far along the face (a fraction of its radius) a ball may be met
    /// square at the strike angle before the strike angle turns to it.
    #[serde(default = "default_face_square_fraction")]
    pub face_square_fraction: f64,
    /// Per ball, the face is used square only as far as keeps the contact
    /// this many σ of the offsets' uncertainty inside its edge.
    #[serde(default = "default_face_edge_sigmas")]
    pub face_edge_sigmas: f64,
    /// A ball the plan would send further across the target line than this
    /// is let go rather than struck, m (0: every ball within reach is struck).
    #[serde(default)]
    pub lateral_limit_m: f64,
    /// The face angle counts as set within this of the chosen tilt, rad.
    #[serde(default = "default_tilt_ready_tolerance_rad")]
    pub tilt_ready_tolerance_rad: f64,
    /// How well a landing is measured by hand (a tape from the launch
    /// point): its error's standard deviation in range and across, m.
    #[serde(default = "default_landing_tape_sigma_m")]
    pub landing_tape_sigma_m: f64,
    /// The pan's controller for the swing: "lqg" or "model" (or "pid").
    #[serde(default = "default_swing_controller")]
    pub swing_controller: rigloop::ControllerKind,
}

/// How the learned corrections take each strike's error in.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum FeedbackFilterKind {
    /// A scalar Kalman filter per bias: each strike weighed by how much
    /// the estimate knows against how much one strike says.
    #[default]
    Bayes,
    /// A fixed share (`feedback_gain`) of each error.
    Fixed,
}

/// What the feedback assumes of one bias: its σ before any strike, one
/// strike's scatter about it (before the tape's error), and how far it may
/// wander from one strike to the next (one σ), in the bias's unit.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct BiasPrior {
    pub prior: f64,
    pub strike: f64,
    pub drift: f64,
}

pub(super) fn default_feedback_range_m() -> BiasPrior {
    BiasPrior {
        prior: 0.06,
        strike: 0.06,
        drift: 0.005,
    }
}

pub(super) fn default_feedback_angle_rad() -> BiasPrior {
    BiasPrior {
        prior: 0.03,
        strike: 0.05,
        drift: 0.002,
    }
}

pub(super) fn default_feedback_timing_s() -> BiasPrior {
    BiasPrior {
        prior: 0.015,
        strike: 0.004,
        drift: 0.0005,
    }
}

pub(super) fn default_landing_tape_sigma_m() -> f64 {
    0.01
}

pub(super) fn default_face_square_fraction() -> f64 {
    0.9
}

pub(super) fn default_face_edge_sigmas() -> f64 {
    2.0
}

pub(super) fn default_swing_controller() -> rigloop::ControllerKind {
    rigloop::ControllerKind::Lqg
}

pub(super) fn default_tilt_ready_tolerance_rad() -> f64 {
    0.004
}

/// The camera's line of sight at the strike angle: along the paddle's
/// radius (it then sees the swing direction and the height), or along the
/// swing (it sees the radial offset and the height).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum LineOfSight {
    #[default]
    Radial,
    Swing,
}

pub(super) fn default_pan_rest_rad() -> f64 {
    -1.0
}
pub(super) fn default_tilt_min_rad() -> f64 {
    0.3
}
pub(super) fn default_tilt_max_rad() -> f64 {
    1.2
}
pub(super) fn default_paddle_speed_min_mps() -> f64 {
    0.3
}
pub(super) fn default_plan_lead_s() -> f64 {
    0.4
}
pub(super) fn default_feedback_gain() -> f64 {
    0.3
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum BallColor {
    White,
    Orange,
    Green,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    pub width_px: u32,
    pub height_px: u32,
    pub frame_rate_hz: f64,
    pub horizontal_fov_deg: f64,
    pub exposure_s: f64,
    pub distance_m: f64,
    pub center_height_m: f64,
    pub noise_sigma: f64,
    pub latency_s: f64,
    pub jitter_s: f64,
    /// Rolling shutter: the time the sensor takes to read its rows out,
    /// top to bottom, s (0: a global shutter, every row exposed at once).
    /// Row `y` is exposed [`Camera::row_delay_s`] after the frame's middle row.
    #[serde(default)]
    pub readout_s: f64,
    /// How far the camera's true frame rate may be from `frame_rate_hz`
    /// (relative, one σ): its frame clock comes from its crystal.
    #[serde(default = "default_frame_rate_tolerance")]
    pub frame_rate_tolerance: f64,
    pub dirt_specks: u32,
    pub ball_color: BallColor,
    /// Pixel format requested from a webcam: a FOURCC ("MJPG", "YUYV") or "auto".
    #[serde(default = "default_pixel_format")]
    pub pixel_format: String,
    /// Ask a webcam for the fixed exposure `exposure_s` (else it keeps its automatic one).
    #[serde(default)]
    pub request_fixed_exposure: bool,
    /// Frames a webcam's driver may queue (1: the newest frame is processed).
    #[serde(default = "default_buffer_frames")]
    pub buffer_frames: u32,
    /// A live camera folder (`--camera-dir`) is held to this many of the
    /// frames taken from it: older taken frames are removed (0: each one
    /// as soon as it is read). Files there before it opened are left.
    #[serde(default = "default_folder_keep_frames")]
    pub folder_keep_frames: u32,
}

impl Camera {
    /// How much later than the frame's middle row the sensor exposed row
    /// `y_px` (pixel centres at whole rows, row 0 at the top), s: rows are
    /// read out evenly over `readout_s`, the first at −readout/2 and the
    /// last at +readout/2. A detection's time is its frame's plus this at
    /// its centroid's row.
    pub fn row_delay_s(&self, y_px: f64) -> f64 {
        row_delay_s(self.readout_s, self.height_px, y_px)
    }
}

/// [`Camera::row_delay_s`] for a sensor of `height_px` rows read out over `readout_s`.
pub fn row_delay_s(readout_s: f64, height_px: u32, y_px: f64) -> f64 {
    if readout_s == 0.0 || height_px < 2 {
        return 0.0;
    }
    readout_s * (y_px / f64::from(height_px - 1) - 0.5)
}

fn default_folder_keep_frames() -> u32 {
    300
}

fn default_frame_rate_tolerance() -> f64 {
    1e-4
}

fn default_pixel_format() -> String {
    "auto".into()
}

fn default_buffer_frames() -> u32 {
    1
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Sim {
    pub encoder_noise_counts: f64,
    pub seed: u64,
    /// The simulated world's physics that the host's models leave out. The
    /// estimators, controllers and planners never read these; the simulated
    /// rig and camera do (through `sim::world`).
    #[serde(default)]
    pub encoder_offset_pan_rad: f64,
    #[serde(default)]
    pub encoder_offset_tilt_rad: f64,
    /// Radial distortion k1 of the simulated camera's lens.
    #[serde(default)]
    pub lens_k1: f64,
    /// Roll of the simulated camera about its optical axis.
    #[serde(default)]
    pub camera_roll_rad: f64,
    /// The same two for the second camera (`[camera2]`), when there is one.
    #[serde(default)]
    pub camera2_lens_k1: f64,
    #[serde(default)]
    pub camera2_roll_rad: f64,
    /// Magnus lift coefficient C_L of a spinning ball (lift = ½ρA·C_L·|v|²).
    #[serde(default)]
    pub magnus_lift_coefficient: f64,
    /// Spin decay rate: dω/dt = −rate·ω.
    #[serde(default)]
    pub spin_decay_per_s: f64,
    /// `--no-render`'s stand-in for the rendered camera and detector.
    #[serde(default)]
    pub detector: SimDetector,
}

/// What `--no-render` adds to the ball's true image centroid in place of
/// rendering and detecting it: the rendered detector's error as `ballstriker
/// sim detector` measured it over rendered worlds (`[sim.detector]`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimDetector {
    /// The centroid error's mean over the worlds measured (detector −
    /// truth), px, across (u) and down (v) the image.
    pub bias_u_px: f64,
    pub bias_v_px: f64,
    /// How far one world's own mean error lies from that (one σ), px: a
    /// world's is drawn once, as its camera's shading and lens make it.
    pub bias_spread_u_px: f64,
    pub bias_spread_v_px: f64,
    /// The part of the error that moves with the ball: the centroid is
    /// where the ball was this much after mid-exposure, s (mean over the
    /// worlds), and one world's own about that (one σ).
    pub time_shift_s: f64,
    pub time_shift_spread_s: f64,
    /// How far one launch's own mean error lies from its world's (one σ),
    /// px: where its track falls on the compression's blocks, the light's
    /// phase.
    pub launch_sigma_u_px: f64,
    pub launch_sigma_v_px: f64,
    /// One frame's error about its launch's mean, the time shift taken
    /// out (one σ), px.
    pub sigma_u_px: f64,
    pub sigma_v_px: f64,
    /// The share of frames with the ball wholly in the detector's band in
    /// which it is not found, and of frames with a detection that is not the ball.
    pub miss_rate: f64,
    pub false_rate: f64,
}

impl Default for SimDetector {
    /// An ideal camera's detector (as measured before the camera had a
    /// webcam's effects): 0.013 and 0.010 px, no bias, nothing missed.
    fn default() -> Self {
        Self {
            bias_u_px: 0.0,
            bias_v_px: 0.0,
            bias_spread_u_px: 0.0,
            bias_spread_v_px: 0.0,
            time_shift_s: 0.0,
            time_shift_spread_s: 0.0,
            launch_sigma_u_px: 0.0,
            launch_sigma_v_px: 0.0,
            sigma_u_px: 0.013,
            sigma_v_px: 0.010,
            miss_rate: 0.0,
            false_rate: 0.0,
        }
    }
}

/// How far the real rig may lie from one profile value: exactly one of a
/// relative half-width, an absolute half-width, or a range. Draws are uniform.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct UncertaintySpec {
    /// The rig's as-built value the draw is centred on (default: the
    /// profile's current value). Calibrations saved into the profile move
    /// the profile's value, not the rig, so a world drawn about this stays put.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub about: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relative: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plus_minus: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<f64>,
}

/// The uncertainty of each uncertain value, by dotted key as in `--set`.
pub type Uncertainty = std::collections::BTreeMap<String, UncertaintySpec>;

/// A whole rig profile. Field names carry units; see `profiles/rpi-2006.toml`
/// for the source of each value.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    pub meta: Meta,
    pub world: World,
    pub servo: Servo,
    pub pan: Axis,
    pub tilt: Axis,
    pub link_a: Link,
    pub link_b: Link,
    pub control: Control,
    pub ball: Ball,
    pub impact: Impact,
    pub paddle: Paddle,
    pub launcher: Launcher,
    pub strike: Strike,
    pub camera: Camera,
    /// A second camera (optional), looking along the other horizontal axis:
    /// perpendicular to `[camera]`'s line of sight, so it sees the ball's
    /// offset along that line of sight. Absent: one camera, as before.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera2: Option<Camera>,
    pub sim: Sim,
    /// What `--world perturbed` draws from; absent means an exact world.
    #[serde(default)]
    pub uncertainty: Uncertainty,
}

impl LineOfSight {
    /// The horizontal axis perpendicular to this one.
    pub fn other(self) -> Self {
        match self {
            LineOfSight::Radial => LineOfSight::Swing,
            LineOfSight::Swing => LineOfSight::Radial,
        }
    }
}

impl Profile {
    /// The rig as its second camera sees it: this profile with `[camera2]`
    /// as its camera (and that camera's simulated lens and roll), looking
    /// along the other horizontal axis. `None` without a `[camera2]`.
    pub fn second_view(&self) -> Option<Profile> {
        let c2 = self.camera2.clone()?;
        let mut q = self.clone();
        q.camera = c2;
        q.camera2 = None;
        q.sim.lens_k1 = self.sim.camera2_lens_k1;
        q.sim.camera_roll_rad = self.sim.camera2_roll_rad;
        q.strike.camera_line_of_sight = self.strike.camera_line_of_sight.other();
        Some(q)
    }
}
