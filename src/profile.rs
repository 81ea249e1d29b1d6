//! Rig profiles: every physical and control parameter of one rig, loaded from
//! TOML, overridden per run with `--set`, and validated once so the rest of the
//! crate can trust them. Errors name the file, the line and the dotted key.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The name of the profile used when none is given.
pub const DEFAULT_PROFILE: &str = "rpi-2006";

/// The profile built into the binary, so the simulated rig works from any directory.
pub const EMBEDDED_DEFAULT: &str = include_str!("../profiles/rpi-2006.toml");

#[derive(Debug, Error, Clone, PartialEq)]
pub enum ProfileError {
    #[error("{file}: cannot read: {reason}")]
    Io { file: String, reason: String },
    #[error("{file}:{line}: TOML syntax: {message}")]
    Syntax {
        file: String,
        line: usize,
        message: String,
    },
    #[error("{file}:{line}: {key}: {message}")]
    Invalid {
        file: String,
        line: usize,
        key: String,
        message: String,
    },
    #[error("--set {key}: {message}")]
    Override { key: String, message: String },
    #[error("profile '{name}' not found (looked for {looked})")]
    NotFound { name: String, looked: String },
}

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

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Control {
    pub tilt_setpoint_rad: f64,
    pub pid_pan: Pid,
    pub pid_tilt: Pid,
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
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum BallColor {
    White,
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
    pub dirt_specks: u32,
    pub ball_color: BallColor,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Sim {
    pub encoder_noise_counts: f64,
    pub seed: u64,
}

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
    pub sim: Sim,
}

/// A loaded profile with where it came from and its effective TOML text.
#[derive(Debug, Clone)]
pub struct LoadedProfile {
    pub profile: Profile,
    /// Where it was read from (`<embedded>` for the built-in default).
    pub source: String,
    /// The path on disk, when there is one (needed to save back into it).
    pub path: Option<PathBuf>,
    /// The effective TOML document (file plus overrides), comments kept.
    pub text: String,
}

impl LoadedProfile {
    /// SHA-256 of the effective TOML text, hex.
    pub fn hash_hex(&self) -> String {
        let digest = Sha256::digest(self.text.as_bytes());
        digest.iter().map(|b| format!("{b:02x}")).collect()
    }
}

/// Find a profile by name (in `profiles/`, next to the current directory or the
/// executable) or by path. The default name falls back to the embedded copy.
pub fn resolve(name_or_path: &str) -> Result<(String, Option<PathBuf>, String), ProfileError> {
    let as_path = Path::new(name_or_path);
    let looks_like_path = name_or_path.contains('/') || name_or_path.ends_with(".toml");
    let mut candidates: Vec<PathBuf> = Vec::new();
    if looks_like_path {
        candidates.push(as_path.to_path_buf());
    } else {
        candidates.push(Path::new("profiles").join(format!("{name_or_path}.toml")));
        if let Ok(dir) = std::env::var("BALLSTRIKER_PROFILES") {
            candidates.push(Path::new(&dir).join(format!("{name_or_path}.toml")));
        }
        candidates.push(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("profiles")
                .join(format!("{name_or_path}.toml")),
        );
    }
    for c in &candidates {
        if c.is_file() {
            let text = std::fs::read_to_string(c).map_err(|e| ProfileError::Io {
                file: c.display().to_string(),
                reason: e.to_string(),
            })?;
            return Ok((c.display().to_string(), Some(c.clone()), text));
        }
    }
    if !looks_like_path && name_or_path == DEFAULT_PROFILE {
        return Ok(("<embedded>".into(), None, EMBEDDED_DEFAULT.to_string()));
    }
    if looks_like_path {
        return Err(ProfileError::Io {
            file: name_or_path.into(),
            reason: "no such file".into(),
        });
    }
    Err(ProfileError::NotFound {
        name: name_or_path.into(),
        looked: candidates
            .iter()
            .map(|c| c.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
    })
}

/// Load, override and validate a profile by name or path.
pub fn load(name_or_path: &str, overrides: &[String]) -> Result<LoadedProfile, ProfileError> {
    let (source, path, text) = resolve(name_or_path)?;
    let mut loaded = parse_with_overrides(&text, &source, overrides)?;
    loaded.path = path;
    Ok(loaded)
}

/// Parse a profile's text (for `source`, used in messages) with no overrides.
pub fn parse(text: &str, source: &str) -> Result<LoadedProfile, ProfileError> {
    parse_with_overrides(text, source, &[])
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// Parse `text`, apply `section.key=value` overrides, deserialize and validate.
pub fn parse_with_overrides(
    text: &str,
    source: &str,
    overrides: &[String],
) -> Result<LoadedProfile, ProfileError> {
    let mut doc: toml_edit::DocumentMut =
        text.parse()
            .map_err(|e: toml_edit::TomlError| ProfileError::Syntax {
                file: source.into(),
                line: e.span().map(|s| line_of(text, s.start)).unwrap_or(1),
                message: e.message().to_string(),
            })?;
    let mut overridden: Vec<String> = Vec::new();
    for ov in overrides {
        let key = apply_override(&mut doc, ov)?;
        overridden.push(key);
    }
    let effective = doc.to_string();
    let de = toml::Deserializer::new(&effective);
    let profile: Profile = match serde_path_to_error::deserialize(de) {
        Ok(p) => p,
        Err(err) => {
            let path = err.path().to_string();
            let inner = err.into_inner();
            let line = inner
                .span()
                .map(|s| line_of(&effective, s.start))
                .unwrap_or(1);
            let message = inner.message().to_string();
            let key = if path == "." || path.is_empty() {
                "<root>".to_string()
            } else {
                path
            };
            // serde_path_to_error reports a missing field at its parent; name it fully.
            let key = match message.strip_prefix("missing field `") {
                Some(rest) => {
                    let field = rest.trim_end_matches('`');
                    if key == "<root>" {
                        field.to_string()
                    } else {
                        format!("{key}.{field}")
                    }
                }
                None => match message.strip_prefix("unknown field `") {
                    Some(rest) => {
                        let field = rest.split('`').next().unwrap_or(rest);
                        if key.ends_with(field) {
                            key
                        } else if key == "<root>" {
                            field.to_string()
                        } else {
                            format!("{key}.{field}")
                        }
                    }
                    None => key,
                },
            };
            return Err(blame(source, &overridden, key, line, message));
        }
    };
    let checked_doc: toml_edit::ImDocument<&str> = toml_edit::ImDocument::parse(effective.as_str())
        .map_err(|e| ProfileError::Syntax {
            file: source.into(),
            line: 1,
            message: e.message().to_string(),
        })?;
    if let Err((key, message)) = validate(&profile) {
        let line = key_line(&checked_doc, &effective, &key).unwrap_or(1);
        return Err(blame(source, &overridden, key, line, message));
    }
    Ok(LoadedProfile {
        profile,
        source: source.into(),
        path: None,
        text: effective,
    })
}

fn blame(
    source: &str,
    overridden: &[String],
    key: String,
    line: usize,
    message: String,
) -> ProfileError {
    if overridden.contains(&key) {
        ProfileError::Override { key, message }
    } else {
        ProfileError::Invalid {
            file: source.into(),
            line,
            key,
            message,
        }
    }
}

/// The line a dotted key's value is on, from the parsed document's spans.
fn key_line(doc: &toml_edit::ImDocument<&str>, text: &str, key: &str) -> Option<usize> {
    let mut item: &toml_edit::Item = doc.as_item();
    let mut last_span = None;
    for part in key.split('.') {
        let table = item.as_table_like()?;
        let (k, v) = table.get_key_value(part)?;
        last_span = v.span().or_else(|| k.span()).or(last_span);
        item = v;
    }
    last_span.map(|s| line_of(text, s.start))
}

/// Apply one `section.key=value` override to the document. The key must exist
/// already (a typo must not silently add a key); the value is parsed as a TOML
/// value, or taken as a string when it does not parse as one.
fn apply_override(doc: &mut toml_edit::DocumentMut, spec: &str) -> Result<String, ProfileError> {
    let (key, value) = spec.split_once('=').ok_or_else(|| ProfileError::Override {
        key: spec.into(),
        message: "expected section.key=value".into(),
    })?;
    let key = key.trim().to_string();
    let value = value.trim();
    let parts: Vec<&str> = key.split('.').collect();
    if parts.len() < 2 || parts.iter().any(|p| p.is_empty()) {
        return Err(ProfileError::Override {
            key,
            message: "expected section.key=value".into(),
        });
    }
    let mut item: &mut toml_edit::Item = doc.as_item_mut();
    for part in &parts[..parts.len() - 1] {
        item = match item.as_table_like_mut().and_then(|t| t.get_mut(part)) {
            Some(i) => i,
            None => {
                return Err(ProfileError::Override {
                    key: key.clone(),
                    message: format!("no section '{part}' in the profile"),
                })
            }
        };
    }
    let leaf = parts[parts.len() - 1];
    let table = item
        .as_table_like_mut()
        .ok_or_else(|| ProfileError::Override {
            key: key.clone(),
            message: "not a section".into(),
        })?;
    let existing = table.get_mut(leaf).ok_or_else(|| ProfileError::Override {
        key: key.clone(),
        message: "no such key in the profile".into(),
    })?;
    let mut parsed: toml_edit::Value = value
        .parse()
        .unwrap_or_else(|_| toml_edit::Value::from(value));
    // An integer given for a float key stays a float (e.g. --set ball.mass_kg=1).
    if let (Some(_), toml_edit::Value::Integer(i)) = (existing.as_float(), &parsed) {
        parsed = toml_edit::Value::from(*i.value() as f64);
    }
    if let Some(old) = existing.as_value() {
        let decor = old.decor().clone();
        *parsed.decor_mut() = decor;
    }
    *existing = toml_edit::Item::Value(parsed);
    Ok(key)
}

type Check = Result<(), (String, String)>;

fn positive(key: &str, v: f64) -> Check {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err((key.into(), format!("must be positive and finite, got {v}")))
    }
}

fn non_negative(key: &str, v: f64) -> Check {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err((key.into(), format!("must be zero or positive, got {v}")))
    }
}

fn finite(key: &str, v: f64) -> Check {
    if v.is_finite() {
        Ok(())
    } else {
        Err((key.into(), format!("must be finite, got {v}")))
    }
}

fn in_range(key: &str, v: f64, lo: f64, hi: f64) -> Check {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err((key.into(), format!("must be within [{lo}, {hi}], got {v}")))
    }
}

