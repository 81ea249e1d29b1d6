//! Issue #27: nothing on any pane is cut at 80×24, 120×40 or 200×60. Every
//! pane, live and in a replay, with the `?` help over it, is drawn on the
//! TestBackend at those sizes and read for text that runs into a box's right
//! border or the screen's edge (a line cut mid-word), and for the last line
//! of each panel that must be shown (a panel whose content does not fit must
//! say so and scroll instead of losing its end).

use super::console::{feed_vision, Harness};
use super::replay::Replayer;
use ballstriker::tui::action::{Action, PaneId};
use ballstriker::tui::app::App;
use ballstriker::tui::feeds::export::{ExportFailure, ExportJob, Exporter};
use ballstriker::tui::theme::Theme;
use ballstriker::tui::ui;
use crossterm::event::KeyCode;
use ratatui::backend::TestBackend;
use ratatui::Terminal;
use std::sync::{Arc, Mutex};

/// The sizes the issue names.
const SIZES: [(u16, u16); 3] = [(80, 24), (120, 40), (200, 60)];

/// The screen as its cells' symbols, a row each.
fn cells(app: &App, w: u16, h: u16) -> Vec<Vec<String>> {
    let theme = Theme::builtin("dark").unwrap();
    let mut term = Terminal::new(TestBackend::new(w, h)).unwrap();
    term.draw(|f| ui::draw(f, &app.state, &theme, &app.keymap))
        .unwrap();
    let buf = term.backend().buffer();
    (0..h)
        .map(|y| (0..w).map(|x| buf[(x, y)].symbol().to_string()).collect())
        .collect()
}

fn is_word(sym: &str) -> bool {
    let mut c = sym.chars();
    match (c.next(), c.next()) {
        (Some(ch), None) => ch.is_alphanumeric(),
        _ => false,
    }
}

/// Is the `│` at (x, y) the right side of a titled panel: its column runs
/// up to a `┐` whose top border carries a title? (A chart's legend is a
/// box without a title sized to its labels, and its axis a line with no
/// corner.)
fn right_border(g: &[Vec<String>], x: usize, y: usize) -> bool {
    if g[y][x] != "│" {
        return false;
    }
    for row in g[..y].iter().rev() {
        match row[x].as_str() {
            "│" | "┤" => continue,
            "┐" => {
                let titled = row[..x]
                    .iter()
                    .rev()
                    .take_while(|c| c.as_str() != "┌")
                    .any(|c| is_word(c));
                return titled;
            }
            _ => return false,
        }
    }
    false
}

/// The rows where two letters or digits run into a box's right border or
/// the screen's right edge: a line cut there (text that fits leaves room,
/// text that wraps breaks between words).
pub(super) fn cut_rows(g: &[Vec<String>]) -> Vec<String> {
    let mut out = Vec::new();
    for (y, row) in g.iter().enumerate() {
        let w = row.len();
        let cut = (2..=w).any(|x| {
            let edge = x == w || right_border(g, x, y);
            edge && is_word(&row[x - 1]) && is_word(&row[x - 2])
        });
        if cut {
            out.push(format!("row {y}: {}", row.concat()));
        }
    }
    out
}

fn text(g: &[Vec<String>]) -> String {
    g.iter().map(|r| r.concat() + "\n").collect()
}

/// The `?` overlay's box (its borders included), or the whole screen
/// without one: the panes under it are cut by it, as they should be.
fn help_box(g: &[Vec<String>]) -> Vec<Vec<String>> {
    for (y, row) in g.iter().enumerate() {
        let line = row.concat();
        let Some(at) = line.find("┌help") else {
            continue;
        };
        let x0 = line[..at].chars().count();
        let Some(x1) = (x0 + 1..row.len()).find(|&x| row[x] == "┐") else {
            break;
        };
        let y1 = (y + 1..g.len())
            .find(|&yy| g[yy][x0] == "└")
            .unwrap_or(g.len() - 1);
        return g[y..=y1].iter().map(|r| r[x0..=x1].to_vec()).collect();
    }
    g.to_vec()
}

