//! The calibration checklist: the steps a rig is calibrated in, what each
//! depends on (declared once, here), the record each run leaves beside the
//! profile, and each step's state — never run, fresh, stale (and why), or
//! failed (and why). Pure but for reading and writing the records file.
//!
//! The latency is measured by the paddle (a marker on the face swung
//! through the view, against the encoders), which rests on neither the
//! launch point nor the drag: its fit takes its own scale and offset across
//! the image. (`calibrate latency --method launches`, from the ball's
//! flights, does rest on both: a height offset trades against a time shift
//! in a parabola. Run it after them.) The test strikes rest on all three.

use crate::profile::{is_shipped, rig_profiles_dir, write_atomic, LoadedProfile, DEFAULT_PROFILE};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The most records kept per step (the newest).
const KEEP_PER_STEP: usize = 20;
/// A step older than this is stale (a month), unless the profile says.
pub const DEFAULT_MAX_AGE_DAYS: f64 = 30.0;

#[derive(Debug, Error)]
pub enum ChecklistError {
    #[error(transparent)]
    Path(#[from] crate::inputs::PathError),
    #[error("{}: not a calibration record file: {message}", path.display())]
    Parse { path: PathBuf, message: String },
    #[error("{}: cannot write: {cause}", path.display())]
    Write {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("no folder for the calibration records: set BALLSTRIKER_RIG_PROFILES or HOME")]
    NoDir,
    #[error("no step '{name}' (steps: {})", Step::ALL.map(|s| s.name()).join(", "))]
    NoStep { name: String },
}

/// One step of the checklist, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Step {
    HostCheck,
    Background,
    CameraScale,
    LaunchPoint,
    Drag,
    Latency,
    FrictionPan,
    FrictionTilt,
    ControllerCheck,
    TestStrikes,
}

