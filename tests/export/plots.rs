//! Plot export from recorded runs: every kind to PNG and SVG, checked for the
//! asked size and for real content (each series' colour, title, caption and
//! axis text), plus the typed errors.

use crate::support::export as export_support;

use ballstriker::export::plots::{build_figure, palette, Style};
use ballstriker::export::{
    export_plot, parse_size, render_rgb, render_series, Caption, ExportError, RunData,
};
use serde_json::json;
use std::path::Path;

/// Width, height, bit depth and colour type from a PNG's IHDR chunk.
fn png_header(path: &Path) -> (u32, u32, u8, u8) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(
        &bytes[..8],
        b"\x89PNG\r\n\x1a\n",
        "{}: not a PNG",
        path.display()
    );
    assert_eq!(&bytes[12..16], b"IHDR");
    let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    (w, h, bytes[24], bytes[25])
}

struct Bitmap<'a> {
    rgb: &'a [u8],
    w: usize,
    h: usize,
}

impl Bitmap<'_> {
    fn px(&self, x: usize, y: usize) -> (u8, u8, u8) {
        let i = (y * self.w + x) * 3;
        (self.rgb[i], self.rgb[i + 1], self.rgb[i + 2])
    }
    fn count(
        &self,
        rows: std::ops::Range<usize>,
        cols: std::ops::Range<usize>,
        f: impl Fn((u8, u8, u8)) -> bool,
    ) -> usize {
        let mut n = 0;
        for y in rows {
            for x in cols.clone() {
                if f(self.px(x, y)) {
                    n += 1;
                }
            }
        }
        n
    }
    fn near(&self, c: (u8, u8, u8), tol: i32) -> usize {
        self.count(0..self.h, 0..self.w, |p| {
            (p.0 as i32 - c.0 as i32).abs()
                + (p.1 as i32 - c.1 as i32).abs()
                + (p.2 as i32 - c.2 as i32).abs()
                <= tol
        })
    }
    fn distinct(&self) -> usize {
        let mut set = std::collections::HashSet::new();
        for p in self.rgb.chunks_exact(3) {
            set.insert((p[0], p[1], p[2]));
        }
        set.len()
    }
}

fn dark(p: (u8, u8, u8)) -> bool {
    p.0 < 110 && p.1 < 110 && p.2 < 110
}

#[test]
fn every_kind_exports_a_png_of_the_asked_size() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    for (kind, dir) in export_support::all_runs(&logs) {
        let data = RunData::load(&dir).unwrap();
        for size in [(1600, 1000), (1024, 640)] {
            let out = tmp.path().join(format!("{kind}-{}x{}.png", size.0, size.1));
            let s = export_plot(&data, kind, &out, size).unwrap();
            assert_eq!((s.width, s.height), size);
            assert_eq!(s.kind, kind);
            assert_eq!(s.points, data.rows());
            assert!(s.drawn_points > 0);
            assert_eq!(png_header(&out), (size.0, size.1, 8, 2), "{kind}");
            // A blank 1600x1000 PNG compresses to a few kB.
            let len = std::fs::metadata(&out).unwrap().len();
            assert!(len > 20_000, "{kind}: {len} bytes looks blank");
        }
    }
}