/// What one screen got wrong at each size: its cut rows, and the needles
/// it lacks (each needle a list of alternatives, one of which must show).
fn faults(app: &App, label: &str, needles: &[&[&str]]) -> Vec<String> {
    let mut out = Vec::new();
    for (w, h) in SIZES {
        let g = cells(app, w, h);
        let screen = text(&g);
        let cuts = if app.state.help {
            cut_rows(&help_box(&g))
        } else {
            cut_rows(&g)
        };
        let missing: Vec<_> = needles
            .iter()
            .filter(|alts| !alts.iter().any(|n| screen.contains(n)))
            .collect();
        if !cuts.is_empty() || !missing.is_empty() {
            out.push(format!(
                "{label} at {w}x{h}: cut {cuts:#?}, missing {missing:?}\n{screen}"
            ));
        }
    }
    out
}

/// The last lines each pane's panels must show whatever the size, or the
/// hint of the key that shows them; and the status bar's end.
fn needles(pane: PaneId, replay: bool) -> Vec<&'static [&'static str]> {
    let mut out: Vec<&'static [&'static str]> =
        vec![if replay { &["REPLAY"] } else { &["E-STOP"] }];
    match pane {
        PaneId::Gains => out.extend::<[&'static [&'static str]; 3]>([
            &["running now:", "v shows the design panel"],
            &["undo steps:", "v shows the design panel"],
            &["measurement σ"],
        ]),
        PaneId::Strike => out.push(&["strike cameras"]),
        PaneId::Friction => out.push(&["sweep"]),
        PaneId::Calibrate => out.push(&["test strikes"]),
        _ => {}
    }
    out
}

/// The Gains design panel in place of the table (`v`), where the terminal
/// is too small for both: all of it, or what is not shown said.
const DESIGN_SHOWN: [&[&str]; 2] = [
    &["running now:"],
    &["undo steps:", "more line(s): a taller terminal shows them"],
];

fn every_pane(app: &mut App, replay: bool) -> Vec<String> {
    let mode = if replay { "replay" } else { "live" };
    let mut out = Vec::new();
    for pane in PaneId::ALL {
        app.apply(Action::FocusPane(pane));
        app.state.help = false;
        out.extend(faults(
            app,
            &format!("{mode} {pane:?}"),
            &needles(pane, replay),
        ));
        app.state.help = true;
        out.extend(faults(app, &format!("{mode} {pane:?} with ?"), &[]));
        app.state.help = false;
    }
    app.apply(Action::FocusPane(PaneId::Gains));
    // `v`, live and in a replay (it drives nothing).
    app.handle_key(&crossterm::event::KeyEvent::new(
        KeyCode::Char('v'),
        crossterm::event::KeyModifiers::NONE,
    ));
    assert!(app.state.gains.design_view, "{mode}: v");
    out.extend(faults(app, &format!("{mode} Gains, v"), &DESIGN_SHOWN));
    app.apply(Action::ToggleDiff);
    out.extend(faults(
        app,
        &format!("{mode} Gains, v and d"),
        &DESIGN_SHOWN,
    ));
    app.apply(Action::ToggleDiff);
    app.apply(Action::ToggleDesign);
    // Calibrate with a step running and a result waiting: the progress and
    // the result, old beside new, show at every size.
    {
        use ballstriker::checklist::Step;
        use ballstriker::tui::feeds::steps::StepResult;
        use ballstriker::tui::panes::calibrate::{Pending, Running};
        app.apply(Action::FocusPane(PaneId::Calibrate));
        let c = &mut app.state.calibrate;
        c.selected = 4;
        c.running = Some(Running {
            step: Step::Latency,
            fraction: 0.4,
            elapsed_s: 12.0,
        });
        c.pending = Some(Pending {
            step: Step::Drag,
            result: StepResult::new(
                "drag coefficient 0.4812 and height scale 1.0123 from 10 of 10 launches",
            )
            .value("ball.drag_coefficient", 0.4812)
            .ci("ball.drag_coefficient", [0.4701, 0.4923])
            .value("camera.distance_m", 3.4577),
            saved: vec![
                ("ball.drag_coefficient".into(), Some(0.47)),
                ("camera.distance_m".into(), Some(3.5)),
            ],
        });
        out.extend(faults(
            app,
            &format!("{mode} Calibrate, running and a result"),
            &[&["about 18 s left"], &["+0.0112"], &["s saves it"]],
        ));
        app.state.calibrate.running = None;
        app.state.calibrate.pending = None;
    }
    out
}