impl Step {
    pub const ALL: [Step; 10] = [
        Step::HostCheck,
        Step::Background,
        Step::CameraScale,
        Step::LaunchPoint,
        Step::Drag,
        Step::Latency,
        Step::FrictionPan,
        Step::FrictionTilt,
        Step::ControllerCheck,
        Step::TestStrikes,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Step::HostCheck => "host-check",
            Step::Background => "background",
            Step::CameraScale => "camera-scale",
            Step::LaunchPoint => "launch-point",
            Step::Drag => "drag",
            Step::Latency => "latency",
            Step::FrictionPan => "friction-pan",
            Step::FrictionTilt => "friction-tilt",
            Step::ControllerCheck => "controller-check",
            Step::TestStrikes => "test-strikes",
        }
    }

    pub fn from_name(name: &str) -> Result<Step, ChecklistError> {
        Step::ALL
            .into_iter()
            .find(|s| s.name() == name)
            .ok_or_else(|| ChecklistError::NoStep {
                name: crate::inputs::clip(name),
            })
    }

    /// What it is, for the checklist's rows.
    pub fn title(self) -> &'static str {
        match self {
            Step::HostCheck => "host check",
            Step::Background => "camera background",
            Step::CameraScale => "camera scale (grid or ruler)",
            Step::LaunchPoint => "launch point",
            Step::Drag => "ball drag and camera distance",
            Step::Latency => "camera latency",
            Step::FrictionPan => "pan friction",
            Step::FrictionTilt => "tilt friction",
            Step::ControllerCheck => "controller check (step responses)",
            Step::TestStrikes => "test strikes",
        }
    }

    /// The command that runs it.
    pub fn command(self) -> &'static str {
        match self {
            Step::HostCheck => "ballstriker doctor",
            Step::Background => "ballstriker calibrate background --out DIR",
            Step::CameraScale => "ballstriker calibrate grid|ruler --out FILE",
            Step::LaunchPoint => "ballstriker calibrate launch-point --save",
            Step::Drag => "ballstriker calibrate drag --save",
            Step::Latency => "ballstriker calibrate latency --save",
            Step::FrictionPan => "ballstriker ident friction --axis pan --save",
            Step::FrictionTilt => "ballstriker ident friction --axis tilt --save",
            Step::ControllerCheck => "ballstriker step --axis pan|tilt",
            Step::TestStrikes => "ballstriker strike",
        }
    }

    /// The steps whose results this one's rests on: redoing one of them
    /// (or one of them going stale) makes this one stale.
    pub fn depends_on(self) -> &'static [Step] {
        match self {
            Step::HostCheck => &[],
            Step::Background => &[],
            Step::CameraScale => &[],
            // Read through the profile's camera: its zero does not rest on
            // the scale (see its inputs).
            Step::LaunchPoint => &[],
            Step::Drag => &[Step::LaunchPoint],
            Step::Latency => &[],
            Step::FrictionPan => &[Step::HostCheck],
            Step::FrictionTilt => &[Step::HostCheck],
            Step::ControllerCheck => &[Step::FrictionPan, Step::FrictionTilt],
            Step::TestStrikes => &[
                Step::LaunchPoint,
                Step::Drag,
                Step::Latency,
                Step::ControllerCheck,
            ],
        }
    }

    /// The profile keys its result depends on (a change in one since it
    /// ran makes it stale), besides the keys it writes.
    pub fn input_keys(self) -> &'static [&'static str] {
        match self {
            Step::HostCheck => &["servo.period_s"],
            Step::Background => &[
                "camera.width_px",
                "camera.height_px",
                "camera.exposure_s",
                "camera.pixel_format",
                "camera.ball_color",
            ],
            // A ruler or grid measures the scale in pixels itself: not from
            // the profile's camera distance (which the drag refines).
            Step::CameraScale => &[
                "camera.width_px",
                "camera.height_px",
                "camera.horizontal_fov_deg",
            ],
            // The resting ball's row is an angle below the image centre:
            // the centre's height is that angle times the camera's distance.
            // (A drag that refits the distance carries it along: `carry`.)
            Step::LaunchPoint => &[
                "camera.width_px",
                "camera.height_px",
                "camera.horizontal_fov_deg",
                "camera.distance_m",
            ],
            // Its fit scales the heights about the image centre's height
            // (and its save carries that height to the distance it fits).
            Step::Drag => &[
                "camera.center_height_m",
                "camera.horizontal_fov_deg",
                "camera.frame_rate_hz",
                "ball.mass_kg",
                "ball.diameter_m",
                "ball.air_density_kg_m3",
                "world.gravity_mps2",
            ],
            // The paddle's geometry and the frame clock: the camera's scale
            // and offset across the image are the fit's own.
            Step::Latency => &[
                "camera.frame_rate_hz",
                "paddle.radius_from_pan_axis_m",
                "strike.pan_strike_angle_rad",
                "strike.camera_line_of_sight",
                "pan.encoder_counts_per_rev",
                "ball.diameter_m",
            ],
            Step::FrictionPan => &[
                "pan.gear_ratio",
                "pan.motor_torque_constant_nm_per_a",
                "pan.amplifier_gain_a_per_v",
                "pan.motor_inertia_kg_m2",
                "pan.encoder_counts_per_rev",
            ],
            Step::FrictionTilt => &[
                "tilt.gear_ratio",
                "tilt.motor_torque_constant_nm_per_a",
                "tilt.amplifier_gain_a_per_v",
                "tilt.motor_inertia_kg_m2",
                "tilt.encoder_counts_per_rev",
            ],
            Step::ControllerCheck => &[
                "control.pan_controller",
                "control.tilt_controller",
                "control.pid_pan.kp_nm_per_rad",
                "control.pid_pan.kd_nm_s_per_rad",
                "control.pid_tilt.kp_nm_per_rad",
                "control.pid_tilt.kd_nm_s_per_rad",
            ],
            Step::TestStrikes => &[
                "strike.zone_height_m",
                "strike.pan_strike_angle_rad",
                "strike.swing_controller",
            ],
        }
    }

    /// The profile keys it writes when its result is saved.
    pub fn writes_keys(self) -> &'static [&'static str] {
        match self {
            Step::LaunchPoint => &["camera.center_height_m"],
            Step::Drag => &["ball.drag_coefficient", "camera.distance_m"],
            Step::Latency => &["camera.latency_s"],
            Step::FrictionPan => &[
                "pan.friction.coulomb_positive_nm",
                "pan.friction.viscous_positive_nm_s_per_rad",
                "pan.friction.coulomb_negative_nm",
                "pan.friction.viscous_negative_nm_s_per_rad",
            ],
            Step::FrictionTilt => &[
                "tilt.friction.coulomb_positive_nm",
                "tilt.friction.viscous_positive_nm_s_per_rad",
                "tilt.friction.coulomb_negative_nm",
                "tilt.friction.viscous_negative_nm_s_per_rad",
            ],
            _ => &[],
        }
    }
}

/// How a run of a step ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "outcome", content = "reason")]
pub enum Outcome {
    Ok,
    Failed(String),
}