fn check_axis(name: &str, a: &Axis) -> Check {
    let k = |f: &str| format!("{name}.{f}");
    positive(&k("gear_ratio"), a.gear_ratio)?;
    positive(
        &k("motor_torque_constant_nm_per_a"),
        a.motor_torque_constant_nm_per_a,
    )?;
    positive(&k("amplifier_gain_a_per_v"), a.amplifier_gain_a_per_v)?;
    non_negative(&k("motor_inertia_kg_m2"), a.motor_inertia_kg_m2)?;
    if a.encoder_counts_per_rev < 4 {
        return Err((
            k("encoder_counts_per_rev"),
            format!("must be at least 4, got {}", a.encoder_counts_per_rev),
        ));
    }
    positive(&k("max_voltage_v"), a.max_voltage_v)?;
    positive(&k("torque_limit_nm"), a.torque_limit_nm)?;
    positive(&k("velocity_limit_rad_s"), a.velocity_limit_rad_s)?;
    finite(&k("position_min_rad"), a.position_min_rad)?;
    finite(&k("position_max_rad"), a.position_max_rad)?;
    if a.position_min_rad >= 0.0 {
        return Err((
            k("position_min_rad"),
            format!(
                "must be negative (below the zero position), got {}",
                a.position_min_rad
            ),
        ));
    }
    if a.position_max_rad <= 0.0 {
        return Err((
            k("position_max_rad"),
            format!(
                "must be positive (above the zero position), got {}",
                a.position_max_rad
            ),
        ));
    }
    positive(&k("following_error_limit_rad"), a.following_error_limit_rad)?;
    let f = &a.friction;
    non_negative(&k("friction.coulomb_positive_nm"), f.coulomb_positive_nm)?;
    non_negative(
        &k("friction.viscous_positive_nm_s_per_rad"),
        f.viscous_positive_nm_s_per_rad,
    )?;
    non_negative(&k("friction.coulomb_negative_nm"), f.coulomb_negative_nm)?;
    non_negative(
        &k("friction.viscous_negative_nm_s_per_rad"),
        f.viscous_negative_nm_s_per_rad,
    )?;
    non_negative(&k("friction.breakaway_voltage_v"), f.breakaway_voltage_v)?;
    if f.breakaway_voltage_v > a.max_voltage_v {
        return Err((
            k("friction.breakaway_voltage_v"),
            format!(
                "{} V is above max_voltage_v ({} V): the axis could never move",
                f.breakaway_voltage_v, a.max_voltage_v
            ),
        ));
    }
    let max_torque = a.max_voltage_v * a.torque_per_volt_nm_per_v();
    if a.torque_limit_nm > max_torque * 1.001 {
        return Err((
            k("torque_limit_nm"),
            format!(
                "{} N.m is more than the amplifier can give ({max_torque:.4} N.m at max_voltage_v)",
                a.torque_limit_nm
            ),
        ));
    }
    Ok(())
}

