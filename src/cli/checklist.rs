//! `calibrate all`: the checklist's steps run in order, each as its own
//! command would run it (on the profile the steps before it saved into),
//! stopping at the first that fails, with the step and the reason. Each
//! step's record goes beside the profile (the saving commands write their
//! own; the others are written here), so `calibrate status` shows the run.

use super::{dispatch, CmdResult, Ctx, Output};
use anyhow::{bail, Context};
use ballstriker::checklist::{record, records_path, Outcome, Step, StepRecord};
use ballstriker::profile::{is_shipped, DEFAULT_PROFILE};
use clap::Parser;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// The launches the drag and latency steps use.
pub(crate) const LAUNCHES: &str = "10";
/// A controller check passes within ±2 mrad by this time, s…
pub(crate) const SETTLE_BY_S: f64 = 1.0;
/// …with at most this overshoot, %.
pub(crate) const MAX_OVERSHOOT_PCT: f64 = 5.0;
/// Test strikes, and the share of them that must strike.
const TEST_STRIKES: &str = "10";
pub(crate) const MIN_STRUCK: f64 = 0.8;

/// The `--profile` each step runs with: the same file, or for a shipped
/// profile (or the built-in copy) its name, which resolves to the rig's
/// own profile once a step has saved into it.
pub(crate) fn profile_arg(ctx: &Ctx) -> String {
    match ctx.profile.path.as_deref() {
        Some(p) if !is_shipped(p) => p.display().to_string(),
        Some(p) => p
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or(DEFAULT_PROFILE)
            .to_string(),
        None => DEFAULT_PROFILE.to_string(),
    }
}

/// Run `args` as a command of its own on the profile as it is now on disk.
pub(crate) fn run_step(ctx: &Ctx, args: &[String]) -> anyhow::Result<Output> {
    let g = &ctx.global;
    let mut argv: Vec<String> = vec![
        "ballstriker".into(),
        "--json".into(),
        "--profile".into(),
        profile_arg(ctx),
        "--rig".into(),
        g.rig.clone(),
        "--world".into(),
        g.world.clone(),
        "--seed".into(),
        ctx.seed().to_string(),
    ];
    for s in &g.set {
        argv.push("--set".into());
        argv.push(s.clone());
    }
    argv.extend(args.iter().cloned());
    let cli = crate::Cli::try_parse_from(&argv).map_err(|e| anyhow::anyhow!("{e}"))?;
    let loaded = ballstriker::profile::load(&cli.global.profile, &cli.global.set)?;
    let step_ctx = Ctx::new(cli.global, loaded, argv.clone());
    let out = dispatch(&step_ctx, cli.command)?;
    if out.status != 0 {
        bail!("{}", out.text.lines().last().unwrap_or("it ran but failed"));
    }
    Ok(out)
}

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

/// Where `all` keeps what a step writes beside the records (a background,
/// a ruler): `<records dir>/<name>-<what>`.
pub(crate) fn beside_records(ctx: &Ctx, what: &str) -> anyhow::Result<PathBuf> {
    let rec = records_path(ctx.profile.path.as_deref())?;
    let stem = rec
        .file_name()
        .and_then(|n| n.to_str())
        .and_then(|n| n.strip_suffix(".calibration.json"))
        .unwrap_or(DEFAULT_PROFILE)
        .to_string();
    let dir = rec.parent().map(Path::to_path_buf).unwrap_or_default();
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir.join(format!("{stem}-{what}")))
}