/// One run of a step, kept beside the profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    pub step: Step,
    /// When it ran: RFC 3339 (UTC) and Unix seconds.
    pub ran_at: String,
    pub ran_at_unix_s: f64,
    /// The rig it ran on (`sim`, `serial:/dev/ttyUSB0`).
    pub rig: String,
    #[serde(flatten)]
    pub outcome: Outcome,
    /// The values it measured (profile keys or named figures).
    #[serde(default)]
    pub values: BTreeMap<String, f64>,
    /// Each value's 95 % interval, where it has one.
    #[serde(default)]
    pub ci95: BTreeMap<String, [f64; 2]>,
    /// The profile's values of the keys it saved, before it saved them.
    #[serde(default)]
    pub previous: BTreeMap<String, f64>,
    /// Its input keys' and written keys' values (as TOML text) when it ran.
    #[serde(default)]
    pub inputs: BTreeMap<String, String>,
    /// SHA-256 of those inputs.
    #[serde(default)]
    pub inputs_hash: String,
    /// The runs' log folders, where it has them (a sweep, a step, strikes).
    #[serde(default)]
    pub run_logs: Vec<String>,
    /// What else it wrote, where it has that (the background's folder, a
    /// ruler's file): the background's is compared with the camera's view.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub files: Vec<String>,
    /// Not measured but carried from an earlier run by another step's save
    /// (the launch point to the drag's new camera distance): how.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub carried: Option<String>,
}

impl StepRecord {
    /// A record of `step` run now on `rig` against `loaded` (whose input
    /// and written keys are kept), after its values were saved into it.
    pub fn now(step: Step, rig: &str, loaded: &LoadedProfile, outcome: Outcome) -> Self {
        let now = time::OffsetDateTime::now_utc();
        let inputs = watched_values(step, loaded);
        Self {
            step,
            ran_at: now
                .format(&time::format_description::well_known::Rfc3339)
                .unwrap_or_default(),
            ran_at_unix_s: now.unix_timestamp_nanos() as f64 * 1e-9,
            rig: rig.to_string(),
            outcome,
            values: BTreeMap::new(),
            ci95: BTreeMap::new(),
            previous: BTreeMap::new(),
            inputs_hash: hash(&inputs),
            inputs,
            run_logs: Vec::new(),
            files: Vec::new(),
            carried: None,
        }
    }

    pub fn with_values<'a>(mut self, values: impl IntoIterator<Item = (&'a str, f64)>) -> Self {
        self.values
            .extend(values.into_iter().map(|(k, v)| (k.to_string(), v)));
        self
    }

    pub fn with_ci95(mut self, key: &str, ci: [f64; 2]) -> Self {
        self.ci95.insert(key.to_string(), ci);
        self
    }

    pub fn with_run_log(mut self, dir: &str) -> Self {
        self.run_logs.push(dir.to_string());
        self
    }

    pub fn with_file(mut self, path: &str) -> Self {
        self.files.push(path.to_string());
        self
    }
}

fn hash(inputs: &BTreeMap<String, String>) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    for (k, v) in inputs {
        h.update(k.as_bytes());
        h.update(b"=");
        h.update(v.as_bytes());
        h.update(b"\n");
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// The value of dotted `key` in the profile's effective TOML, as TOML text
/// (`<missing>` when it has none).
pub fn key_text(doc: &toml::Table, key: &str) -> String {
    let mut parts = key.split('.');
    let mut cur: Option<&toml::Value> = parts.next().and_then(|p| doc.get(p));
    for p in parts {
        cur = cur.and_then(|v| v.get(p));
    }
    cur.map_or_else(|| "<missing>".into(), |v| v.to_string())
}

/// The keys a step watches (its inputs and what it writes), as they are.
fn watched_values(step: Step, loaded: &LoadedProfile) -> BTreeMap<String, String> {
    let doc: toml::Table = loaded.text.parse().unwrap_or_default();
    step.input_keys()
        .iter()
        .chain(step.writes_keys())
        .map(|k| (k.to_string(), key_text(&doc, k)))
        .collect()
}

/// Every step's runs, oldest first.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Records {
    pub steps: BTreeMap<Step, Vec<StepRecord>>,
}

impl Records {
    pub fn latest(&self, step: Step) -> Option<&StepRecord> {
        self.steps.get(&step).and_then(|v| v.last())
    }

    pub fn push(&mut self, rec: StepRecord) {
        let v = self.steps.entry(rec.step).or_default();
        v.push(rec);
        let extra = v.len().saturating_sub(KEEP_PER_STEP);
        v.drain(..extra);
    }

    /// The records file: absent is empty.
    pub fn load(path: &Path) -> Result<Records, ChecklistError> {
        if !path.exists() {
            return Ok(Records::default());
        }
        let text = crate::inputs::read_config(path)?;
        serde_json::from_str(&text).map_err(|e| ChecklistError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }

    /// Write atomically.
    pub fn save(&self, path: &Path) -> Result<(), ChecklistError> {
        let text = serde_json::to_string_pretty(self).unwrap_or_default();
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|cause| ChecklistError::Write {
                path: dir.to_path_buf(),
                cause,
            })?;
        }
        write_atomic(path, &text).map_err(|cause| ChecklistError::Write {
            path: path.to_path_buf(),
            cause,
        })
    }
}

