//! `ident friction` and `ident fit`: friction identification on the rig, or
//! from a recorded CSV.

use super::report::{
    Branch, DirectionReport, FitReport, FrictionReport, PanFrictionReport, PanSensitivity,
    RelChange, RunFiles, Saved, Sensitivity,
};
use super::{make_rig, maybe_plot, start_log, CmdResult, Ctx, Output};
use anyhow::{bail, Context};
use ballstriker::export::runlog::{RunLog, RunStatus};
use ballstriker::export::telemetry::{TelemetryLog, TELEMETRY_FILE};
use ballstriker::ident::fit::{fit_both, DirectionFit, Flag, FrictionPoint};
use ballstriker::ident::record;
use ballstriker::ident::save::{save, FrictionUpdate};
use ballstriker::ident::sweep::{run_sweep, Sweep, SweepConfig};
use ballstriker::profile::Axis;
use ballstriker::rig::AxisId;
use clap::Subcommand;
use serde_json::json;
use std::path::{Path, PathBuf};

#[derive(Subcommand, Debug)]
pub enum IdentCmd {
    /// Run a voltage sweep on the rig and fit Coulomb and viscous friction.
    Friction {
        #[arg(long)]
        axis: AxisId,
        /// Comma-separated voltages (magnitudes; both signs are swept), e.g. 3,4,5.
        #[arg(long, allow_hyphen_values = true)]
        voltages: Option<String>,
        /// Write the coefficients into the profile (atomic, comments kept, backup made).
        #[arg(long)]
        save: bool,
        /// Also write the raw points to this CSV.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Leave flagged points out of the fit.
        #[arg(long)]
        drop_flagged: bool,
        /// Tilt sweeps: whose pan friction the energy balance charges the
        /// pan's losses with: "run" (a pan sweep first, in this run) or
        /// "profile" (the profile's, i.e. its last saved identification).
        #[arg(long, default_value = "run", value_name = "run|profile")]
        pan_friction: PanFrictionSource,
        /// Energy-balance (tilt) sweeps: coasting windows after each
        /// voltage's spin-up, in equal bands of speed down to the coast's
        /// floor (default: the sweep's own, 1 for the tilt).
        #[arg(long, value_name = "N", allow_negative_numbers = true, value_parser = super::parse_usize)]
        coast_windows: Option<usize>,
        /// Tilt sweeps: hold the pan with its servo while the tilt spins
        /// ("hold"), or let it run free ("free").
        #[arg(long, value_name = "hold|free")]
        pan: Option<PanDuringTilt>,
        /// Averaging windows per voltage along its spin-up (default: the
        /// sweep's own, 6 for the tilt, 1 for the pan).
        #[arg(long, value_name = "N", allow_negative_numbers = true, value_parser = super::parse_usize)]
        windows_per_voltage: Option<usize>,
        /// End a voltage's windows once the axis is this fast, rad/s
        /// (default: the sweep's own, 150 for the tilt).
        #[arg(long, value_name = "RAD_S", allow_hyphen_values = true)]
        velocity_cap_rad_s: Option<f64>,
    },
    /// Fit friction from a recorded CSV (columns voltage_v, velocity_rad_s).
    Fit {
        #[arg(long)]
        csv: PathBuf,
        #[arg(long, default_value = "pan")]
        axis: AxisId,
        #[arg(long)]
        drop_flagged: bool,
    },
}

/// What the pan does while a tilt sweep spins the tilt.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PanDuringTilt {
    /// Held at its angle by its servo.
    Hold,
    /// Left idle, free to turn.
    Free,
}

/// Where a tilt sweep's pan friction comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PanFrictionSource {
    /// A pan sweep on the same rig, first, in the same run.
    Run,
    /// The profile's coefficients (its last saved identification, if any).
    Profile,
}

pub fn run(ctx: &Ctx, cmd: &IdentCmd) -> CmdResult {
    match cmd {
        IdentCmd::Friction {
            axis,
            voltages,
            save,
            csv,
            drop_flagged,
            pan_friction,
            coast_windows,
            pan,
            windows_per_voltage,
            velocity_cap_rad_s,
        } => friction(
            ctx,
            *axis,
            SweepOverrides {
                voltages: voltages.as_deref(),
                coast_windows: *coast_windows,
                pan: *pan,
                windows_per_voltage: *windows_per_voltage,
                velocity_cap_rad_s: *velocity_cap_rad_s,
            },
            *save,
            csv.as_deref(),
            *drop_flagged,
            *pan_friction,
        ),
        IdentCmd::Fit {
            csv,
            axis,
            drop_flagged,
        } => fit_csv(ctx, csv, *axis, *drop_flagged),
    }
}