/// The camera scale on the simulated rig: a ruler read off the world's
/// camera, a ball held at the launch point and one at 1 m on the ruler
/// above it, each found by the detector in rendered frames.
fn sim_ruler(ctx: &Ctx, out: &Path) -> anyhow::Result<Value> {
    use ballstriker::sim::camera::BallTruth;
    use ballstriker::vision::calib::RulerCalibration;
    use ballstriker::vision::detect::{Detector, DetectorConfig};
    use ballstriker::vision::source::FrameSource;
    use ballstriker::vision::Calibration;
    use std::sync::Arc;
    let p = &ctx.profile.profile;
    let world = ctx.world()?;
    let calib = Calibration::from_profile(&p.camera)?;
    let cfg = DetectorConfig::for_rig(
        p,
        &calib,
        p.camera.width_px,
        p.camera.height_px,
        // The whole frame: the ball on the ruler is far from the launch point.
        10.0,
    )?;
    let centroid = |height_m: f64| -> anyhow::Result<(f64, f64)> {
        let truth: Arc<dyn BallTruth> =
            Arc::new(move |_t: f64| -> Option<(f64, f64)> { Some((0.0, height_m)) });
        let mut cam = world.sim_camera(truth, 9, ctx.seed())?;
        let mut det = Detector::new(cfg.clone())?;
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        while let Some(f) = cam.next_frame()? {
            if let Some(d) = det.detect(&f.image, &calib)?.detection {
                xs.push(d.x_px);
                ys.push(d.y_px);
            }
        }
        if xs.len() < 5 {
            bail!(
                "the ball at {height_m} m on the ruler was found in {} of 9 frames",
                xs.len()
            );
        }
        let m = |v: &mut Vec<f64>| {
            v.sort_by(|a, b| a.total_cmp(b));
            v[v.len() / 2]
        };
        Ok((m(&mut xs), m(&mut ys)))
    };
    let p1 = centroid(0.0)?;
    let p2 = centroid(1.0)?;
    let r = RulerCalibration::new(p1, p2, 1.0)?;
    Calibration::Ruler(r).save(out)?;
    Ok(
        json!({"kind": "ruler", "out": out.display().to_string(), "px_per_m": r.px_per_m, "p1_px": p1, "p2_px": p2}),
    )
}

/// What a step did: its command's JSON, or why it was left to the
/// technician (a step a real rig's technician does by hand).
pub(crate) enum StepRun {
    Ran(Value),
    ByHand(String),
}

/// One step's result.
pub(crate) fn run_one(
    ctx: &Ctx,
    step: Step,
    save: bool,
    camera: &[String],
) -> anyhow::Result<StepRun> {
    let sim = ctx.is_sim();
    let with_camera = |mut v: Vec<String>| {
        v.extend(camera.iter().cloned());
        v
    };
    let with_save = |mut v: Vec<String>| {
        if save {
            v.push("--save".into());
        }
        v
    };
    let by_hand = |how: &str| {
        StepRun::ByHand(format!(
            "by hand on {}: {how} (see `calibrate status`)",
            ctx.global.rig
        ))
    };
    Ok(StepRun::Ran(match step {
        Step::HostCheck => {
            let out = run_step(ctx, &s(&["doctor", "--timing-s", "1"]))?;
            let failed: Vec<String> = out.json["checks"]
                .as_array()
                .into_iter()
                .flatten()
                .filter(|c| c["status"] == "fail")
                .map(|c| format!("{}: {}", c["check"], c["detail"]))
                .collect();
            if !failed.is_empty() {
                bail!("the host check failed: {}", failed.join("; "));
            }
            out.json
        }
        Step::Background if !sim => {
            return Ok(by_hand(
                "`calibrate background --input CAMERA --out DIR` with the scene empty",
            ))
        }
        Step::CameraScale if !sim => {
            return Ok(by_hand(
                "`calibrate ruler` or `calibrate grid` on an image of a ruler or a dot grid",
            ))
        }
        Step::TestStrikes if !sim => {
            return Ok(by_hand(
                "`strike --target-m D --landing-m M` a few times, typing each landing",
            ))
        }
        Step::Background => {
            let dir = beside_records(ctx, "background")?;
            let d = dir.display().to_string();
            let out = run_step(ctx, &s(&["calibrate", "background", "--sim", "--out", &d]))?;
            out.json
        }
        Step::CameraScale => {
            let out = beside_records(ctx, "ruler.toml")?;
            sim_ruler(ctx, &out)?
        }
        Step::LaunchPoint => {
            let out = run_step(
                ctx,
                &with_camera(with_save(s(&["calibrate", "launch-point"]))),
            )?;
            out.json
        }
        Step::Drag => {
            let out = run_step(
                ctx,
                &with_camera(with_save(s(&["calibrate", "drag", "--launches", LAUNCHES]))),
            )?;
            out.json
        }
        Step::Latency => {
            let out = run_step(ctx, &with_camera(with_save(s(&["calibrate", "latency"]))))?;
            out.json
        }
        Step::FrictionPan | Step::FrictionTilt => {
            let axis = if step == Step::FrictionPan {
                "pan"
            } else {
                "tilt"
            };
            let out = run_step(ctx, &with_save(s(&["ident", "friction", "--axis", axis])))?;
            out.json
        }
        Step::ControllerCheck => {
            let mut axes = serde_json::Map::new();
            for (axis, target) in [("pan", "0.5"), ("tilt", "1.0")] {
                let out = run_step(ctx, &s(&["step", "--axis", axis, "--target-rad", target]))?;
                let settle = out.json["settling_2mrad_s"]
                    .as_f64()
                    .unwrap_or(f64::INFINITY);
                let over = out.json["overshoot_pct"].as_f64().unwrap_or(f64::INFINITY);
                if !(settle <= SETTLE_BY_S && over <= MAX_OVERSHOOT_PCT) {
                    bail!(
                        "the {axis} step to {target} rad: within ±2 mrad after {settle:.3} s, overshoot {over:.1} % (limits {SETTLE_BY_S} s, {MAX_OVERSHOOT_PCT} %)"
                    );
                }
                axes.insert(axis.into(), out.json);
            }
            Value::Object(axes)
        }
        Step::TestStrikes => {
            let out = run_step(
                ctx,
                &s(&[
                    "sim",
                    "strike",
                    "--launches",
                    TEST_STRIKES,
                    "--target-m",
                    "2.0",
                ]),
            )?;
            let rate = out.json["hit_rate"].as_f64().unwrap_or(0.0);
            if rate < MIN_STRUCK {
                bail!(
                    "{:.0} % of the test strikes struck (at least {:.0} % must)",
                    rate * 100.0,
                    MIN_STRUCK * 100.0
                );
            }
            out.json
        }
    }))
}