/// The detector itself: a line cut at a border or the edge is found, a
/// line that ends with room to spare is not, nor a chart's axis labels.
#[test]
fn the_cut_detector_finds_a_cut_line_and_nothing_else() {
    let rows = |s: &[&str]| -> Vec<Vec<String>> {
        s.iter()
            .map(|r| r.chars().map(|c| c.to_string()).collect())
            .collect()
    };
    let g = rows(&[
        "┌box────┐┌────┐",
        "│fits   ││lgnd│",
        "│cut her││    │",
        "│0.5│⠒⠒ │└────┘",
        "└───────┘      ",
        "message cu",
        "ends here ",
    ]);
    let cuts = cut_rows(&g);
    assert_eq!(cuts.len(), 2, "{cuts:?}");
    assert!(cuts[0].starts_with("row 2"), "{cuts:?}");
    assert!(cuts[1].starts_with("row 5"), "{cuts:?}");
}

/// Every pane, live, with its panels full (a sweep done, the camera's
/// track and fit, a launch test, the time cursor with marks and window
/// statistics on a paused chart), and with `?` over it: nothing cut at
/// 80×24, 120×40 or 200×60.
#[test]
fn nothing_is_cut_on_any_live_pane_at_the_issues_sizes() {
    let mut h = Harness::new();
    h.arm();
    h.keys("3r");
    h.pump_n(8);
    feed_vision(&mut h);
    h.app.apply(Action::FocusPane(PaneId::Strike));
    h.keys("l");
    h.pump();
    h.keys("1t");
    h.pump_n(30);
    h.keys("p");
    for _ in 0..5 {
        h.press(KeyCode::Left);
    }
    h.keys("b");
    for _ in 0..20 {
        h.press(KeyCode::Left);
    }
    h.keys("aw");
    let faults_all = every_pane(&mut h.app, false);
    assert!(faults_all.is_empty(), "{}", faults_all.join("\n"));
}

/// Every pane in a replay (the recording's refusal, trip and launch on
/// them), with `?` over it: nothing cut at 80×24, 120×40 or 200×60.
#[test]
fn nothing_is_cut_on_any_replayed_pane_at_the_issues_sizes() {
    let mut r = Replayer::new();
    r.pump_n(40);
    r.keys("P");
    r.press(KeyCode::Left);
    r.keys("b");
    for _ in 0..20 {
        r.press(KeyCode::Left);
    }
    r.keys("aw");
    let faults_all = every_pane(&mut r.app, true);
    assert!(faults_all.is_empty(), "{}", faults_all.join("\n"));
}

/// A console whose exports are recorded (and written as a stub file).
fn recording(jobs: &Arc<Mutex<Vec<ExportJob>>>) -> Exporter {
    let jobs = jobs.clone();
    Arc::new(move |job: &ExportJob| {
        jobs.lock().unwrap().push(job.clone());
        std::fs::write(&job.path, b"png").map_err(|e| ExportFailure::Render(e.to_string()))?;
        Ok(job.path.clone())
    })
}

/// A console the test drives: its app, and a step of its rig worker.
trait Console {
    fn app(&mut self) -> &mut App;
    fn step(&mut self);
}