fn axis_of(ctx: &Ctx, axis: AxisId) -> &Axis {
    match axis {
        AxisId::Pan => &ctx.profile.profile.pan,
        AxisId::Tilt => &ctx.profile.profile.tilt,
    }
}

/// Parse "3,4.5,6" into voltages.
pub fn parse_voltages(s: &str) -> anyhow::Result<Vec<f64>> {
    s.split(',')
        .map(|p| {
            let p = p.trim();
            p.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .with_context(|| {
                    format!(
                        "--voltages: '{}' is not a number",
                        ballstriker::inputs::clip(p)
                    )
                })
        })
        .collect()
}

fn write_points_csv(path: &Path, points: &[(FrictionPoint, Vec<Flag>)]) -> anyhow::Result<()> {
    let mut w = csv::Writer::from_path(path)
        .with_context(|| format!("{}: cannot write", path.display()))?;
    w.write_record([
        "voltage_v",
        "velocity_rad_s",
        "torque_nm",
        "direction",
        "flagged",
    ])?;
    for (p, f) in points {
        w.write_record(&[
            p.voltage_v.to_string(),
            p.velocity_rad_s.to_string(),
            p.torque_nm.to_string(),
            if p.velocity_rad_s >= 0.0 {
                "1".into()
            } else {
                "-1".into()
            },
            if f.iter()
                .any(|x| matches!(x, Flag::Stiction | Flag::Outlier))
            {
                "1".into()
            } else {
                "0".into()
            },
        ])?;
    }
    w.flush()?;
    Ok(())
}

/// The raw telemetry's files: the swept axis's, and a tilt sweep's pan sweep first.
const PAN_FIRST_FILE: &str = "telemetry-pan-first.csv";
/// One sample in ten: 100 Hz from the 1 kHz loop.
const TELEMETRY_DECIMATION: u64 = 10;

/// A signal stopped the sweep: the run log says so and keeps what it has.
fn interrupted(log: RunLog, sig: i32, logged: usize) -> CmdResult {
    let reason = format!(
        "interrupted by {}: the sweep stopped at zero voltage, disarmed",
        ballstriker::signals::name(sig)
    );
    let dir = log.finish(RunStatus::Interrupted {
        reason: reason.clone(),
    })?;
    let mut out = Output::new(
        json!({"ok": false, "interrupted": ballstriker::signals::name(sig), "points": logged, "log": dir.display().to_string()}),
        format!(
            "ident friction: {reason}; {logged} points kept in {}",
            dir.display()
        ),
    );
    out.status = ballstriker::signals::exit_status(sig);
    Ok(out)
}

/// The sweep settings given on the command line, over the axis's defaults.
struct SweepOverrides<'a> {
    voltages: Option<&'a str>,
    coast_windows: Option<usize>,
    pan: Option<PanDuringTilt>,
    windows_per_voltage: Option<usize>,
    velocity_cap_rad_s: Option<f64>,
}

impl SweepOverrides<'_> {
    fn apply(&self, cfg: &mut SweepConfig) -> anyhow::Result<()> {
        if let Some(v) = self.voltages {
            cfg.voltages_v = parse_voltages(v)?;
        }
        if let Some(n) = self.coast_windows {
            if !cfg.energy_balance && n > 0 {
                bail!(
                    "--coast-windows: the {} sweep has no energy balance, so it does not coast",
                    cfg.axis.name()
                );
            }
            cfg.coast_windows = n;
        }
        if let Some(pan) = self.pan {
            if cfg.axis != AxisId::Tilt {
                bail!("--pan: only a tilt sweep leaves the pan to choose (a pan sweep drives it)");
            }
            cfg.hold_other = pan == PanDuringTilt::Hold;
        }
        if let Some(n) = self.windows_per_voltage {
            if n == 0 {
                bail!("--windows-per-voltage: must be at least 1");
            }
            cfg.windows_per_voltage = n;
        }
        if let Some(cap) = self.velocity_cap_rad_s {
            if !(cap.is_finite() && cap > 0.0) {
                bail!("--velocity-cap-rad-s: {cap} is not a positive speed");
            }
            cfg.velocity_cap_rad_s = cap;
        }
        Ok(())
    }
}