/// The steps to run: all, from `from` on, or only those named.
fn chosen(from: Option<&str>, only: Option<&str>) -> anyhow::Result<Vec<Step>> {
    let mut steps: Vec<Step> = Step::ALL.to_vec();
    if let Some(f) = from {
        let f = Step::from_name(f).context("--from")?;
        steps.retain(|s| *s >= f);
    }
    if let Some(o) = only {
        let names: Vec<Step> = o
            .split(',')
            .map(|n| Step::from_name(n.trim()))
            .collect::<Result<_, _>>()
            .context("--only")?;
        steps.retain(|s| names.contains(s));
    }
    Ok(steps)
}

/// The run folders a step's result names (`log`, or each axis's).
fn run_logs(json: &Value) -> Vec<String> {
    let mut out: Vec<String> = json["log"]
        .as_str()
        .map(str::to_string)
        .into_iter()
        .collect();
    for axis in ["pan", "tilt"] {
        if let Some(l) = json[axis]["log"].as_str() {
            out.push(l.to_string());
        }
    }
    out
}

/// What else a step's result says it wrote (the camera scale's ruler).
fn step_files(step: Step, json: &Value) -> Vec<String> {
    match step {
        Step::Background | Step::CameraScale => json["out"]
            .as_str()
            .map(str::to_string)
            .into_iter()
            .collect(),
        _ => Vec::new(),
    }
}