/// Where a profile's calibration records are kept: beside the file its
/// saves go to (`<stem>.calibration.json`): its own folder, or for a
/// shipped profile or the built-in copy the rig's own profiles folder.
pub fn records_path(profile_path: Option<&Path>) -> Result<PathBuf, ChecklistError> {
    let name = profile_path
        .and_then(|p| p.file_stem())
        .and_then(|s| s.to_str())
        .unwrap_or(DEFAULT_PROFILE)
        .to_string();
    let dir = match profile_path {
        Some(p) if !is_shipped(p) => p
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from(".")),
        _ => rig_profiles_dir().ok_or(ChecklistError::NoDir)?,
    };
    let dir = if dir.as_os_str().is_empty() {
        PathBuf::from(".")
    } else {
        dir
    };
    Ok(dir.join(format!("{name}.calibration.json")))
}

/// Add `rec` to the records kept beside `profile_path`'s profile; the file.
pub fn record(profile_path: Option<&Path>, rec: StepRecord) -> Result<PathBuf, ChecklistError> {
    let path = records_path(profile_path)?;
    let mut all = Records::load(&path)?;
    all.push(rec);
    all.save(&path)?;
    Ok(path)
}

/// Add run folders to `step`'s latest record beside `profile_path`'s
/// profile, when its latest run is ok and ran in the last `within_s`
/// (the record a saving command has just written); false when there is
/// none such.
pub fn add_run_logs(
    profile_path: Option<&Path>,
    step: Step,
    logs: &[String],
    now_unix_s: f64,
    within_s: f64,
) -> Result<bool, ChecklistError> {
    let path = records_path(profile_path)?;
    let mut all = Records::load(&path)?;
    let Some(last) = all.steps.get_mut(&step).and_then(|v| v.last_mut()) else {
        return Ok(false);
    };
    if last.outcome != Outcome::Ok || now_unix_s - last.ran_at_unix_s > within_s {
        return Ok(false);
    }
    last.run_logs.extend(logs.iter().cloned());
    all.save(&path)?;
    Ok(true)
}

/// The launch point carried to a new camera distance.
///
/// The launch point reads the resting ball's row: an angle below the image
/// centre, which the profile's camera distance turns into the centre's
/// height (`camera.center_height_m`). A drag that refits the distance by a
/// ratio moves that height by the same ratio, and with it saved the
/// resting ball still reads zero: the launch point's measurement, at the
/// new distance, without a new run. (Left behind, a 1.7 % distance change
/// reads every height about 19 mm off.)
#[derive(Debug, Clone, PartialEq)]
pub struct Carry {
    pub distance_m: [f64; 2],
    pub center_height_m: [f64; 2],
    /// The launch point's run it carries (its interval and logs).
    from: StepRecord,
}

/// The image centre's height read at `from_distance_m`, at `to_distance_m`:
/// the resting ball's angle below the centre is what was measured.
pub fn center_height_at(center_height_m: f64, from_distance_m: f64, to_distance_m: f64) -> f64 {
    center_height_m * to_distance_m / from_distance_m
}

/// The key the launch point writes and a carry moves.
const CENTER_HEIGHT_KEY: &str = "camera.center_height_m";