#[test]
fn every_kind_draws_its_series_and_text() {
    let tmp = tempfile::tempdir().unwrap();
    for (kind, dir) in export_support::all_runs(tmp.path()) {
        let data = RunData::load(&dir).unwrap();
        let caption = Caption::from_manifest(&data.manifest);
        let (w, h) = (1600usize, 1000usize);
        let (rgb, _) = render_rgb(
            kind,
            &data.series(),
            &data.manifest.result,
            &caption,
            (w as u32, h as u32),
        )
        .unwrap();
        assert_eq!(rgb.len(), w * h * 3);
        let bm = Bitmap { rgb: &rgb, w, h };

        let white = bm.near((255, 255, 255), 0);
        let ink = w * h - white;
        assert!(
            ink > w * h / 50 && ink < w * h * 6 / 10,
            "{kind}: {ink} non-white pixels"
        );
        // Anti-aliased text and blended dots give many shades; bare axes do not.
        assert!(bm.distinct() > 60, "{kind}: {} colours", bm.distinct());

        // Each series is drawn in its colour (dots are 75 % opaque on white).
        let fig = build_figure(kind, &data.series(), &data.manifest.result).unwrap();
        for panel in &fig.panels {
            for s in &panel.series {
                let c = s.color;
                let want = if s.style == Style::Dots {
                    let mix = |v: u8| (v as f64 * 0.75 + 255.0 * 0.25).round() as u8;
                    (mix(c.0), mix(c.1), mix(c.2))
                } else {
                    (c.0, c.1, c.2)
                };
                let n = bm.near(want, 24);
                assert!(
                    n > 40,
                    "{kind}: series '{}' {want:?}: only {n} pixels",
                    s.label
                );
            }
        }
        // The check can fail: a colour no kind uses is absent.
        assert_eq!(bm.near((255, 0, 255), 10), 0, "{kind}");

        // Title text in the top band, centred.
        let title = bm.count(0..70, w / 4..w * 3 / 4, dark);
        assert!(title > 400, "{kind}: title band has {title} dark pixels");
        // Caption text in the bottom band (grey ink).
        let cap = bm.count(h - 40..h, 0..w / 2, |p| p.0 < 160 && p.1 < 160 && p.2 < 160);
        assert!(cap > 400, "{kind}: caption band has {cap} ink pixels");
        // Y-axis description and tick labels left of the plot.
        let axis = bm.count(80..h - 80, 0..120, dark);
        assert!(axis > 400, "{kind}: y-axis text has {axis} dark pixels");
    }
}

#[test]
fn svg_export_has_size_text_and_traces() {
    let tmp = tempfile::tempdir().unwrap();
    for (kind, dir) in export_support::all_runs(&tmp.path().join("logs")) {
        let data = RunData::load(&dir).unwrap();
        let out = tmp.path().join(format!("{kind}.SVG"));
        let s = export_plot(&data, kind, &out, (1600, 1000)).unwrap();
        assert_eq!((s.width, s.height), (1600, 1000));
        let svg = std::fs::read_to_string(&out).unwrap();
        assert!(
            svg.starts_with("<svg width=\"1600\" height=\"1000\""),
            "{kind}: {}",
            &svg[..80]
        );
        assert!(svg.trim_end().ends_with("</svg>"), "{kind}");
        let fig = build_figure(kind, &data.series(), &data.manifest.result).unwrap();
        assert!(svg.contains(&fig.title), "{kind}: no title");
        assert!(
            svg.contains(&format!("run {}", data.manifest.id)),
            "{kind}: no caption"
        );
        let c = fig.panels[0].series[0].color;
        let hex = format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2);
        assert!(
            svg.contains(&hex),
            "{kind}: first series colour {hex} missing"
        );
        assert!(svg.matches("<text").count() > 10, "{kind}: too little text");
    }
}

#[test]
fn console_series_export_without_a_csv() {
    let tmp = tempfile::tempdir().unwrap();
    let t: Vec<f64> = (0..500).map(|i| i as f64 * 0.002).collect();
    let r: Vec<f64> = t.iter().map(|t| (t * 6.0).sin()).collect();
    let p: Vec<f64> = t.iter().map(|t| 0.9 * (t * 6.0 - 0.1).sin()).collect();
    let caption = Caption {
        profile_name: "rpi-2006".into(),
        title: Some("Console: pan tracking".into()),
        ..Default::default()
    };
    let out = tmp.path().join("live.png");
    let s = render_series(
        "track",
        &[("t_s", &t), ("ref_rad", &r), ("pos_rad", &p)],
        &json!({}),
        &caption,
        &out,
        (900, 600),
    )
    .unwrap();
    assert_eq!(s.points, 500);
    assert_eq!(png_header(&out).0, 900);
    let svg_out = tmp.path().join("live.svg");
    render_series(
        "track",
        &[("t_s", &t), ("ref_rad", &r), ("pos_rad", &p)],
        &json!({}),
        &caption,
        &svg_out,
        (900, 600),
    )
    .unwrap();
    assert!(std::fs::read_to_string(&svg_out)
        .unwrap()
        .contains("Console: pan tracking"));
}

