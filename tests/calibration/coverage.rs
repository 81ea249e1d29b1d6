//! Each value's 95 % interval must cover the world's value on at least 18
//! of 20 seeds, for every step with a truth on the simulated rig. The seeds
//! are 101–120, which no interval was tuned on (the model-mismatch floors
//! were measured on seeds 1–5). Each step runs as `calibrate all` runs it,
//! on the profile the steps before it saved into, through
//! `ballstriker::sim::coverage` (what `calibrate coverage` runs).
//!
//! The drag's launches are 4 here, not `calibrate all`'s 10 (the same
//! estimator and intervals on fewer tracks: 10 launches on 20 seeds take
//! about 30 s of CPU); `full_run_at_calibrate_alls_settings` runs the
//! 10-launch figures of docs/measurements.md, ignored by default.

use ballstriker::checklist::Step;
use ballstriker::profile::{parse_with_overrides, LoadedProfile, EMBEDDED_DEFAULT};
use ballstriker::sim::coverage::{
    run_seed, summarize, CoverageOptions, CoverageRow, MIN_COVERED_OF_20,
};

const SEEDS: std::ops::RangeInclusive<u64> = 101..=120;

fn profile() -> LoadedProfile {
    parse_with_overrides(EMBEDDED_DEFAULT, "<embedded>", &[]).unwrap()
}

fn rows(steps: &[Step], opts: &CoverageOptions) -> Vec<CoverageRow> {
    let p = profile();
    SEEDS
        .flat_map(|seed| run_seed(&p, seed, steps, opts).unwrap())
        .collect()
}