impl Carry {
    /// The carry a save of `new_distance_m` into `loaded` brings, when the
    /// profile's centre height is still the launch point's own (its latest
    /// run went well and saved the value the profile holds). `None` when
    /// the distance does not change, the launch point never ran, or the
    /// height was set some other way since (by hand, it is not an angle).
    pub fn for_distance(
        loaded: &LoadedProfile,
        records: &Records,
        new_distance_m: f64,
    ) -> Option<Carry> {
        let cam = &loaded.profile.camera;
        let last = records.latest(Step::LaunchPoint)?;
        let saved = *last.values.get(CENTER_HEIGHT_KEY)?;
        let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0);
        if last.outcome != Outcome::Ok
            || !same(saved, cam.center_height_m)
            || !(new_distance_m.is_finite() && new_distance_m > 0.0 && cam.distance_m > 0.0)
            || same(new_distance_m, cam.distance_m)
        {
            return None;
        }
        Some(Carry {
            distance_m: [cam.distance_m, new_distance_m],
            center_height_m: [
                cam.center_height_m,
                center_height_at(cam.center_height_m, cam.distance_m, new_distance_m),
            ],
            from: last.clone(),
        })
    }

    /// The carry `step`'s save of `values` brings: one that writes the
    /// camera distance (the drag) moves a launch point measured at the old.
    pub fn for_save<'a>(
        step: Step,
        loaded: &LoadedProfile,
        records: &Records,
        mut values: impl Iterator<Item = (&'a str, f64)>,
    ) -> Option<Carry> {
        if step == Step::LaunchPoint {
            return None;
        }
        let (_, d) = values.find(|(k, _)| *k == "camera.distance_m")?;
        Carry::for_distance(loaded, records, d)
    }

    /// The value to save with the distance.
    pub fn value(&self) -> (&'static str, f64) {
        (CENTER_HEIGHT_KEY, self.center_height_m[1])
    }

    /// How, in a line.
    pub fn describe(&self) -> String {
        format!(
            "launch point carried to camera.distance_m {:.4} m: camera.center_height_m {:.4} → {:.4} m",
            self.distance_m[1], self.center_height_m[0], self.center_height_m[1]
        )
    }

    /// The launch point's record for the carried value, against the profile
    /// as saved: record it before the step whose save carried it, so that
    /// step is not older than what it rests on.
    pub fn record(&self, rig: &str, saved: &LoadedProfile, by: Step) -> StepRecord {
        let ratio = self.center_height_m[1] / self.center_height_m[0];
        let mut rec = StepRecord::now(Step::LaunchPoint, rig, saved, Outcome::Ok)
            .with_values([(CENTER_HEIGHT_KEY, self.center_height_m[1])]);
        if let Some([lo, hi]) = self.from.ci95.get(CENTER_HEIGHT_KEY) {
            let (a, b) = (lo * ratio, hi * ratio);
            rec = rec.with_ci95(CENTER_HEIGHT_KEY, [a.min(b), a.max(b)]);
        }
        rec.previous
            .insert(CENTER_HEIGHT_KEY.to_string(), self.center_height_m[0]);
        rec.run_logs = self.from.run_logs.clone();
        rec.carried = Some(format!(
            "carried by {} from camera.distance_m {:.4} to {:.4} m (measured {})",
            by.name(),
            self.distance_m[0],
            self.distance_m[1],
            self.from.ran_at
        ));
        rec
    }
}

/// A step's state.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum State {
    Never,
    Fresh,
    Stale,
    Failed,
}

/// A step's row: its state, why, and its last run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepStatus {
    pub step: Step,
    pub title: &'static str,
    pub state: State,
    pub reason: String,
    pub command: &'static str,
    pub last_run: Option<String>,
}

/// Every step's state against the profile as it is now, `now_unix_s`.
pub fn status(loaded: &LoadedProfile, records: &Records, now_unix_s: f64) -> Vec<StepStatus> {
    let max_age_s = DEFAULT_MAX_AGE_DAYS * 86_400.0;
    let mut out: Vec<StepStatus> = Vec::new();
    for step in Step::ALL {
        let row = |state, reason: String| StepStatus {
            step,
            title: step.title(),
            state,
            reason,
            command: step.command(),
            last_run: records.latest(step).map(|r| r.ran_at.clone()),
        };
        let Some(last) = records.latest(step) else {
            out.push(row(State::Never, "never run".into()));
            continue;
        };
        if let Outcome::Failed(why) = &last.outcome {
            out.push(row(State::Failed, format!("failed: {why}")));
            continue;
        }
        let now = watched_values(step, loaded);
        let changed: Vec<String> = now
            .iter()
            .filter_map(|(k, v)| {
                let was = last.inputs.get(k)?;
                (was != v).then(|| format!("{k} changed ({was} → {v})"))
            })
            .collect();
        let redone: Vec<String> = step
            .depends_on()
            .iter()
            .filter_map(|d| {
                let dep = records.latest(*d)?;
                (dep.ran_at_unix_s > last.ran_at_unix_s)
                    .then(|| format!("{} was redone after it", d.name()))
            })
            .collect();
        let stale_deps: Vec<String> = step
            .depends_on()
            .iter()
            .filter_map(|d| {
                let s = out.iter().find(|r| r.step == *d)?;
                (s.state == State::Stale).then(|| format!("{} is stale", d.name()))
            })
            .collect();
        let age_s = now_unix_s - last.ran_at_unix_s;
        let mut reasons = changed;
        reasons.extend(redone);
        reasons.extend(stale_deps);
        if age_s > max_age_s {
            reasons.push(format!(
                "older than {DEFAULT_MAX_AGE_DAYS} days ({:.0} days)",
                age_s / 86_400.0
            ));
        }
        if reasons.is_empty() {
            let ran = format!("ran {} on {}", last.ran_at, last.rig);
            out.push(row(
                State::Fresh,
                match &last.carried {
                    Some(how) => format!("{ran}, {how}"),
                    None => ran,
                },
            ));
        } else {
            out.push(row(State::Stale, reasons.join("; ")));
        }
    }
    out
}

/// The folder the background step saved its background into, by its
/// latest run's record (none: never run, failed, or no folder recorded).
pub fn saved_background(records: &Records) -> Option<PathBuf> {
    let last = records.latest(Step::Background)?;
    (last.outcome == Outcome::Ok)
        .then(|| last.files.first().map(PathBuf::from))
        .flatten()
}