fn check_link(name: &str, l: &Link) -> Check {
    let k = |f: &str| format!("{name}.{f}");
    positive(&k("mass_kg"), l.mass_kg)?;
    for (f, v) in [
        ("com_x_m", l.com_x_m),
        ("com_y_m", l.com_y_m),
        ("com_z_m", l.com_z_m),
    ] {
        finite(&k(f), v)?;
    }
    for (f, v) in [
        ("ixx_kg_m2", l.ixx_kg_m2),
        ("iyy_kg_m2", l.iyy_kg_m2),
        ("izz_kg_m2", l.izz_kg_m2),
    ] {
        positive(&k(f), v)?;
    }
    for (f, v) in [
        ("ixy_kg_m2", l.ixy_kg_m2),
        ("ixz_kg_m2", l.ixz_kg_m2),
        ("iyz_kg_m2", l.iyz_kg_m2),
    ] {
        finite(&k(f), v)?;
    }
    if l.inertia().cholesky().is_none() {
        return Err((
            k("ixx_kg_m2"),
            "inertia tensor is not positive definite (check the products of inertia)".into(),
        ));
    }
    Ok(())
}

fn check_pid(name: &str, p: &Pid) -> Check {
    let k = |f: &str| format!("{name}.{f}");
    non_negative(&k("kp_nm_per_rad"), p.kp_nm_per_rad)?;
    non_negative(&k("ki_nm_per_rad_s"), p.ki_nm_per_rad_s)?;
    non_negative(&k("kd_nm_s_per_rad"), p.kd_nm_s_per_rad)?;
    positive(&k("derivative_pole_rad_s"), p.derivative_pole_rad_s)?;
    non_negative(&k("integrator_limit_nm"), p.integrator_limit_nm)?;
    Ok(())
}

