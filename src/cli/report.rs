//! Typed command reports: one `#[derive(Serialize)]` struct per command
//! result, serialized for `--json` and printed as text from the same fields
//! (never read back from a JSON value by key). The JSON keys are the
//! documented ones; tests in `tests/` check them.

use ballstriker::ident::fit::{DirectionFit, FittedPoint};
use ballstriker::profile::Friction;
use ballstriker::rig::{ControllerKind, Health, LinkHealth, Trip, TripReason};
use ballstriker::sim::world::AxisFrictionTruth;
use serde::Serialize;

/// A command result: its JSON (the struct itself) and its text line.
pub trait Report: Serialize {
    fn text(&self) -> String;
}

/// A trip as reports list it.
#[derive(Debug, Clone, Serialize)]
pub struct TripReport {
    pub reason: TripReason,
    pub axis: Option<&'static str>,
    pub t_s: f64,
    pub value: f64,
}

impl TripReport {
    pub fn list(trips: &[Trip]) -> Vec<TripReport> {
        trips
            .iter()
            .map(|t| TripReport {
                reason: t.reason,
                axis: t.axis.map(|a| a.name()),
                t_s: t.t_s,
                value: t.value,
            })
            .collect()
    }
}

/// The servo loop's period error at wall-clock pace, microseconds.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Jitter {
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

impl Jitter {
    pub fn of(h: &Health) -> Self {
        Jitter {
            p50: h.period_error_p50_us,
            p99: h.period_error_p99_us,
            max: h.period_error_max_us,
        }
    }
}

/// Where a recorded run went: its folder and the plot drawn from it.
#[derive(Debug, Clone, Serialize)]
pub struct RunFiles {
    pub log: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plot: Option<String>,
}

/// At wall-clock pace, `step` reports the loop's timing.
#[derive(Debug, Clone, Serialize)]
pub struct StepTiming {
    pub loop_period_jitter_us: Jitter,
    pub overruns: u64,
    pub servo_rate_hz: f64,
    pub mean_period_us: f64,
    pub skipped_periods: u64,
}

impl StepTiming {
    pub fn of(h: &Health) -> Self {
        StepTiming {
            loop_period_jitter_us: Jitter::of(h),
            overruns: h.overruns,
            servo_rate_hz: h.servo_rate_hz,
            mean_period_us: h.mean_period_us,
            skipped_periods: h.skipped_periods,
        }
    }
}

/// `step`: a set-point step's response.
#[derive(Debug, Clone, Serialize)]
pub struct StepReport {
    pub axis: &'static str,
    pub controller: ControllerKind,
    pub target_rad: f64,
    pub rise_time_s: Option<f64>,
    pub settling_time_s: Option<f64>,
    /// Within ±2 mrad of the target (the tilt's requirement).
    pub settling_2mrad_s: Option<f64>,
    pub overshoot_pct: f64,
    pub steady_state_error_rad: f64,
    pub peak_torque_nm: f64,
    pub trips: Vec<TripReport>,
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub timing: Option<StepTiming>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link: Option<LinkHealth>,
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub files: Option<RunFiles>,
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.4}")).unwrap_or_else(|| "-".into())
}

impl Report for StepReport {
    fn text(&self) -> String {
        format!(
            "{} step to {:.4} rad ({:?}): rise {} s, settling {} s (2 %), {} s (2 mrad), overshoot {:.2} %, steady-state error {:.2e} rad, peak torque {:.3} N.m, {} trip(s)",
            self.axis,
            self.target_rad,
            self.controller,
            fmt_opt(self.rise_time_s),
            fmt_opt(self.settling_time_s),
            fmt_opt(self.settling_2mrad_s),
            self.overshoot_pct,
            self.steady_state_error_rad,
            self.peak_torque_nm,
            self.trips.len()
        )
    }
}

/// At wall-clock pace, `track` reports the loop's period error and overruns.
#[derive(Debug, Clone, Serialize)]
pub struct TrackTiming {
    pub loop_period_jitter_us: Jitter,
    pub overruns: u64,
}