/// What the camera's view says of the saved background.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "view", content = "detail")]
pub enum BackgroundView {
    /// Compared with a few current frames: `differs`, and what was found.
    Compared { differs: bool, found: String },
    /// The saved background cannot be read or compared (gone, another
    /// size): it is no background of this view.
    Unusable(String),
    /// The camera gave no frames: nothing is said of the background.
    NoCamera(String),
}

impl BackgroundView {
    /// Why the background is stale by the view, if it is.
    pub fn stale_reason(&self) -> Option<String> {
        match self {
            BackgroundView::Compared {
                differs: true,
                found,
            } => Some(format!(
                "the view differs from the saved background: {found}"
            )),
            BackgroundView::Unusable(why) => Some(format!(
                "the saved background does not compare with the camera's view: {why}"
            )),
            _ => None,
        }
    }
}

/// Mark the background stale by the camera's view (a run that is fresh or
/// stale; one never run or failed stays so), and the steps resting on it.
pub fn apply_background_view(rows: &mut [StepStatus], view: &BackgroundView) {
    let Some(why) = view.stale_reason() else {
        return;
    };
    let mut stale = vec![Step::Background];
    for r in rows.iter_mut() {
        let rests = r.step.depends_on().iter().any(|d| stale.contains(d));
        let (reason, extra) = if r.step == Step::Background {
            (why.clone(), true)
        } else if rests {
            (
                format!("{} is stale", Step::Background.name()),
                r.state == State::Fresh || r.state == State::Stale,
            )
        } else {
            continue;
        };
        match r.state {
            State::Fresh => {
                r.state = State::Stale;
                r.reason = reason;
            }
            State::Stale if extra => r.reason = format!("{}; {reason}", r.reason),
            _ => continue,
        }
        stale.push(r.step);
    }
}