#[test]
fn long_traces_are_thinned_for_drawing_only() {
    let tmp = tempfile::tempdir().unwrap();
    let (rows, result) = export_support::step_rows(100_000);
    let dir = export_support::record(
        tmp.path(),
        "step",
        export_support::STEP_COLUMNS,
        &rows,
        result,
    );
    let data = RunData::load(&dir).unwrap();
    let s = export_plot(&data, "step", &tmp.path().join("long.png"), (1600, 1000)).unwrap();
    assert_eq!(s.points, 100_000);
    // 4 traces over ~1450 pixel columns: at most 4 points per column each.
    assert!(s.drawn_points < 4 * 4 * 1600, "{}", s.drawn_points);
    let again = RunData::load(&dir).unwrap();
    assert_eq!(again.rows(), 100_000);
    assert_eq!(
        again.column("pos_rad").unwrap(),
        data.column("pos_rad").unwrap()
    );
}

#[test]
fn errors_name_what_is_wrong() {
    let tmp = tempfile::tempdir().unwrap();
    let (rows, result) = export_support::step_rows(200);
    let dir = export_support::record(
        tmp.path(),
        "step",
        export_support::STEP_COLUMNS,
        &rows,
        result,
    );
    let data = RunData::load(&dir).unwrap();
    let out = tmp.path().join("x.png");

    let err = export_plot(&data, "bode", &out, (1600, 1000)).unwrap_err();
    assert!(
        matches!(&err, ExportError::UnknownPlotKind { kind, .. } if kind == "bode"),
        "{err}"
    );
    assert!(err.to_string().contains("friction"), "{err}");

    let err = export_plot(&data, "friction", &out, (1600, 1000)).unwrap_err();
    assert!(
        matches!(&err, ExportError::MissingColumn { column, .. } if column == "torque_nm" || column == "velocity_rad_s"),
        "{err}"
    );
    assert!(
        err.to_string().contains("pos_rad"),
        "lists the available columns: {err}"
    );

    let err = export_plot(&data, "step", &out, (5, 5)).unwrap_err();
    assert!(matches!(err, ExportError::BadSize { .. }), "{err}");
    assert!(matches!(
        parse_size("big"),
        Err(ExportError::BadSize { .. })
    ));

    let missing = tmp.path().join("no/such/folder/x.png");
    let err = export_plot(&data, "step", &missing, (1600, 1000)).unwrap_err();
    assert!(matches!(err, ExportError::Io { .. }), "{err}");
    assert!(err.to_string().contains("no/such/folder"), "{err}");
    assert!(!out.exists(), "nothing written on error");
}

#[test]
fn palette_colours_are_distinct() {
    let all = [
        palette::BLUE,
        palette::ORANGE,
        palette::GREEN,
        palette::RED,
        palette::PURPLE,
        palette::GRAY,
        palette::INK,
        palette::NAVY,
        palette::RUST,
    ];
    for (i, a) in all.iter().enumerate() {
        for b in &all[i + 1..] {
            let d = (a.0 as i32 - b.0 as i32).abs()
                + (a.1 as i32 - b.1 as i32).abs()
                + (a.2 as i32 - b.2 as i32).abs();
            assert!(d > 48, "{a:?} vs {b:?}: colour checks would confuse them");
        }
    }
}

/// Every kind at report size, as PNG and SVG, each checked for its size. The
/// files go to EXPORT_DUMP_DIR when it is set (for a look), else to a
/// temporary folder.
#[test]
fn every_kind_exports_at_report_size_in_both_formats() {
    let tmp = tempfile::tempdir().unwrap();
    let out = std::env::var_os("EXPORT_DUMP_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| tmp.path().join("out"));
    std::fs::create_dir_all(&out).unwrap();
    let runs = export_support::all_runs(&tmp.path().join("logs"));
    assert!(!runs.is_empty());
    for (kind, dir) in runs {
        let data = RunData::load(&dir).unwrap();
        for ext in ["png", "svg"] {
            let file = out.join(format!("{kind}.{ext}"));
            export_plot(&data, kind, &file, (1600, 1000)).unwrap();
            if ext == "png" {
                let (w, h, _, _) = png_header(&file);
                assert_eq!((w, h), (1600, 1000), "{}", file.display());
            } else {
                let svg = std::fs::read_to_string(&file).unwrap();
                assert!(
                    svg.contains(r#"width="1600""#) && svg.contains(r#"height="1000""#),
                    "{}: {}",
                    file.display(),
                    &svg[..svg.len().min(200)]
                );
            }
        }
    }
}
