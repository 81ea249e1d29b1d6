//! `ident friction` and `ident fit`: friction identification on the rig, or
//! from a recorded CSV.

use super::{make_rig, maybe_plot, start_log, CmdResult, Ctx, Output};
use anyhow::{bail, Context};
use ballstriker::export::runlog::RunStatus;
use ballstriker::ident::fit::{fit_both, DirectionFit, Flag, FrictionFit, FrictionPoint};
use ballstriker::ident::save::{save, FrictionUpdate};
use ballstriker::ident::sweep::{run_sweep, Sweep, SweepConfig};
use ballstriker::profile::Axis;
use ballstriker::rig::AxisId;
use clap::Subcommand;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

#[derive(Subcommand, Debug)]
pub enum IdentCmd {
    /// Run a voltage sweep on the rig and fit Coulomb and viscous friction.
    Friction {
        #[arg(long)]
        axis: AxisId,
        /// Comma-separated voltages (magnitudes; both signs are swept), e.g. 3,4,5.
        #[arg(long)]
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

pub fn run(ctx: &Ctx, cmd: &IdentCmd) -> CmdResult {
    match cmd {
        IdentCmd::Friction {
            axis,
            voltages,
            save,
            csv,
            drop_flagged,
        } => friction(
            ctx,
            *axis,
            voltages.as_deref(),
            *save,
            csv.as_deref(),
            *drop_flagged,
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

fn stiction_region(voltage_v: f64, breakaway_v: [Option<f64>; 2]) -> bool {
    let b = if voltage_v >= 0.0 {
        breakaway_v[0]
    } else {
        breakaway_v[1]
    };
    b.is_some_and(|b| voltage_v.abs() <= b)
}

/// Parse "3,4.5,6" into voltages.
pub fn parse_voltages(s: &str) -> anyhow::Result<Vec<f64>> {
    s.split(',')
        .map(|p| {
            let p = p.trim();
            p.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .with_context(|| format!("--voltages: '{p}' is not a number"))
        })
        .collect()
}

fn direction_json(d: &DirectionFit) -> Value {
    json!({
        "coulomb_nm": d.coulomb_nm,
        "viscous_nm_s_per_rad": d.viscous_nm_s_per_rad,
        "r_squared": d.r_squared,
        "coulomb_ci95_nm": d.coulomb_ci95_nm,
        "viscous_ci95": d.viscous_ci95,
        "coulomb_se_nm": d.coulomb_se_nm,
        "viscous_se": d.viscous_se,
        "n_used": d.n_used,
        "points": d.points.iter().map(|p| json!({
            "voltage_v": p.point.voltage_v,
            "torque_nm": p.point.torque_nm,
            "velocity_rad_s": p.point.velocity_rad_s,
            "flags": p.flags,
            "used": p.used,
        })).collect::<Vec<_>>(),
    })
}

fn fit_text(axis: AxisId, fit: &FrictionFit, profile_axis: &Axis) -> String {
    let f = &profile_axis.friction;
    let row = |name: &str, d: &DirectionFit, pc: f64, pv: f64| {
        format!(
            "  {name:<8} Coulomb {:.5} N.m [{:.5}, {:.5}] (profile {pc:.5})   viscous {:.6} N.m.s/rad [{:.6}, {:.6}] (profile {pv:.6})   R^2 {:.5}   {} points",
            d.coulomb_nm, d.coulomb_ci95_nm[0], d.coulomb_ci95_nm[1], d.viscous_nm_s_per_rad, d.viscous_ci95[0], d.viscous_ci95[1], d.r_squared, d.n_used
        )
    };
    format!(
        "{} friction\n{}\n{}",
        axis.name(),
        row(
            "positive",
            &fit.positive,
            f.coulomb_positive_nm,
            f.viscous_positive_nm_s_per_rad
        ),
        row(
            "negative",
            &fit.negative,
            f.coulomb_negative_nm,
            f.viscous_negative_nm_s_per_rad
        )
    )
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

fn friction(
    ctx: &Ctx,
    axis: AxisId,
    voltages: Option<&str>,
    do_save: bool,
    csv_out: Option<&Path>,
    drop_flagged: bool,
) -> CmdResult {
    let p = &ctx.profile.profile;
    let mut cfg = SweepConfig::for_axis(axis, p);
    if let Some(v) = voltages {
        cfg.voltages_v = parse_voltages(v)?;
    }
    if do_save && ctx.profile.path.is_none() {
        bail!(
            "--save: the profile '{}' has no file to save into; pass --profile PATH",
            ctx.profile.source
        );
    }
    let mut sweep = Sweep::new(cfg.clone(), p)?;
    let mut rig = make_rig(ctx)?;
    let columns = [
        "voltage_v",
        "torque_nm",
        "velocity_rad_s",
        "flagged",
        "steady",
        "t_s",
        "window_s",
        "inertial_nm",
        "gravity_nm",
    ];
    let mut log = start_log(
        ctx,
        "sweep",
        &columns,
        json!({"axis": axis.name(), "voltages_v": cfg.voltages_v, "realtime": ctx.global.realtime, "seed": ctx.seed()}),
    )?;
    let wall = std::time::Instant::now();
    let t0 = rig.now_s();
    let mut logged = 0usize;
    let mut log_err: Option<anyhow::Error> = None;
    let outcome = run_sweep(
        rig.as_mut(),
        &mut sweep,
        |_| true,
        |s, _| {
            while logged < s.points().len() {
                let pt = &s.points()[logged];
                let row = [
                    pt.point.voltage_v,
                    pt.point.torque_nm,
                    pt.point.velocity_rad_s,
                    // Flagged as it is recorded: in the stiction region (at or
                    // below the break-away measured first). Outliers are only
                    // known after the fit; they are in the manifest's result.
                    if stiction_region(pt.point.voltage_v, s.breakaway_v()) {
                        1.0
                    } else {
                        0.0
                    },
                    if pt.flags.contains(&Flag::NotSteady) {
                        0.0
                    } else {
                        1.0
                    },
                    pt.t_s,
                    pt.window_s,
                    pt.inertial_nm,
                    pt.gravity_nm,
                ];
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
        let _ = log.finish(RunStatus::Aborted {
            reason: e.to_string(),
        });
        return Err(e.into());
    }
    let fit = sweep.fit(drop_flagged)?;
    let ba = sweep.breakaway_v();
    let mut result = json!({
        "axis": axis.name(),
        "positive": direction_json(&fit.positive),
        "negative": direction_json(&fit.negative),
        "breakaway_voltage_v": {"positive": ba[0], "negative": ba[1]},
        "rig_time_s": rig_s,
        "wall_time_s": wall_s,
        "speedup": if wall_s > 0.0 { rig_s / wall_s } else { 0.0 },
    });
    let points: Vec<(FrictionPoint, Vec<Flag>)> = sweep
        .points()
        .iter()
        .map(|p| (p.point, p.flags.clone()))
        .collect();
    if let Some(path) = csv_out {
        write_points_csv(path, &points)?;
        result["csv"] = json!(path.display().to_string());
    }
    if do_save {
        let path = ctx.profile.path.as_ref().expect("checked above");
        let backup = save(path, axis, &FrictionUpdate::from_fit(&fit, ba))?;
        result["saved"] =
            json!({"profile": path.display().to_string(), "backup": backup.display().to_string()});
    }
    log.set_result(result.clone());
    let dir = log.finish(RunStatus::Completed)?;
    result["log"] = json!(dir.display().to_string());
    if let Some(out) = maybe_plot(ctx, &dir, "friction")? {
        result["plot"] = json!(out);
    }
    let mut text = fit_text(axis, &fit, axis_of(ctx, axis));
    text.push_str(&format!(
        "\n  break-away: +{} V, -{} V\n  {} points in {rig_s:.1} s of rig time ({wall_s:.2} s wall, {:.0}x real time); log {}",
        ba[0].map(|v| format!("{v:.2}")).unwrap_or_else(|| "?".into()),
        ba[1].map(|v| format!("{v:.2}")).unwrap_or_else(|| "?".into()),
        points.len(),
        if wall_s > 0.0 { rig_s / wall_s } else { 0.0 },
        dir.display()
    ));
    Ok(Output::new(result, text))
}

/// Read (voltage, velocity) points from a CSV with a header; errors name the line.
pub fn read_points_csv(path: &Path, torque_per_volt: f64) -> anyhow::Result<Vec<FrictionPoint>> {
    let file =
        std::fs::File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .from_reader(file);
    let headers = rdr
        .headers()
        .with_context(|| format!("{}:1: cannot read the header", path.display()))?
        .clone();
    let col = |name: &str| headers.iter().position(|h| h == name);
    let (Some(vi), Some(wi)) = (col("voltage_v"), col("velocity_rad_s")) else {
        bail!(
            "{}:1: the header must have columns voltage_v and velocity_rad_s (found: {})",
            path.display(),
            headers.iter().collect::<Vec<_>>().join(", ")
        );
    };
    let mut out = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| {
            let line = e.position().map(|p| p.line()).unwrap_or(0);
            anyhow::anyhow!("{}:{line}: {e}", path.display())
        })?;
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        let get = |i: usize, name: &str| -> anyhow::Result<f64> {
            let cell = rec.get(i).unwrap_or("");
            cell.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .with_context(|| {
                    format!("{}:{line}: {name} '{cell}' is not a number", path.display())
                })
        };
        let v = get(vi, "voltage_v")?;
        let w = get(wi, "velocity_rad_s")?;
        out.push(FrictionPoint {
            voltage_v: v,
            torque_nm: v * torque_per_volt,
            velocity_rad_s: w,
        });
    }
    Ok(out)
}

fn fit_csv(ctx: &Ctx, path: &Path, axis: AxisId, drop_flagged: bool) -> CmdResult {
    let ax = axis_of(ctx, axis);
    let points = read_points_csv(path, ax.torque_per_volt_nm_per_v())?;
    let pts: Vec<(FrictionPoint, Vec<Flag>)> =
        points.into_iter().map(|p| (p, Vec::new())).collect();
    let b = ax.friction.breakaway_voltage_v;
    let fit = fit_both(&pts, [b, b], drop_flagged)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let result = json!({
        "axis": axis.name(),
        "positive": direction_json(&fit.positive),
        "negative": direction_json(&fit.negative),
        "torque_per_volt_nm_per_v": ax.torque_per_volt_nm_per_v(),
    });
    Ok(Output::new(result, fit_text(axis, &fit, ax)))
}
