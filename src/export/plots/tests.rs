use super::*;
use serde_json::json;

#[test]
fn sizes_parse_and_reject() {
    assert_eq!(parse_size("1600x1000").unwrap(), (1600, 1000));
    assert_eq!(parse_size(" 800 X 600 ").unwrap(), (800, 600));
    assert_eq!(parse_size("800×600").unwrap(), (800, 600));
    for bad in [
        "1600",
        "x1000",
        "1600x",
        "axb",
        "10x10",
        "100000x100",
        "-5x100",
    ] {
        let err = parse_size(bad).unwrap_err();
        assert!(
            matches!(&err, ExportError::BadSize { given, .. } if given == bad),
            "{bad}: {err}"
        );
    }
}

#[test]
fn numbers_are_compact() {
    assert_eq!(sig(0.13390, 4), "0.1339");
    assert_eq!(sig(12.5, 4), "12.5");
    assert_eq!(sig(-0.0077, 4), "-0.0077");
    assert_eq!(sig(1234567.0, 4), "1.235e6");
    assert_eq!(sig(0.00001234, 3), "1.23e-5");
    assert_eq!(sig(0.0, 4), "0");
    assert_eq!(sig(100.0, 3), "100");
}

#[test]
fn gains_are_flattened() {
    let g = json!({"pan": {"kp": 12.5, "kd": 0.25}, "k": [1.0, -2.5]});
    let text = compact_gains(&g);
    assert!(text.contains("pan.kp=12.5"), "{text}");
    assert!(text.contains("pan.kd=0.25"), "{text}");
    assert!(text.contains("k=[1, -2.5]"), "{text}");
    assert_eq!(compact_gains(&Value::Null), "");
}

#[test]
fn caption_has_profile_date_and_run() {
    let c = Caption {
        profile_name: "rpi-2006".into(),
        gains: json!({"kp": 2.0}),
        date: human_date("2025-03-01T14:02:11.123Z"),
        run_id: "ab12cd34".into(),
        title: None,
        lines: Vec::new(),
        rig: String::new(),
        profile_source: String::new(),
        controllers: String::new(),
    };
    assert_eq!(
        c.text(),
        "profile rpi-2006  ·  2025-03-01 14:02:11 UTC  ·  run ab12cd34  ·  gains kp=2"
    );
}

#[test]
fn every_kind_is_reachable_by_name() {
    assert_eq!(plot_kinds().len(), KINDS.len());
    for name in plot_kinds() {
        assert_eq!(find_kind(name).unwrap().name, *name);
    }
    assert_eq!(find_kind("track-ball").unwrap().name, "ball-track");
    assert!(matches!(
        find_kind("nope"),
        Err(ExportError::UnknownPlotKind { .. })
    ));
    assert_eq!(default_plot_for("vision"), Some("ball-track"));
    assert_eq!(default_plot_for("sweep"), Some("friction"));
    assert_eq!(default_plot_for("console"), Some("encoders"));
    assert_eq!(default_plot_for("step"), Some("step"));
    assert_eq!(default_plot_for("nothing"), None);
}

#[test]
fn missing_and_uneven_columns_are_named() {
    let t = [0.0, 1.0];
    let short = [0.0];
    let err = build_figure("track", &[("t_s", &t), ("ref_rad", &t)], &Value::Null).unwrap_err();
    assert!(
        matches!(&err, ExportError::MissingColumn { column, kind, .. } if column == "pos_rad" && kind == "track"),
        "{err}"
    );
    let err = build_figure(
        "track",
        &[("t_s", &t), ("ref_rad", &t), ("pos_rad", &short)],
        &Value::Null,
    )
    .unwrap_err();
    assert!(
        matches!(&err, ExportError::ColumnLength { column, .. } if column == "pos_rad"),
        "{err}"
    );
    let empty: [f64; 0] = [];
    let err = build_figure(
        "track",
        &[("t_s", &empty), ("ref_rad", &empty), ("pos_rad", &empty)],
        &Value::Null,
    )
    .unwrap_err();
    assert!(matches!(err, ExportError::NoData { .. }), "{err}");
}