impl Console for Harness {
    fn app(&mut self) -> &mut App {
        &mut self.app
    }
    fn step(&mut self) {
        self.pump();
    }
}

impl Console for Replayer {
    fn app(&mut self) -> &mut App {
        &mut self.app
    }
    fn step(&mut self) {
        self.pump();
    }
}

/// Marks A and B on Encoders (the cursor back 3 samples from the newest,
/// then 25 more), the A–B statistics shown; `e` exports. At 80×24 and
/// 200×60 the screen shows the cursor's reading, A, B, Δt and the A–B
/// statistics uncut; the export is of exactly A–B, and the message saying
/// where it went is not cut either.
fn cursor_marks_and_export(c: &mut dyn Console, jobs: &Arc<Mutex<Vec<ExportJob>>>, label: &str) {
    use crossterm::event::{KeyEvent, KeyModifiers};
    let press = |c: &mut dyn Console, code: KeyCode| {
        c.app().handle_key(&KeyEvent::new(code, KeyModifiers::NONE));
    };
    c.app().apply(Action::FocusPane(PaneId::Encoders));
    for _ in 0..3 {
        press(c, KeyCode::Left);
    }
    press(c, KeyCode::Char('b'));
    for _ in 0..25 {
        press(c, KeyCode::Left);
    }
    press(c, KeyCode::Char('a'));
    let cur = c.app().state.encoders.cursor.expect("a cursor");
    let (a, b) = (cur.a_s.unwrap(), cur.b_s.unwrap());
    assert!((b - a - 0.25).abs() < 1e-6, "{label}: {cur:?}");
    if !c.app().state.encoders.stats_shown {
        press(c, KeyCode::Char('w'));
    }
    let check = |app: &App, needles: &[&str]| {
        for (w, h) in [(80, 24), (200, 60)] {
            let g = cells(app, w, h);
            let screen = text(&g);
            for needle in needles {
                assert!(
                    screen.contains(needle),
                    "{label} {w}x{h}: {needle}\n{screen}"
                );
            }
            let cuts = cut_rows(&g);
            assert!(cuts.is_empty(), "{label} {w}x{h}: {cuts:#?}\n{screen}");
        }
    };
    check(
        c.app(),
        &["cursor ", "A ", "B ", "Δt 0.250 s", "stats A–B", "p-p"],
    );
    let before = jobs.lock().unwrap().len();
    press(c, KeyCode::Char('e'));
    // The export runs on a thread of its own: its answer comes back
    // through the console's updates.
    for _ in 0..500 {
        if c.app().state.exports_pending == 0 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
        c.step();
    }
    assert_eq!(
        c.app().state.exports_pending,
        0,
        "{label}: the export never ended"
    );
    let job = jobs.lock().unwrap()[before].clone();
    let (t, _) = c.app().state.encoders.series.columns(a, b);
    assert_eq!(job.columns[0].1, t, "{label}: exactly the rows from A to B");
    let name = job.path.file_name().unwrap().to_string_lossy().to_string();
    check(c.app(), &["exported ", &name]);
}

/// Issue #27: the cursor, the A/B marks and `e` at 80×24 and 200×60, live
/// (paused) and in a replay, on the TestBackend.
#[test]
fn cursor_marks_and_export_work_at_80x24_and_200x60_live_and_in_replay() {
    let jobs = Arc::new(Mutex::new(Vec::new()));
    let mut h = Harness::with(super::console::fake_factory(3), Some(recording(&jobs)));
    h.arm();
    h.pump_n(20);
    h.keys("t");
    h.pump_n(30);
    h.keys("p");
    cursor_marks_and_export(&mut h, &jobs, "live");

    let jobs = Arc::new(Mutex::new(Vec::new()));
    let mut r = Replayer::with_exporter(recording(&jobs));
    r.pump_n(30);
    r.keys("P");
    cursor_marks_and_export(&mut r, &jobs, "replay");
}