/// `track`: a sine reference followed on the pan.
#[derive(Debug, Clone, Serialize)]
pub struct TrackReport {
    pub axis: &'static str,
    pub controller: ControllerKind,
    pub amplitude_rad: f64,
    pub freq_hz: f64,
    pub ok: bool,
    pub rms_error_rad: f64,
    pub max_error_rad: f64,
    pub tracking_samples: usize,
    pub peak_torque_nm: f64,
    pub trips: Vec<TripReport>,
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub timing: Option<TrackTiming>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link: Option<LinkHealth>,
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub files: Option<RunFiles>,
}

impl Report for TrackReport {
    fn text(&self) -> String {
        format!(
            "{} tracking {:.3} rad at {:.2} Hz ({:?}): RMS error {:.5} rad, max {:.5} rad, {} trip(s)",
            self.axis,
            self.amplitude_rad,
            self.freq_hz,
            self.controller,
            self.rms_error_rad,
            self.max_error_rad,
            self.trips.len()
        )
    }
}

/// `validate`: the rig against the profile's model under the same commands.
#[derive(Debug, Clone, Serialize)]
pub struct ValidateReport {
    pub axis: &'static str,
    pub test: String,
    pub rig: String,
    pub position_rms_rad: f64,
    pub position_peak_rad: f64,
    pub velocity_rms_rad_s: f64,
    pub velocity_peak_rad_s: f64,
    /// The model's open-loop prediction of the rig's own record
    /// (`model::validation`), when the record has the axis moving.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prediction: Option<ballstriker::model::validation::PredictionResidual>,
    /// Why there is no prediction (no motion to judge the dynamics on).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prediction_refused: Option<String>,
    /// The prediction's residual over its encoder floor.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prediction_over_floor: Option<f64>,
    /// Each model parameter scaled alone to fit the record, best first.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub explained_by: Vec<ballstriker::model::validation::ParameterFit>,
    pub trips: Vec<TripReport>,
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub files: Option<RunFiles>,
}

/// A prediction within this of its floor is the encoder's, not the
/// model's. On the simulated rig's pan step (seeds 1–10) the exact world's
/// ratio is 0.85–1.11 and the perturbed world's 1.30–3.26.
pub const AT_FLOOR_RATIO: f64 = 1.2;

impl Report for ValidateReport {
    fn text(&self) -> String {
        let mut t = format!(
            "{} {} validation on the {} rig: position RMS {:.2e} rad (peak {:.2e}), velocity RMS {:.2e} rad/s (peak {:.2e})",
            self.axis,
            self.test,
            self.rig,
            self.position_rms_rad,
            self.position_peak_rad,
            self.velocity_rms_rad_s,
            self.velocity_peak_rad_s
        );
        if let (Some(p), Some(r)) = (&self.prediction, self.prediction_over_floor) {
            t.push_str(&format!(
                "\nopen-loop prediction over {} windows of {:.0} ms: RMS {:.2e} rad, {:.2}× the encoder's floor ({:.2e} rad), model error {:.2e} rad",
                p.windows,
                p.window_s * 1e3,
                p.rms_rad,
                r,
                p.floor_rad,
                p.model_error_rad
            ));
            match self.explained_by.first() {
                Some(best) if r > AT_FLOOR_RATIO => {
                    t.push_str(&format!(
                        ": the model differs from the rig; best explained by the {} {} ×{:.3} (RMS {:.2e} rad)",
                        self.axis,
                        best.parameter.replace('_', " "),
                        best.scale,
                        best.rms_rad
                    ));
                    if matches!(best.parameter, "inertia" | "torque_per_volt") {
                        t.push_str(" (torque per volt and inertia trade against each other: the record fixes their ratio)");
                    }
                }
                _ => t.push_str(": the model predicts the rig to the encoder's floor"),
            }
        }
        if let Some(why) = &self.prediction_refused {
            t.push_str(&format!("\nno open-loop prediction: {why}"));
        }
        t
    }
}