#[test]
fn friction_lines_follow_the_fit_over_each_direction() {
    let v = [-3.0, -1.0, 1.0, 2.0, 5.0];
    let tq = [-0.2, -0.15, 0.14, 0.15, 0.17];
    let flagged = [0.0, 0.0, 0.0, 0.0, 1.0];
    let result = json!({
        "positive": {"coulomb_nm": 0.13, "viscous_nm_s_per_rad": 0.01},
        "negative": {"coulomb_nm": 0.14, "viscous_nm_s_per_rad": 0.02},
    });
    let fig = build_figure(
        "friction",
        &[
            ("velocity_rad_s", &v),
            ("torque_nm", &tq),
            ("flagged", &flagged),
        ],
        &result,
    )
    .unwrap();
    let p = &fig.panels[0];
    let pos = p
        .series
        .iter()
        .find(|s| s.label.starts_with("fit ω >"))
        .unwrap();
    // Over unflagged positive velocities 1..2: τ = 0.13 + 0.01 ω.
    assert_eq!(&*pos.x, &[1.0, 2.0]);
    assert!((pos.y[0] - 0.14).abs() < 1e-12 && (pos.y[1] - 0.15).abs() < 1e-12);
    let neg = p
        .series
        .iter()
        .find(|s| s.label.starts_with("fit ω <"))
        .unwrap();
    assert_eq!(&*neg.x, &[-3.0, -1.0]);
    assert!((neg.y[0] - (-0.14 - 0.06)).abs() < 1e-12);
    assert!(neg.label.contains("τ = −0.14 + 0.02·ω"), "{}", neg.label);
    let flagged = p.series.iter().find(|s| s.style == Style::Crosses).unwrap();
    assert_eq!(&*flagged.x, &[5.0]);
}

#[test]
fn step_annotations_come_from_the_result() {
    let t: Vec<f64> = (0..100).map(|i| i as f64 * 0.01).collect();
    let r: Vec<f64> = t
        .iter()
        .map(|&t| if t >= 0.1 { 1.0 } else { 0.0 })
        .collect();
    let p: Vec<f64> = t
        .iter()
        .map(|&t| {
            if t < 0.1 {
                0.0
            } else {
                1.0 + 0.2 * (-(t - 0.3f64).powi(2) * 100.0).exp()
            }
        })
        .collect();
    let z = vec![0.0; 100];
    let result = json!({"rise_time_s": 0.05, "settling_time_s": 0.4, "overshoot_pct": 20.0});
    let cols: Vec<(&str, &[f64])> = vec![
        ("t_s", &t),
        ("ref_rad", &r),
        ("pos_rad", &p),
        ("vel_est_rad_s", &z),
        ("torque_nm", &z),
    ];
    let fig = build_figure("step", &cols, &result).unwrap();
    let pos = &fig.panels[0];
    assert!((pos.vlines[0].x - 0.5).abs() < 1e-9, "{}", pos.vlines[0].x);
    assert!((pos.markers[0].x - 0.3).abs() < 1e-9);
    assert!(pos.markers[0].label.contains("20 %"));
    assert!(pos.notes[0].contains("0.05 s"));
    assert_eq!(fig.points, 100);
}

#[test]
fn strikes_are_numbered_from_one_with_the_target_and_its_changes() {
    let strike = [0.0, 1.0, 2.0, 3.0];
    let err = [0.1, -0.05, 0.02, 0.0];
    let target = [2.0, 2.0, 1.5, 1.5];
    let nan = [f64::NAN; 4];
    let fig = build_figure(
        "strikes",
        &[
            ("strike", &strike),
            ("error_m", &err),
            ("target_m", &target),
            ("lateral_error_m", &nan),
        ],
        &Value::Null,
    )
    .unwrap();
    assert!(fig.title.contains("targets 1.50–2.00 m"), "{}", fig.title);
    let history = &fig.panels[0];
    assert_eq!(history.series[0].x.as_ref(), &[1.0, 2.0, 3.0, 4.0]);
    assert!(history.integer_x);
    assert_eq!(history.vlines.len(), 1);
    assert_eq!(history.vlines[0].x, 2.5);
    assert!(history.vlines[0].label.contains("1.50 m"));
    // No lateral error measured: no sideways panel.
    assert_eq!(fig.panels.len(), 1);
    let lat = [0.01, 0.02, -0.01, 0.0];
    let fig = build_figure(
        "strikes",
        &[
            ("strike", &strike),
            ("error_m", &err),
            ("lateral_error_m", &lat),
        ],
        &serde_json::json!({"target_m": 2.0}),
    )
    .unwrap();
    assert_eq!(fig.panels.len(), 2);
    assert!(fig.title.ends_with(", target 2.00 m"), "{}", fig.title);
}