pub fn all(
    ctx: &Ctx,
    from: Option<&str>,
    only: Option<&str>,
    save: bool,
    camera: &[String],
) -> CmdResult {
    let steps = chosen(from, only)?;
    let started = std::time::Instant::now();
    let mut done = Vec::new();
    let mut failed = None;
    for step in steps {
        if ballstriker::signals::pending().is_some() {
            break;
        }
        eprintln!("calibrate all: {} ({})", step.name(), step.title());
        let t0 = std::time::Instant::now();
        let result = run_one(ctx, step, save, camera);
        let wall_s = t0.elapsed().as_secs_f64();
        // The profile as the step left it (its saves included).
        let now = ballstriker::profile::load(&profile_arg(ctx), &[])?;
        match result {
            // Left to the technician: listed, not recorded (its state stays
            // what the technician's own run of it made it).
            Ok(StepRun::ByHand(how)) => {
                eprintln!("calibrate all: {}: {how}", step.name());
                done.push(json!({"step": step.name(), "outcome": "by_hand", "reason": how, "wall_s": wall_s}));
            }
            Ok(StepRun::Ran(json)) => {
                // A saving command wrote the step's record: it gains where
                // its runs are; the others' records are written here.
                let at = now.path.as_deref().or(ctx.profile.path.as_deref());
                let logs = run_logs(&json);
                let t = time::OffsetDateTime::now_utc().unix_timestamp_nanos() as f64 * 1e-9;
                // `calibrate background` records itself, with its folder.
                let amended = step == Step::Background
                    || (save
                        && !step.writes_keys().is_empty()
                        && ballstriker::checklist::add_run_logs(at, step, &logs, t, wall_s + 5.0)?);
                if !amended {
                    let mut rec = StepRecord::now(step, &ctx.global.rig, &now, Outcome::Ok);
                    for l in &logs {
                        rec = rec.with_run_log(l);
                    }
                    for f in step_files(step, &json) {
                        rec = rec.with_file(&f);
                    }
                    record(at, rec)?;
                }
                done.push(
                    json!({"step": step.name(), "outcome": "ok", "wall_s": wall_s, "result": json}),
                );
            }
            Err(e) => {
                let why = format!("{e:#}").replace(['\n', '\r'], " ");
                let rec =
                    StepRecord::now(step, &ctx.global.rig, &now, Outcome::Failed(why.clone()));
                record(now.path.as_deref().or(ctx.profile.path.as_deref()), rec)?;
                done.push(json!({"step": step.name(), "outcome": "failed", "reason": why, "wall_s": wall_s}));
                failed = Some((step, why));
                break;
            }
        }
    }
    let mut text: Vec<String> = done
        .iter()
        .map(|d| {
            format!(
                "{:<18} {} ({:.1} s){}",
                d["step"].as_str().unwrap_or(""),
                d["outcome"].as_str().unwrap_or(""),
                d["wall_s"].as_f64().unwrap_or(0.0),
                d["reason"]
                    .as_str()
                    .map(|r| format!(": {r}"))
                    .unwrap_or_default()
            )
        })
        .collect();
    let status = match &failed {
        Some((step, why)) => {
            text.push(format!("stopped at {}: {why}", step.name()));
            1
        }
        None => 0,
    };
    let mut out = Output::new(
        json!({
            "steps": done,
            "failed": failed.as_ref().map(|(s, why)| json!({"step": s.name(), "reason": why})),
            "saved": save,
            "wall_s": started.elapsed().as_secs_f64(),
        }),
        text.join("\n"),
    );
    out.status = status;
    Ok(out)
}

/// The plot each step's runs make for the report.
fn plot_kind(step: Step) -> Option<&'static str> {
    match step {
        Step::FrictionPan | Step::FrictionTilt => Some("friction"),
        Step::ControllerCheck => Some("step"),
        Step::TestStrikes => Some("strikes"),
        _ => None,
    }
}