/// Every key of `step` covered on at least 18 of the 20 seeds, with an
/// interval no wider than `max_rel_half_width` of the value (median): an
/// interval made wide enough to cover anything fails too.
fn assert_covers(step: Step, opts: &CoverageOptions, max_rel_half_width: f64) {
    let rows = rows(&[step], opts);
    let summary = summarize(&rows);
    assert!(!summary.is_empty(), "{step:?}: no rows");
    let mut failed = Vec::new();
    for k in &summary {
        assert_eq!(k.seeds, 20, "{}: {} seeds", k.key, k.seeds);
        let median_value = {
            let mut v: Vec<f64> = rows
                .iter()
                .filter(|r| r.key == k.key)
                .map(|r| r.value.abs())
                .collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let rel = k.median_half_width / median_value;
        let too_wide = rel.is_nan() || rel > max_rel_half_width;
        if k.covered < MIN_COVERED_OF_20 || too_wide {
            let missed: Vec<String> = rows
                .iter()
                .filter(|r| r.key == k.key && !r.covered)
                .map(|r| {
                    format!(
                        "seed {}: {:.6} vs {:.6} in {:?}",
                        r.seed, r.value, r.truth, r.ci95
                    )
                })
                .collect();
            failed.push(format!(
                "{}: {}/20 covered, median half-width {:.3} % of the value (at most {:.1} %); missed: {}",
                k.key,
                k.covered,
                100.0 * rel,
                100.0 * max_rel_half_width,
                missed.join("; ")
            ));
        }
    }
    assert!(failed.is_empty(), "{}", failed.join("\n"));
}

#[test]
fn launch_point_interval_covers_the_worlds_camera_height_on_18_of_20_seeds() {
    assert_covers(Step::LaunchPoint, &CoverageOptions::default(), 0.03);
}

#[test]
fn drag_intervals_cover_the_worlds_drag_and_camera_distance_on_18_of_20_seeds() {
    let opts = CoverageOptions {
        launches: 4,
        ..CoverageOptions::default()
    };
    assert_covers(Step::Drag, &opts, 0.15);
}

#[test]
fn pan_friction_intervals_cover_the_worlds_on_18_of_20_seeds() {
    assert_covers(Step::FrictionPan, &CoverageOptions::default(), 0.1);
}

#[test]
fn tilt_friction_intervals_cover_the_worlds_on_18_of_20_seeds() {
    assert_covers(Step::FrictionTilt, &CoverageOptions::default(), 0.1);
}

/// By the paddle (the launch method would cover 0 of 20: it reads the
/// launcher's delay after firing as latency too).
#[test]
fn latency_interval_covers_the_worlds_camera_latency_on_18_of_20_seeds() {
    assert_covers(Step::Latency, &CoverageOptions::default(), 0.05);
}

#[test]
#[ignore = "the figures of docs/measurements.md at calibrate all's settings (10 launches): about 2 minutes of CPU; run with --run-ignored"]
fn full_run_at_calibrate_alls_settings() {
    let opts = CoverageOptions::default();
    for step in [
        Step::LaunchPoint,
        Step::Drag,
        Step::Latency,
        Step::FrictionPan,
        Step::FrictionTilt,
    ] {
        assert_covers(step, &opts, 0.15);
    }
}

/// The world is the rig as built: saving what a calibration found into the
/// profile (every key `sim strike --calibrate` saves, moved well away)
/// leaves each seed's world where it was, so a campaign calibrated first
/// is scored against the same world as one that is not.
#[test]
fn saved_calibrations_leave_the_world_where_it_was() {
    use ballstriker::sim::coverage::STRIKE_STEPS;
    use ballstriker::sim::world::World;
    let p = profile();
    let saved = parse_with_overrides(
        EMBEDDED_DEFAULT,
        "<embedded>",
        &[
            "camera.center_height_m=1.05".into(),
            "camera.distance_m=3.3".into(),
            "camera.latency_s=0.055".into(),
            "ball.drag_coefficient=0.41".into(),
        ],
    )
    .unwrap();
    let written: Vec<&str> = STRIKE_STEPS
        .iter()
        .flat_map(|s| s.writes_keys().iter().copied())
        .collect();
    for key in [
        "camera.center_height_m",
        "camera.distance_m",
        "camera.latency_s",
        "ball.drag_coefficient",
    ] {
        assert!(
            written.contains(&key),
            "{key} is not a strike step's key: {written:?}"
        );
    }
    for seed in [1, 101, 117] {
        let world = |l: &LoadedProfile| {
            let r = World::perturbed(l, seed).unwrap().report();
            let values: Vec<(String, u64)> = r
                .parameters
                .iter()
                .map(|q| (q.key.clone(), q.world.to_bits()))
                .collect();
            (values, serde_json::to_string(&r.effects).unwrap())
        };
        assert_eq!(world(&p), world(&saved), "seed {seed}");
    }
}

/// `calibrate_for_strikes` saves each step's value into the profile the
/// strikes then plan on, the launch point carried to the drag's distance,
/// and each value lands near the world's.
#[test]
fn the_strike_calibration_saves_what_each_step_found() {
    use ballstriker::sim::coverage::calibrate_for_strikes;
    use ballstriker::sim::world::World;
    let p = profile();
    let seed = 103;
    let world = std::sync::Arc::new(World::perturbed(&p, seed).unwrap());
    let opts = CoverageOptions {
        launches: 4,
        ..CoverageOptions::default()
    };
    let (cal, rows) = calibrate_for_strikes(&p, world, seed, &opts).unwrap();
    let row = |key: &str| rows.iter().find(|r| r.key == key).unwrap();
    let c = &cal.profile;
    assert_eq!(c.camera.latency_s, row("camera.latency_s").value);
    assert_eq!(c.ball.drag_coefficient, row("ball.drag_coefficient").value);
    assert_eq!(c.camera.distance_m, row("camera.distance_m").value);
    // The launch point read at the profile's distance, carried to the drag's.
    let carried = ballstriker::checklist::center_height_at(
        row("camera.center_height_m").value,
        p.profile.camera.distance_m,
        c.camera.distance_m,
    );
    assert!(
        (c.camera.center_height_m - carried).abs() < 1e-12,
        "{} vs {carried}",
        c.camera.center_height_m
    );
    let lat = row("camera.latency_s");
    assert!(
        (lat.value - lat.truth).abs() < 0.003,
        "latency {} against the world's {}",
        lat.value,
        lat.truth
    );
    assert!(
        (p.profile.camera.latency_s - lat.truth).abs() > 0.003,
        "the profile's latency already was the world's"
    );
}
