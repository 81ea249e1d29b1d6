//! The camera latency by the paddle on the simulated rig: on 20 seeds the
//! world's latency lies within the reported 95 % interval at least 18
//! times, and never far from the value found. The seeds are not the ones
//! the method was tuned on (1–5).

use assert_cmd::Command;

fn latency_on(seed: u64, profiles: &std::path::Path) -> serde_json::Value {
    let out = Command::cargo_bin("ballstriker")
        .unwrap()
        .env("BALLSTRIKER_RIG_PROFILES", profiles)
        .args([
            "--seed",
            &seed.to_string(),
            "--json",
            "calibrate",
            "latency",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "seed {seed}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn the_paddles_latency_interval_covers_the_worlds_on_20_seeds() {
    let profiles = tempfile::tempdir().unwrap();
    let seeds: Vec<u64> = (121..=140).collect();
    let results: Vec<(u64, serde_json::Value)> = std::thread::scope(|s| {
        let halves: Vec<_> = seeds
            .chunks(10)
            .map(|chunk| {
                let dir = profiles.path();
                s.spawn(move || {
                    chunk
                        .iter()
                        .map(|&seed| (seed, latency_on(seed, dir)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        halves.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    let mut covered = 0;
    let mut report = Vec::new();
    for (seed, v) in &results {
        assert_eq!(v["method"], "paddle", "{v}");
        let got = v["latency_s"].as_f64().unwrap();
        let truth = v["truth_latency_s"].as_f64().unwrap();
        let ci = [
            v["latency_ci95_s"][0].as_f64().unwrap(),
            v["latency_ci95_s"][1].as_f64().unwrap(),
        ];
        let inside = ci[0] <= truth && truth <= ci[1];
        covered += usize::from(inside);
        report.push(format!(
            "seed {seed}: {:.2} ms, 95 % [{:.2}, {:.2}], world {:.2} ms{}",
            got * 1e3,
            ci[0] * 1e3,
            ci[1] * 1e3,
            truth * 1e3,
            if inside { "" } else { "  (outside)" }
        ));
        // Far nearer than the launcher's delay (3–12 ms) that the launch
        // method reads as latency.
        assert!((got - truth).abs() < 1e-3, "{}", report.join("\n"));
    }
    assert!(
        covered >= 18,
        "{covered} of 20 covered:\n{}",
        report.join("\n")
    );
}