fn friction(
    ctx: &Ctx,
    axis: AxisId,
    overrides: SweepOverrides,
    do_save: bool,
    csv_out: Option<&Path>,
    drop_flagged: bool,
    pan_source: PanFrictionSource,
) -> CmdResult {
    let p = &ctx.profile.profile;
    let mut cfg = SweepConfig::for_axis(axis, p);
    overrides.apply(&mut cfg)?;
    let mut sweep = Sweep::new(cfg.clone(), p)?;
    let mut rig = make_rig(ctx)?;
    // The run log first, so a killed run keeps what happened from its first
    // period: the servo loop's samples (decimated), flushed as they come.
    let servo_rate_hz = 1.0 / p.servo.period_s;
    let pan_first = axis == AxisId::Tilt && pan_source == PanFrictionSource::Run;
    let mut telemetry_files = vec![TelemetryLog::describe(
        TELEMETRY_FILE,
        servo_rate_hz,
        TELEMETRY_DECIMATION,
    )];
    if pan_first {
        telemetry_files.push(TelemetryLog::describe(
            PAN_FIRST_FILE,
            servo_rate_hz,
            TELEMETRY_DECIMATION,
        ));
    }
    let mut log = start_log(
        ctx,
        "sweep",
        &record::SWEEP_COLUMNS,
        json!({"axis": axis.name(), "voltages_v": cfg.voltages_v, "realtime": ctx.global.realtime, "seed": ctx.seed(), "telemetry": telemetry_files}),
    )?;
    let mut raw = TelemetryLog::create(log.dir(), TELEMETRY_FILE, TELEMETRY_DECIMATION)?;
    // The tilt's energy balance charges the pan's losses: with an
    // identification from this run, or the profile's (say which).
    // (source, positive, negative) of the pan friction charged.
    let mut pan_charged: Option<(&'static str, Option<Branch>, Option<Branch>)> = None;
    if axis == AxisId::Tilt {
        pan_charged = Some(match pan_source {
            PanFrictionSource::Profile => ("profile", None, None),
            PanFrictionSource::Run => {
                // On the same rig, re-homed afterwards: the pan sweep turns the
                // pan many revolutions, beyond the position limits a closed-loop
                // hold checks (a simulated rig: a fresh rig in the same world).
                let mut pan_rig = make_rig(ctx)?;
                let mut pan = Sweep::new(SweepConfig::for_axis(AxisId::Pan, p), p)?;
                let mut pan_raw =
                    TelemetryLog::create(log.dir(), PAN_FIRST_FILE, TELEMETRY_DECIMATION)?;
                let mut raw_err = None;
                let pan_run = run_sweep(
                    pan_rig.as_mut(),
                    &mut pan,
                    |_| ballstriker::signals::pending().is_none(),
                    |_, t| {
                        if let Err(e) = pan_raw.telemetry(t) {
                            raw_err.get_or_insert(e);
                        }
                    },
                );
                if let Some(e) = raw_err {
                    return Err(e.into());
                }
                if let Some(sig) = ballstriker::signals::pending() {
                    return interrupted(log, sig, 0);
                }
                pan_run.context("the pan sweep before the tilt sweep")?;
                let pan_fit = pan.fit(drop_flagged)?;
                sweep.set_other_axis_friction(ballstriker::ident::sweep::friction_from_fit(
                    &pan_fit,
                    pan.breakaway_v(),
                    p.pan.torque_per_volt_nm_per_v(),
                ));
                sweep.set_other_axis_friction_rel_sigma(ballstriker::ident::sweep::relative_sigma(
                    &pan_fit,
                ));
                let branch = |d: &DirectionFit| Branch {
                    coulomb_nm: d.coulomb_nm,
                    viscous_nm_s_per_rad: d.viscous_nm_s_per_rad,
                };
                (
                    "identified in this run (a pan sweep first)",
                    Some(branch(&pan_fit.positive)),
                    Some(branch(&pan_fit.negative)),
                )
            }
        });
    }
    let wall = std::time::Instant::now();
    let t0 = rig.now_s();
    let mut logged = 0usize;
    let mut log_err: Option<anyhow::Error> = None;
    // A signal cancels the sweep: zero voltage on the swept axis, disarm.
    let outcome = run_sweep(
        rig.as_mut(),
        &mut sweep,
        |_| ballstriker::signals::pending().is_none(),
        |s, t| {
            if let Err(e) = raw.telemetry(t) {
                log_err.get_or_insert(e.into());
            }
            while logged < s.points().len() {
                let pt = &s.points()[logged];
                let row = record::sweep_row(pt, s.breakaway_v());
                if let Err(e) = log.row(&row) {
                    log_err.get_or_insert(e.into());
                }
                logged += 1;
            }
        },
    );
    if let Some(e) = log_err {
        return Err(e);
    }
    let rig_s = rig.now_s() - t0;
    let wall_s = wall.elapsed().as_secs_f64();
    if let Err(e) = outcome {
        if let Some(sig) = ballstriker::signals::pending() {
            return interrupted(log, sig, logged);
        }
        let _ = log.finish(RunStatus::Aborted {
            reason: e.to_string(),
        });
        return Err(e.into());
    }
    let fit = sweep.fit(drop_flagged)?;
    let ba = sweep.breakaway_v();
    let pan_friction = match pan_charged {
        Some((source, positive, negative)) => {
            // How far a 10 % error in the pan's friction moves the tilt's result.
            let rel = |a: f64, b: f64| if b != 0.0 { (a - b) / b } else { 0.0 };
            let change = |e: f64| -> anyhow::Result<Sensitivity> {
                let f = sweep.fit_with_other_friction_error(e, drop_flagged)?;
                let dir = |g: &DirectionFit, d: &DirectionFit| RelChange {
                    coulomb_rel_change: rel(g.coulomb_nm, d.coulomb_nm),
                    viscous_rel_change: rel(g.viscous_nm_s_per_rad, d.viscous_nm_s_per_rad),
                };
                Ok(Sensitivity {
                    positive: dir(&f.positive, &fit.positive),
                    negative: dir(&f.negative, &fit.negative),
                })
            };
            Some(PanFrictionReport {
                source,
                positive,
                negative,
                sensitivity: PanSensitivity {
                    plus_10_percent: change(0.1)?,
                    minus_10_percent: change(-0.1)?,
                },
            })
        }
        None => None,
    };
    // The world's friction, for the report beside the fit (never an input to it).
    let truth = ctx.is_sim().then(|| ctx.world()).transpose()?.map(|w| {
        let t = w.truth(&ctx.profile.profile);
        match axis {
            AxisId::Pan => t.pan_friction,
            AxisId::Tilt => t.tilt_friction,
        }
    });
    let points: Vec<(FrictionPoint, Vec<Flag>)> = sweep
        .points()
        .iter()
        .map(|p| (p.point, p.flags.clone()))
        .collect();
    if let Some(path) = csv_out {
        write_points_csv(path, &points)?;
    }
    let saved = if do_save {
        let note = format!(
            "ident friction --axis {} on {}, {}",
            axis.name(),
            ctx.global.rig,
            ballstriker::export::runlog::local_date()
        );
        let edited = save(
            ctx.profile.path.as_deref(),
            axis,
            &FrictionUpdate::from_fit(&fit, ba),
            &note,
        )?;
        eprintln!("{}", edited.describe());
        let step = match axis {
            AxisId::Pan => ballstriker::checklist::Step::FrictionPan,
            AxisId::Tilt => ballstriker::checklist::Step::FrictionTilt,
        };
        let saved = ballstriker::profile::load(&edited.path.display().to_string(), &[])?;
        let rec = ballstriker::checklist::StepRecord::now(
            step,
            &ctx.global.rig,
            &saved,
            ballstriker::checklist::Outcome::Ok,
        )
        .with_values(
            FrictionUpdate::from_fit(&fit, ba)
                .edit(axis)
                .values()
                .iter()
                .map(|(k, v)| (k.as_str(), *v))
                .collect::<Vec<_>>(),
        );
        let mut rec = rec;
        for c in &edited.changes {
            if let Some(o) = c.old {
                rec.previous.insert(c.key.clone(), o);
            }
        }
        ballstriker::checklist::record(Some(&edited.path), rec)?;
        Some(Saved {
            profile: edited.path.display().to_string(),
            backup: edited
                .backup
                .as_ref()
                .map_or_else(String::new, |b| b.display().to_string()),
        })
    } else {
        None
    };
    let mut report = FrictionReport {
        pan_friction,
        truth,
        truth_note: truth.map(|_| "the simulated world's friction as a voltage sweep measures it (in the profile's torque per volt)"),
        csv: csv_out.map(|p| p.display().to_string()),
        saved,
        ..FrictionReport::of_sweep(
            axis,
            &fit,
            ba,
            sweep.points(),
            (rig_s, wall_s),
            axis_of(ctx, axis).friction.clone(),
        )
    };
    log.set_result(serde_json::to_value(&report)?);
    let dir = log.finish(RunStatus::Completed)?;
    report.files = Some(RunFiles {
        log: dir.display().to_string(),
        plot: maybe_plot(ctx, &dir, "friction")?,
    });
    Output::report(&report)
}

fn fit_csv(ctx: &Ctx, path: &Path, axis: AxisId, drop_flagged: bool) -> CmdResult {
    let ax = axis_of(ctx, axis);
    let pts = record::read_sweep_csv(path, ax.torque_per_volt_nm_per_v())?;
    let b = ax.friction.breakaway_voltage_v;
    let fit = fit_both(&pts, [b, b], drop_flagged)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Output::report(&FitReport {
        axis: axis.name(),
        positive: DirectionReport::of(&fit.positive, ctx.global.json),
        negative: DirectionReport::of(&fit.negative, ctx.global.json),
        torque_per_volt_nm_per_v: ax.torque_per_volt_nm_per_v(),
        profile_friction: ax.friction.clone(),
    })
}