/// One direction's friction fit as reports give it; the per-point list only
/// when asked for (it is most of the cost on a large recording).
#[derive(Debug, Clone, Serialize)]
pub struct DirectionReport {
    pub coulomb_nm: f64,
    pub viscous_nm_s_per_rad: f64,
    pub r_squared: f64,
    pub coulomb_ci95_nm: [f64; 2],
    pub viscous_ci95: [f64; 2],
    pub coulomb_se_nm: f64,
    pub viscous_se: f64,
    pub n_used: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub points: Option<Vec<FittedPoint>>,
}

impl DirectionReport {
    pub fn of(d: &DirectionFit, with_points: bool) -> Self {
        DirectionReport {
            coulomb_nm: d.coulomb_nm,
            viscous_nm_s_per_rad: d.viscous_nm_s_per_rad,
            r_squared: d.r_squared,
            coulomb_ci95_nm: d.coulomb_ci95_nm,
            viscous_ci95: d.viscous_ci95,
            coulomb_se_nm: d.coulomb_se_nm,
            viscous_se: d.viscous_se,
            n_used: d.n_used,
            points: with_points.then(|| d.points.clone()),
        }
    }

    /// One line: the fit beside the profile's values.
    fn row(&self, name: &str, profile_coulomb_nm: f64, profile_viscous: f64) -> String {
        format!(
            "  {name:<8} Coulomb {:.5} N.m [{:.5}, {:.5}] (profile {profile_coulomb_nm:.5})   viscous {:.6} N.m.s/rad [{:.6}, {:.6}] (profile {profile_viscous:.6})   R^2 {:.5}   {} points",
            self.coulomb_nm,
            self.coulomb_ci95_nm[0],
            self.coulomb_ci95_nm[1],
            self.viscous_nm_s_per_rad,
            self.viscous_ci95[0],
            self.viscous_ci95[1],
            self.r_squared,
            self.n_used
        )
    }
}

/// Both directions' fits beside the profile's friction, as text.
fn friction_text(
    axis: &str,
    positive: &DirectionReport,
    negative: &DirectionReport,
    f: &Friction,
) -> String {
    format!(
        "{axis} friction\n{}\n{}",
        positive.row(
            "positive",
            f.coulomb_positive_nm,
            f.viscous_positive_nm_s_per_rad
        ),
        negative.row(
            "negative",
            f.coulomb_negative_nm,
            f.viscous_negative_nm_s_per_rad
        )
    )
}

/// `ident fit`: a fit of points read from a CSV.
#[derive(Debug, Clone, Serialize)]
pub struct FitReport {
    pub axis: &'static str,
    pub positive: DirectionReport,
    pub negative: DirectionReport,
    pub torque_per_volt_nm_per_v: f64,
    /// The profile's friction, for the text's comparison.
    #[serde(skip)]
    pub profile_friction: Friction,
}

impl Report for FitReport {
    fn text(&self) -> String {
        friction_text(
            self.axis,
            &self.positive,
            &self.negative,
            &self.profile_friction,
        )
    }
}

/// A direction's break-away voltage, V (none: not found).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Breakaway {
    pub positive: Option<f64>,
    pub negative: Option<f64>,
}

/// Coulomb and viscous friction of one direction.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Branch {
    pub coulomb_nm: f64,
    pub viscous_nm_s_per_rad: f64,
}

/// How far one direction's result moves, relative.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct RelChange {
    pub coulomb_rel_change: f64,
    pub viscous_rel_change: f64,
}

/// Both directions' relative changes.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Sensitivity {
    pub positive: RelChange,
    pub negative: RelChange,
}

/// How far a ±10 % error in the pan's friction moves the tilt's result.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PanSensitivity {
    pub plus_10_percent: Sensitivity,
    pub minus_10_percent: Sensitivity,
}