/// Check every value for physical sense. Returns the dotted key and why.
pub fn validate(p: &Profile) -> Check {
    positive("world.gravity_mps2", p.world.gravity_mps2)?;
    in_range("servo.period_s", p.servo.period_s, 1e-5, 0.1)?;
    check_axis("pan", &p.pan)?;
    check_axis("tilt", &p.tilt)?;
    check_link("link_a", &p.link_a)?;
    check_link("link_b", &p.link_b)?;
    // The joint-space mass matrix must be positive definite at every tilt.
    let model = crate::model::dynamics::PanTiltModel::from_profile(p);
    for i in 0..=360 {
        let th = (i as f64).to_radians();
        if model.mass_matrix(th).cholesky().is_none() {
            return Err((
                "link_b.ixx_kg_m2".into(),
                format!(
                    "the pan-tilt mass matrix is not positive definite at tilt {i} degrees; check link_b's inertia"
                ),
            ));
        }
    }
    finite("control.tilt_setpoint_rad", p.control.tilt_setpoint_rad)?;
    check_pid("control.pid_pan", &p.control.pid_pan)?;
    check_pid("control.pid_tilt", &p.control.pid_tilt)?;
    non_negative("control.lqr_pan.q_position", p.control.lqr_pan.q_position)?;
    non_negative("control.lqr_pan.q_velocity", p.control.lqr_pan.q_velocity)?;
    positive("control.lqr_pan.r_torque", p.control.lqr_pan.r_torque)?;
    positive(
        "control.kalman_pan.process_torque_sigma_nm",
        p.control.kalman_pan.process_torque_sigma_nm,
    )?;
    positive(
        "control.kalman_pan.measurement_sigma_rad",
        p.control.kalman_pan.measurement_sigma_rad,
    )?;
    positive(
        "control.trajectory.pan_velocity_max_rad_s",
        p.control.trajectory.pan_velocity_max_rad_s,
    )?;
    if p.control.trajectory.pan_velocity_max_rad_s > p.pan.velocity_limit_rad_s {
        return Err((
            "control.trajectory.pan_velocity_max_rad_s".into(),
            format!(
                "{} rad/s is above the pan's safety limit pan.velocity_limit_rad_s ({} rad/s)",
                p.control.trajectory.pan_velocity_max_rad_s, p.pan.velocity_limit_rad_s
            ),
        ));
    }
    positive(
        "control.trajectory.pan_accel_max_rad_s2",
        p.control.trajectory.pan_accel_max_rad_s2,
    )?;
    positive("ball.mass_kg", p.ball.mass_kg)?;
    positive("ball.diameter_m", p.ball.diameter_m)?;
    non_negative("ball.drag_coefficient", p.ball.drag_coefficient)?;
    non_negative("ball.air_density_kg_m3", p.ball.air_density_kg_m3)?;
    in_range("impact.restitution", p.impact.restitution, 0.0, 1.0)?;
    non_negative("impact.tangential_friction", p.impact.tangential_friction)?;
    positive(
        "paddle.radius_from_pan_axis_m",
        p.paddle.radius_from_pan_axis_m,
    )?;
    positive("paddle.face_radius_m", p.paddle.face_radius_m)?;
    finite(
        "paddle.face_offset_from_tilt_axis_m",
        p.paddle.face_offset_from_tilt_axis_m,
    )?;
    positive("launcher.speed_mean_mps", p.launcher.speed_mean_mps)?;
    non_negative("launcher.speed_sigma_mps", p.launcher.speed_sigma_mps)?;
    non_negative("launcher.angle_sigma_rad", p.launcher.angle_sigma_rad)?;
    non_negative(
        "launcher.height_above_floor_m",
        p.launcher.height_above_floor_m,
    )?;
    positive("strike.zone_height_m", p.strike.zone_height_m)?;
    finite("strike.pan_strike_angle_rad", p.strike.pan_strike_angle_rad)?;
    positive("strike.target_distance_m", p.strike.target_distance_m)?;
    let c = &p.camera;
    if c.width_px < 16 || c.width_px > 8192 {
        return Err((
            "camera.width_px".into(),
            format!("must be 16..8192, got {}", c.width_px),
        ));
    }
    if c.height_px < 16 || c.height_px > 8192 {
        return Err((
            "camera.height_px".into(),
            format!("must be 16..8192, got {}", c.height_px),
        ));
    }
    in_range("camera.frame_rate_hz", c.frame_rate_hz, 1.0, 1000.0)?;
    in_range(
        "camera.horizontal_fov_deg",
        c.horizontal_fov_deg,
        1.0,
        170.0,
    )?;
    in_range(
        "camera.exposure_s",
        c.exposure_s,
        0.0,
        1.0 / c.frame_rate_hz,
    )?;
    positive("camera.distance_m", c.distance_m)?;
    finite("camera.center_height_m", c.center_height_m)?;
    non_negative("camera.noise_sigma", c.noise_sigma)?;
    non_negative("camera.latency_s", c.latency_s)?;
    non_negative("camera.jitter_s", c.jitter_s)?;
    non_negative("sim.encoder_noise_counts", p.sim.encoder_noise_counts)?;
    Ok(())
}

/// Write `text` to `path` atomically: a temporary file in the same folder,
/// flushed to disk, then renamed over the target.
pub fn write_atomic(path: &Path, text: &str) -> std::io::Result<()> {
    use std::io::Write;
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mut tmp = tempfile::NamedTempFile::new_in(dir)?;
    tmp.write_all(text.as_bytes())?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_default_is_valid() {
        let p = parse(EMBEDDED_DEFAULT, "<embedded>").unwrap();
        assert_eq!(p.profile.meta.name, "rpi-2006");
        let k = p.profile.pan.torque_per_volt_nm_per_v();
        assert!((k - 0.0699225).abs() < 1e-6, "{k}");
    }

    #[test]
    fn override_changes_value_and_keeps_type() {
        let p = parse_with_overrides(EMBEDDED_DEFAULT, "x", &["ball.mass_kg=1".into()]).unwrap();
        assert_eq!(p.profile.ball.mass_kg, 1.0);
    }
}