/// `calibrate report --out DIR`: `report.md` (the rig, the profile and its
/// hash, the date, each step's state and values with their 95 % interval,
/// the profile's value beside each) and each step's plots as PNGs.
pub fn report(ctx: &Ctx, out: &Path) -> CmdResult {
    use ballstriker::checklist::{key_text, status, Records};
    use ballstriker::export::plots::export_plot;
    use ballstriker::export::runlog::RunData;
    if out.exists() && !out.is_dir() {
        bail!("--out {}: not a folder", out.display());
    }
    std::fs::create_dir_all(out).with_context(|| format!("--out {}", out.display()))?;
    let rec_path = records_path(ctx.profile.path.as_deref())?;
    let records = Records::load(&rec_path)?;
    let now = time::OffsetDateTime::now_utc();
    let rows = status(
        &ctx.profile,
        &records,
        now.unix_timestamp_nanos() as f64 * 1e-9,
    );
    let doc: toml::Table = ctx.profile.text.parse().unwrap_or_default();
    let mut md = String::new();
    md.push_str("# Calibration report\n\n");
    md.push_str(&format!(
        "- Date: {}\n- Rig: {}\n- Profile: {} (SHA-256 {})\n- Records: {}\n\n",
        now.format(&time::format_description::well_known::Rfc3339)
            .unwrap_or_default(),
        ctx.global.rig,
        ctx.profile.source,
        ctx.profile.hash_hex(),
        rec_path.display()
    ));
    md.push_str("| # | step | state | last run | rig | reason |\n|---|---|---|---|---|---|\n");
    for (i, r) in rows.iter().enumerate() {
        let state = serde_json::to_value(&r.state)?
            .as_str()
            .unwrap_or("")
            .to_string();
        let last = records.latest(r.step);
        md.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            i + 1,
            r.title,
            if state == "fresh" {
                "fresh (pass)".to_string()
            } else {
                state
            },
            r.last_run.clone().unwrap_or_else(|| "—".into()),
            last.map_or("—", |l| l.rig.as_str()),
            r.reason.replace('|', "/")
        ));
    }
    md.push_str("\n## Values\n\n| step | key | old | new | 95 % interval | in the profile now |\n|---|---|---|---|---|---|\n");
    for step in Step::ALL {
        let Some(last) = records.latest(step) else {
            continue;
        };
        for (k, v) in &last.values {
            let ci = last
                .ci95
                .get(k)
                .map_or_else(|| "—".to_string(), |c| format!("{:.6} – {:.6}", c[0], c[1]));
            let old = last
                .previous
                .get(k)
                .map_or_else(|| "—".to_string(), |o| format!("{o:.6}"));
            md.push_str(&format!(
                "| {} | `{k}` | {old} | {v:.6} | {ci} | {} |\n",
                step.name(),
                key_text(&doc, k)
            ));
        }
    }
    let mut pngs = Vec::new();
    md.push_str("\n## Plots\n\n");
    for step in Step::ALL {
        let (Some(last), Some(kind)) = (records.latest(step), plot_kind(step)) else {
            continue;
        };
        for (j, log) in last.run_logs.iter().enumerate() {
            let name = format!("{}-{}.png", step.name(), j + 1);
            let file = out.join(&name);
            let data = match RunData::load(Path::new(log)) {
                Ok(d) => d,
                Err(e) => {
                    md.push_str(&format!(
                        "- {}: the run {log} cannot be read: {e}\n",
                        step.name()
                    ));
                    continue;
                }
            };
            match export_plot(&data, kind, &file, (1600, 1000)) {
                Ok(_) => {
                    md.push_str(&format!(
                        "![{} ({kind}, run {log})]({name})\n\n*{}: the {kind} plot of run `{log}`.*\n\n",
                        step.title(),
                        step.title()
                    ));
                    pngs.push(file.display().to_string());
                }
                Err(e) => md.push_str(&format!("- {}: no plot: {e}\n", step.name())),
            }
        }
    }
    let md_path = out.join("report.md");
    ballstriker::profile::write_atomic(&md_path, &md)
        .with_context(|| format!("writing {}", md_path.display()))?;
    Ok(Output::new(
        json!({"report": md_path.display().to_string(), "plots": pngs, "steps": rows}),
        format!("wrote {} and {} plot(s)", md_path.display(), pngs.len()),
    ))
}

/// The camera whose view the saved background is compared with.
#[derive(Debug, Clone)]
pub(crate) enum ViewCamera {
    /// The simulated world's camera (its scene drawn for the run's seed, as
    /// `calibrate background --sim` learnt it; fresh sensor noise).
    Sim,
    /// A real rig's camera.
    Live(ballstriker::strike::live_camera::LiveInput),
}

/// A few frames of the view now (`VIEW_FRAMES`).
fn view_frames(ctx: &Ctx, camera: &ViewCamera) -> anyhow::Result<Vec<opencv::core::Mat>> {
    use ballstriker::sim::BallTruth;
    use ballstriker::strike::live_camera::LiveInput;
    use ballstriker::vision::detect::view_check::VIEW_FRAMES;
    use ballstriker::vision::source::{CameraSource, FrameSource, ImageFolderSource};
    let p = &ctx.profile.profile;
    let n = VIEW_FRAMES;
    let mut source: Box<dyn FrameSource> = match camera {
        ViewCamera::Sim => {
            let world = ctx.world()?;
            let none: std::sync::Arc<dyn BallTruth> = std::sync::Arc::new(|_t: f64| None);
            // The same scene the background was learnt from, other noise.
            let scene = world.camera_scene(ctx.seed());
            Box::new(world.sim_camera_in_scene(
                none,
                n as u64,
                ctx.seed().wrapping_add(1),
                &scene,
            )?)
        }
        ViewCamera::Live(LiveInput::Folder(dir)) => Box::new(
            ImageFolderSource::open(dir, None, p.camera.frame_rate_hz)
                .with_context(|| format!("--camera-dir {}", dir.display()))?
                .last(n),
        ),
        ViewCamera::Live(LiveInput::Device(dev)) => Box::new(
            CameraSource::open(
                dev,
                ballstriker::vision::camera::CameraRequest::from_profile(&p.camera),
            )
            .with_context(|| format!("--device {dev}"))?,
        ),
    };
    let mut frames = Vec::with_capacity(n);
    while frames.len() < n {
        match source.next_frame()? {
            Some(f) => frames.push(f.image),
            None => break,
        }
    }
    if frames.is_empty() {
        bail!("{}: no frames", source.describe());
    }
    Ok(frames)
}