/// The first step listed before `step` that is not fresh, if any: a step
/// run out of order says which should come first, and why.
pub fn should_come_first(rows: &[StepStatus], step: Step) -> Option<String> {
    step.depends_on().iter().find_map(|d| {
        let r = rows.iter().find(|r| r.step == *d)?;
        (r.state != State::Fresh).then(|| {
            format!(
                "{} should come first ({}): {} rests on it",
                d.name(),
                r.reason,
                step.name()
            )
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn loaded(sets: &[&str]) -> LoadedProfile {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        crate::profile::parse_with_overrides(crate::profile::EMBEDDED_DEFAULT, "t", &sets).unwrap()
    }

    fn all_fresh(l: &LoadedProfile) -> Records {
        let mut r = Records::default();
        for (i, step) in Step::ALL.into_iter().enumerate() {
            let mut rec = StepRecord::now(step, "sim", l, Outcome::Ok);
            rec.ran_at_unix_s = 1000.0 + i as f64;
            r.push(rec);
        }
        r
    }

    #[test]
    fn a_fresh_profile_has_every_step_never_run() {
        let rows = status(&loaded(&[]), &Records::default(), 0.0);
        assert_eq!(rows.len(), 10);
        assert!(rows
            .iter()
            .all(|r| r.state == State::Never && !r.reason.is_empty()));
    }

    #[test]
    fn editing_the_camera_distance_makes_exactly_its_dependants_stale() {
        let before = loaded(&[]);
        let recs = all_fresh(&before);
        let rows = status(&before, &recs, 2000.0);
        assert!(rows.iter().all(|r| r.state == State::Fresh), "{rows:#?}");
        let after = loaded(&["camera.distance_m=3.6"]);
        let rows = status(&after, &recs, 2000.0);
        let stale: Vec<Step> = rows
            .iter()
            .filter(|r| r.state == State::Stale)
            .map(|r| r.step)
            .collect();
        assert_eq!(stale, [Step::LaunchPoint, Step::Drag, Step::TestStrikes]);
        let drag = rows.iter().find(|r| r.step == Step::Drag).unwrap();
        assert!(
            drag.reason
                .contains("camera.distance_m changed (3.5 → 3.6)"),
            "{}",
            drag.reason
        );
        let strikes = rows.iter().find(|r| r.step == Step::TestStrikes).unwrap();
        assert!(
            strikes.reason.contains("drag is stale"),
            "{}",
            strikes.reason
        );
        assert!(rows
            .iter()
            .filter(|r| { [Step::FrictionPan, Step::CameraScale, Step::Latency].contains(&r.step) })
            .all(|r| r.state == State::Fresh));
    }

    #[test]
    fn a_step_redone_makes_what_rests_on_it_stale_and_out_of_order_says_why() {
        let l = loaded(&[]);
        let mut recs = all_fresh(&l);
        let mut again = StepRecord::now(Step::LaunchPoint, "sim", &l, Outcome::Ok);
        again.ran_at_unix_s = 5000.0;
        recs.push(again);
        let rows = status(&l, &recs, 6000.0);
        let drag = rows.iter().find(|r| r.step == Step::Drag).unwrap();
        assert_eq!(drag.state, State::Stale);
        assert!(drag.reason.contains("launch-point was redone after it"));
        let why = should_come_first(&rows, Step::TestStrikes).unwrap();
        assert!(why.starts_with("drag should come first"), "{why}");
        // The latency by the paddle rests on neither.
        assert_eq!(should_come_first(&rows, Step::Latency), None);
        // Old records go stale by age.
        let rows = status(&l, &recs, 5000.0 + 31.0 * 86_400.0);
        let lp = rows.iter().find(|r| r.step == Step::LaunchPoint).unwrap();
        assert!(lp.reason.contains("older than"), "{}", lp.reason);
    }

    #[test]
    fn a_failed_run_says_why_and_records_read_back() {
        let l = loaded(&[]);
        let mut recs = Records::default();
        recs.push(StepRecord::now(
            Step::Latency,
            "sim",
            &l,
            Outcome::Failed("no ball seen".into()),
        ));
        let rows = status(&l, &recs, 0.0);
        let lat = rows.iter().find(|r| r.step == Step::Latency).unwrap();
        assert_eq!(lat.state, State::Failed);
        assert!(lat.reason.contains("no ball seen"));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rig.calibration.json");
        recs.save(&path).unwrap();
        assert_eq!(Records::load(&path).unwrap(), recs);
        std::fs::write(&path, "{").unwrap();
        let e = Records::load(&path).unwrap_err().to_string();
        assert!(e.contains("rig.calibration.json"), "{e}");
    }

    #[test]
    fn a_background_whose_view_changed_goes_stale_with_the_reason_and_a_matching_one_stays_fresh() {
        let l = loaded(&[]);
        let mut recs = all_fresh(&l);
        assert_eq!(saved_background(&recs), None);
        let mut bg = StepRecord::now(Step::Background, "sim", &l, Outcome::Ok).with_file("/bg");
        bg.ran_at_unix_s = 1500.0;
        recs.push(bg);
        assert_eq!(saved_background(&recs), Some(PathBuf::from("/bg")));
        let fresh = status(&l, &recs, 2000.0);
        let state = |rows: &[StepStatus], s: Step| {
            let r = rows.iter().find(|r| r.step == s).unwrap();
            (r.state.clone(), r.reason.clone())
        };
        let mut rows = fresh.clone();
        apply_background_view(
            &mut rows,
            &BackgroundView::Compared {
                differs: false,
                found: "0.000 % of pixels changed".into(),
            },
        );
        assert_eq!(rows, fresh);
        apply_background_view(&mut rows, &BackgroundView::NoCamera("no frames".into()));
        assert_eq!(rows, fresh);
        apply_background_view(
            &mut rows,
            &BackgroundView::Compared {
                differs: true,
                found: "0.077 % of pixels changed by more than 12 grey levels".into(),
            },
        );
        let (st, why) = state(&rows, Step::Background);
        assert_eq!(st, State::Stale);
        assert_eq!(
            why,
            "the view differs from the saved background: 0.077 % of pixels changed by more than 12 grey levels"
        );
        // Only the background: nothing rests on it.
        assert_eq!(
            rows.iter().filter(|r| r.state != State::Fresh).count(),
            1,
            "{rows:#?}"
        );
        // A background stale already keeps its reasons and gains this one.
        let mut rows = status(&l, &recs, 1500.0 + 31.0 * 86_400.0);
        apply_background_view(&mut rows, &BackgroundView::Unusable("gone".into()));
        let (st, why) = state(&rows, Step::Background);
        assert_eq!(st, State::Stale);
        assert!(
            why.starts_with("older than") && why.ends_with("camera's view: gone"),
            "{why}"
        );
        // Never run: nothing to compare, it stays never run.
        let mut rows = status(&l, &Records::default(), 0.0);
        apply_background_view(&mut rows, &BackgroundView::Unusable("gone".into()));
        assert_eq!(state(&rows, Step::Background).0, State::Never);
    }

    #[test]
    fn a_drag_that_moves_the_camera_distance_carries_the_launch_point_and_leaves_it_fresh() {
        let before = loaded(&["camera.center_height_m=1.1", "camera.distance_m=3.5"]);
        let mut recs = all_fresh(&before);
        // The launch point's run saved the height the profile holds.
        let mut lp = StepRecord::now(Step::LaunchPoint, "sim", &before, Outcome::Ok)
            .with_values([("camera.center_height_m", 1.1)])
            .with_ci95("camera.center_height_m", [1.08, 1.12]);
        lp.ran_at_unix_s = 1003.5;
        recs.push(lp);
        let drag = [("ball.drag_coefficient", 0.5), ("camera.distance_m", 3.57)];
        let carry = Carry::for_save(Step::Drag, &before, &recs, drag.into_iter()).unwrap();
        assert_eq!(carry.distance_m, [3.5, 3.57]);
        assert!((carry.center_height_m[1] - 1.1 * 3.57 / 3.5).abs() < 1e-12);
        assert_eq!(carry.value().0, "camera.center_height_m");
        // Saved: the distance and the carried height; the carry's record
        // first, then the drag's.
        let h = format!("camera.center_height_m={}", carry.center_height_m[1]);
        let saved = loaded(&[&h, "camera.distance_m=3.57", "ball.drag_coefficient=0.5"]);
        let mut rec = carry.record("sim", &saved, Step::Drag);
        rec.ran_at_unix_s = 3000.0;
        assert_eq!(rec.previous["camera.center_height_m"], 1.1);
        let [lo, hi] = rec.ci95["camera.center_height_m"];
        assert!((lo - 1.08 * 1.02).abs() < 1e-12 && (hi - 1.12 * 1.02).abs() < 1e-12);
        recs.push(rec);
        let mut d = StepRecord::now(Step::Drag, "sim", &saved, Outcome::Ok);
        d.ran_at_unix_s = 3000.0;
        recs.push(d);
        let rows = status(&saved, &recs, 3001.0);
        let st = |s: Step| rows.iter().find(|r| r.step == s).unwrap().clone();
        assert_eq!(st(Step::LaunchPoint).state, State::Fresh, "{rows:#?}");
        assert!(st(Step::LaunchPoint)
            .reason
            .contains("carried by drag from camera.distance_m 3.5000 to 3.5700 m"));
        assert_eq!(st(Step::Drag).state, State::Fresh, "{rows:#?}");
        // What rests on them was not redone: it goes stale, saying why.
        assert_eq!(st(Step::TestStrikes).state, State::Stale);
        // Saved without the carry, the launch point goes stale by the key.
        let bare = loaded(&["camera.center_height_m=1.1", "camera.distance_m=3.57"]);
        let mut recs2 = all_fresh(&before);
        let mut d = StepRecord::now(Step::Drag, "sim", &bare, Outcome::Ok);
        d.ran_at_unix_s = 3000.0;
        recs2.push(d);
        let rows = status(&bare, &recs2, 3001.0);
        let lp = rows.iter().find(|r| r.step == Step::LaunchPoint).unwrap();
        assert_eq!(lp.state, State::Stale);
        assert!(
            lp.reason.contains("camera.distance_m changed"),
            "{}",
            lp.reason
        );
        // The records read back with the carry.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rig.calibration.json");
        recs.save(&path).unwrap();
        assert_eq!(Records::load(&path).unwrap(), recs);
    }

    #[test]
    fn no_carry_without_a_launch_point_of_the_profiles_height_or_a_new_distance() {
        let l = loaded(&["camera.center_height_m=1.1", "camera.distance_m=3.5"]);
        let drag = [("camera.distance_m", 3.6)];
        // Never run (all_fresh's launch point saved no height value).
        assert_eq!(
            Carry::for_save(Step::Drag, &l, &Records::default(), drag.into_iter()),
            None
        );
        let mut recs = all_fresh(&l);
        assert_eq!(
            Carry::for_save(Step::Drag, &l, &recs, drag.into_iter()),
            None
        );
        // A launch point whose height was edited by hand since.
        recs.push(
            StepRecord::now(Step::LaunchPoint, "sim", &l, Outcome::Ok)
                .with_values([("camera.center_height_m", 1.05)]),
        );
        assert_eq!(
            Carry::for_save(Step::Drag, &l, &recs, drag.into_iter()),
            None
        );
        // A failed launch point.
        recs.push(StepRecord::now(
            Step::LaunchPoint,
            "sim",
            &l,
            Outcome::Failed("no ball".into()),
        ));
        assert_eq!(
            Carry::for_save(Step::Drag, &l, &recs, drag.into_iter()),
            None
        );
        // Its own height and the same distance: nothing moves.
        recs.push(
            StepRecord::now(Step::LaunchPoint, "sim", &l, Outcome::Ok)
                .with_values([("camera.center_height_m", 1.1)]),
        );
        let same = [("camera.distance_m", 3.5)];
        assert_eq!(
            Carry::for_save(Step::Drag, &l, &recs, same.into_iter()),
            None
        );
        assert!(Carry::for_save(Step::Drag, &l, &recs, drag.into_iter()).is_some());
        // Only a save that writes the distance carries.
        let lat = [("camera.latency_s", 0.03)];
        assert_eq!(
            Carry::for_save(Step::Latency, &l, &recs, lat.into_iter()),
            None
        );
    }
}