/// The pan friction a tilt sweep's energy balance charged.
#[derive(Debug, Clone, Serialize)]
pub struct PanFrictionReport {
    pub source: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub positive: Option<Branch>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub negative: Option<Branch>,
    pub sensitivity: PanSensitivity,
}

/// Where `--save` wrote the profile and its backup.
#[derive(Debug, Clone, Serialize)]
pub struct Saved {
    pub profile: String,
    pub backup: String,
}

/// `ident friction`: a voltage sweep and its fit.
#[derive(Debug, Clone, Serialize)]
pub struct FrictionReport {
    pub axis: &'static str,
    pub positive: DirectionReport,
    pub negative: DirectionReport,
    pub breakaway_voltage_v: Breakaway,
    pub rig_time_s: f64,
    pub wall_time_s: f64,
    pub speedup: f64,
    /// Per recorded point, 1 when the fit used it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fitted: Option<Vec<u8>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pan_friction: Option<PanFrictionReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth: Option<AxisFrictionTruth>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth_note: Option<&'static str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub csv: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub saved: Option<Saved>,
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub files: Option<RunFiles>,
    /// The profile's friction, for the text's comparison.
    #[serde(skip)]
    pub profile_friction: Friction,
    /// Points the sweep measured.
    #[serde(skip)]
    pub points: usize,
}

impl FrictionReport {
    /// A sweep's fit as `ident friction` reports it, with nothing beside it
    /// (no pan friction charged, no truth, no files): the callers add theirs.
    pub fn of_sweep(
        axis: ballstriker::rig::AxisId,
        fit: &ballstriker::ident::fit::FrictionFit,
        breakaway_v: [Option<f64>; 2],
        points: &[ballstriker::ident::sweep::SweepPoint],
        (rig_s, wall_s): (f64, f64),
        profile_friction: Friction,
    ) -> Self {
        FrictionReport {
            axis: axis.name(),
            positive: DirectionReport::of(&fit.positive, true),
            negative: DirectionReport::of(&fit.negative, true),
            breakaway_voltage_v: Breakaway {
                positive: breakaway_v[0],
                negative: breakaway_v[1],
            },
            rig_time_s: rig_s,
            wall_time_s: wall_s,
            speedup: if wall_s > 0.0 { rig_s / wall_s } else { 0.0 },
            fitted: ballstriker::ident::record::fitted_mask(points, fit)
                .map(|mask| mask.iter().map(|&u| u8::from(u)).collect()),
            pan_friction: None,
            truth: None,
            truth_note: None,
            csv: None,
            saved: None,
            files: None,
            profile_friction,
            points: points.len(),
        }
    }
}

impl Report for FrictionReport {
    fn text(&self) -> String {
        let mut text = friction_text(
            self.axis,
            &self.positive,
            &self.negative,
            &self.profile_friction,
        );
        if let Some(t) = &self.truth {
            text.push_str(&format!(
                "\n  simulated world's truth: positive Coulomb {:.5} N.m viscous {:.6}; negative Coulomb {:.5} N.m viscous {:.6}; break-away {:.2} V",
                t.positive.coulomb_nm,
                t.positive.viscous_nm_s_per_rad,
                t.negative.coulomb_nm,
                t.negative.viscous_nm_s_per_rad,
                t.positive.breakaway_voltage_v
            ));
        }
        if let Some(pf) = &self.pan_friction {
            text.push_str(&format!("\n  pan friction charged: {}", pf.source));
        }
        let volts = |v: Option<f64>| v.map(|v| format!("{v:.2}")).unwrap_or_else(|| "?".into());
        text.push_str(&format!(
            "\n  break-away: +{} V, -{} V\n  {} points in {:.1} s of rig time ({:.2} s wall, {:.0}x real time); log {}",
            volts(self.breakaway_voltage_v.positive),
            volts(self.breakaway_voltage_v.negative),
            self.points,
            self.rig_time_s,
            self.wall_time_s,
            self.speedup,
            self.files.as_ref().map(|f| f.log.as_str()).unwrap_or("-")
        ));
        text
    }
}