/// The saved background (the background step's latest record's folder)
/// against the camera's view now; none when there is no background saved
/// to compare.
pub(crate) fn background_view(
    ctx: &Ctx,
    records: &ballstriker::checklist::Records,
    camera: &ViewCamera,
) -> Option<ballstriker::checklist::BackgroundView> {
    use ballstriker::checklist::BackgroundView;
    use ballstriker::vision::detect::BackgroundModel;
    let dir = ballstriker::checklist::saved_background(records)?;
    let bg = match BackgroundModel::load(&dir) {
        Ok(bg) => bg,
        Err(e) => return Some(BackgroundView::Unusable(format!("{}: {e}", dir.display()))),
    };
    let frames = match view_frames(ctx, camera) {
        Ok(f) => f,
        Err(e) => return Some(BackgroundView::NoCamera(format!("{e:#}"))),
    };
    Some(match bg.compare_view(&frames) {
        Ok(c) => BackgroundView::Compared {
            differs: c.differs(),
            found: c.describe(),
        },
        Err(e) => BackgroundView::Unusable(e.to_string()),
    })
}

/// `calibrate coverage`: each step with a truth on the simulated rig, run
/// on each seed as `calibrate all` runs it; how many seeds each key's 95 %
/// interval covers the world's value on.
pub fn coverage(ctx: &Ctx, seeds: &str, only: Option<&str>, launches: u32) -> CmdResult {
    use ballstriker::sim::coverage::{self, CoverageOptions};
    if !ctx.is_sim() {
        bail!(
            "--rig {}: coverage is scored against the simulated world's truth: it runs on --rig sim",
            ctx.global.rig
        );
    }
    if ctx.global.world != "perturbed" {
        bail!(
            "--world {}: coverage draws a perturbed world per seed (--world perturbed)",
            ctx.global.world
        );
    }
    if !ctx.global.world_set.is_empty() {
        bail!("--world-set: coverage runs each seed's world as drawn, with all its effects");
    }
    if !ballstriker::sim::launch_calib::LAUNCHES.contains(&launches) {
        bail!("--launches must be in 2..=1000, got {launches}");
    }
    let seeds = coverage::parse_seeds(seeds)?;
    let steps: Vec<Step> = match only {
        None => coverage::STEPS.to_vec(),
        Some(o) => o
            .split(',')
            .map(|n| Step::from_name(n.trim()))
            .collect::<Result<_, _>>()
            .context("--only")?,
    };
    let opts = CoverageOptions {
        launches,
        ..CoverageOptions::default()
    };
    let started = std::time::Instant::now();
    let mut rows = Vec::new();
    for (i, seed) in seeds.iter().enumerate() {
        if ballstriker::signals::pending().is_some() {
            bail!("interrupted after {i} of {} seeds", seeds.len());
        }
        eprintln!(
            "calibrate coverage: seed {seed} ({} of {})",
            i + 1,
            seeds.len()
        );
        rows.extend(coverage::run_seed(&ctx.profile, *seed, &steps, &opts)?);
    }
    let summary = coverage::summarize(&rows);
    let mut text = vec![format!(
        "{:<14} {:<44} {:>8} {:>14} {:>14}",
        "step", "key", "covered", "median ±", "median |err|"
    )];
    for k in &summary {
        text.push(format!(
            "{:<14} {:<44} {:>5}/{:<2} {:>14.6} {:>14.6}",
            k.step.name(),
            k.key,
            k.covered,
            k.seeds,
            k.median_half_width,
            k.median_abs_error
        ));
    }
    Ok(Output::new(
        json!({
            "seeds": seeds,
            "launches": launches,
            "summary": summary,
            "rows": rows,
            "wall_s": started.elapsed().as_secs_f64(),
        }),
        text.join("\n"),
    ))
}
