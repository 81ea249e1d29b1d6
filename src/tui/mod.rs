//! The interactive console: six panes (encoders, vision, friction ID, gains,
//! strike, calibrate) over one rig, keyboard only, for a technician on an SSH terminal.
//!
//! Shape: one `tokio::select!` on a current-thread runtime takes terminal
//! events (crossterm's `EventStream`), the workers' updates and the redraw
//! deadline; the keymap turns keys into `Action`s; `App::apply` and
//! `App::ingest` are the only places state changes. The rig lives in the rig
//! worker's OS thread and the camera pipeline in the vision worker's, both
//! behind crossbeam channels (a forwarding thread hands their updates to the
//! loop), so a slow redraw never stalls them; the e-stop key presses the
//! rig's e-stop switch directly, ahead of anything queued. The screen is redrawn at most `redraw_hz` times
//! a second and only when something changed. The terminal is restored on
//! every exit path, a panic included.
//!
//! Layout (no module cycles; arrows point at what a module uses):
//! - `app`: the global arms (quit, e-stop, arm, focus, help, questions);
//!   routes pane actions and reports to the panes and carries out their
//!   effects. `app/ingest` takes the workers' reports, `app/input` text
//!   entry, `app/export` exports, `app/replay` the replay keys and
//!   `app/checklist` the Calibrate pane's steps (which the e-stop cancels;
//!   Vision's `L` and `C` start its latency and drag steps).
//! - `panes/<pane>/`: one folder per pane — its state, its update (actions
//!   in, `effect::Effect`s out) and its view, with their tests. Panes never
//!   use `app` or `state`; views read their own state and a `panes::ViewCtx`.
//! - `feeds/`: what feeds the console from other threads — the rig worker
//!   (`rig`), the friction sweep (`sweep`), the camera (`camera`, reporting
//!   `vision` values), exports, the console run log and session replay.
//! - leaves shared by all: `action`, `effect`, `keymap`, `series`, `theme`,
//!   `widgets` (with `widgets/line_chart`, the Braille charts); `state`
//!   gathers the panes' states; `ui` draws
//!   the frame around the focused pane.

pub mod action;
pub mod app;
pub mod effect;
pub mod feeds;
pub mod keymap;
pub mod panes;
pub mod series;
pub mod state;
pub mod theme;
pub mod ui;
pub mod widgets;

use app::App;
use crossbeam_channel::{select, unbounded, Receiver, Sender};
use crossterm::event::{Event, KeyEventKind};
pub use feeds::camera::VisionFeed;
use feeds::export::Exporter;
use feeds::rig::{Request, RigWorker, TelemetryTap, Update};
use feeds::sweep::SweepFactory;
use panes::gains::Designer;
use state::State;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use theme::Theme;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum TuiError {
    #[error("the console needs a terminal: {0}")]
    Terminal(std::io::Error),
    #[error("cannot start a console thread: {0}")]
    Thread(std::io::Error),
}

/// Everything the console is started with.
pub struct ConsoleConfig {
    pub state: State,
    pub theme: Theme,
    pub rig: Box<dyn crate::rig::Rig>,
    pub sweep_factory: SweepFactory,
    pub designer: Designer,
    pub exporter: Exporter,
    pub export_dir: PathBuf,
    pub vision: Option<Box<dyn VisionFeed>>,
    pub taps: Vec<Box<dyn TelemetryTap>>,
    /// The most redraws per second.
    pub redraw_hz: f64,
    /// Set when `rig` plays a recorded session back: the keys' handle on it.
    pub replay: Option<feeds::replay::ReplayControl>,
    /// Builds strikes on this rig (a rig with a strike camera).
    pub strikes: Option<feeds::strike::StrikeFactory>,
    /// Runs the Calibrate pane's checklist steps on this rig.
    pub steps: Option<feeds::steps::StepRunner>,
}

/// Restore the terminal: leave raw mode and the alternate screen, show the
/// cursor. Safe to call more than once.
pub fn restore_terminal() {
    use crossterm::{cursor, execute, terminal};
    let _ = terminal::disable_raw_mode();
    let _ = execute!(
        std::io::stdout(),
        terminal::LeaveAlternateScreen,
        cursor::Show
    );
}

/// Restores the terminal when dropped (error returns) and from the panic hook.
struct TerminalGuard;

impl TerminalGuard {
    fn enter() -> Result<Self, TuiError> {
        use crossterm::{cursor, execute, terminal};
        terminal::enable_raw_mode().map_err(TuiError::Terminal)?;
        let guard = TerminalGuard;
        execute!(
            std::io::stdout(),
            terminal::EnterAlternateScreen,
            cursor::Hide
        )
        .map_err(TuiError::Terminal)?;
        // A panic on the drawing thread ends the console: put the terminal
        // back before the message is printed. A worker's panic leaves the
        // console running (it reports the worker gone), so the terminal stays.
        let ui_thread = std::thread::current().id();
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if std::thread::current().id() == ui_thread {
                restore_terminal();
            }
            previous(info);
        }));
        Ok(guard)
    }
}

impl Drop for TerminalGuard {
    fn drop(&mut self) {
        restore_terminal();
    }
}

/// Forward the workers' updates (a crossbeam channel: the rig worker, the
/// vision thread and export jobs send on it from their own OS threads) to
/// the event loop's tokio channel, until every sender is gone, the loop's
/// receiver is dropped, or `stop` disconnects.
fn spawn_forwarder(
    updates: Receiver<Update>,
    out: tokio::sync::mpsc::UnboundedSender<Update>,
    stop: Receiver<()>,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name("updates".into())
        .spawn(move || loop {
            select! {
                recv(updates) -> u => match u {
                    Ok(u) => {
                        if out.send(u).is_err() {
                            return;
                        }
                    }
                    Err(_) => return,
                },
                recv(stop) -> _ => return,
            }
        })
}

/// Run the console until the operator quits.
pub fn run(cfg: ConsoleConfig) -> Result<(), TuiError> {
    let ConsoleConfig {
        state,
        theme,
        rig,
        sweep_factory,
        designer,
        exporter,
        export_dir,
        vision,
        taps,
        redraw_hz,
        replay,
        strikes,
        steps,
    } = cfg;
    let (req_tx, req_rx) = unbounded::<Request>();
    let (up_tx, up_rx) = unbounded::<Update>();
    let mut worker = RigWorker::new(rig, up_tx.clone(), sweep_factory);
    for t in taps {
        worker.tap(t);
    }
    if let Some(c) = &replay {
        worker.replay(c.clone());
    }
    if let Some(f) = strikes {
        worker.strikes(f);
    }
    let worker_estop = worker.estop_switch();
    let worker_handle = worker.spawn(req_rx).map_err(TuiError::Thread)?;
    let stop = Arc::new(AtomicBool::new(false));
    let vision_handle = match vision {
        Some(v) => {
            let (tx, st) = (up_tx.clone(), stop.clone());
            Some(
                std::thread::Builder::new()
                    .name("vision".into())
                    .spawn(move || {
                        let _farewell = VisionFarewell(tx.clone());
                        v.run(tx, st)
                    })
                    .map_err(TuiError::Thread)?,
            )
        }
        None => None,
    };
    let mut app = App::new(state, req_tx.clone(), up_tx, designer, exporter, export_dir);
    if let Some(c) = replay {
        app = app.with_replay(c);
    }
    let estop = worker_estop;
    let app = app.with_estop(estop).with_steps(steps);
    let result = {
        let (stop_tx, stop_rx) = unbounded::<()>();
        let (fwd_tx, fwd_rx) = tokio::sync::mpsc::unbounded_channel::<Update>();
        match spawn_forwarder(up_rx, fwd_tx, stop_rx).map_err(TuiError::Thread) {
            Ok(forwarder) => {
                let mut app = app;
                let r = match TerminalGuard::enter() {
                    Ok(_guard) => event_loop(&mut app, &theme, fwd_rx, redraw_hz),
                    Err(e) => Err(e),
                };
                drop(stop_tx);
                let _ = forwarder.join();
                r
            }
            Err(e) => Err(e),
        }
    };
    stop.store(true, Ordering::Relaxed);
    let _ = req_tx.send(Request::Shutdown);
    let _ = worker_handle.join();
    if let Some(h) = vision_handle {
        let _ = h.join();
    }
    result
}

/// The event loop on a current-thread tokio runtime: terminal events
/// (crossterm's `EventStream`), the workers' updates and the redraw and
/// heartbeat deadlines in one `select!`. Keys come first (`biased`), so the
/// e-stop key is taken before any queued update or redraw, and `App` presses
/// the rig's e-stop switch directly.
fn event_loop(
    app: &mut App,
    theme: &Theme,
    updates: tokio::sync::mpsc::UnboundedReceiver<Update>,
    redraw_hz: f64,
) -> Result<(), TuiError> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .build()
        .map_err(TuiError::Thread)?;
    runtime.block_on(event_loop_async(app, theme, updates, redraw_hz))
}

/// One terminal event: keys to the keymap, a resize to the terminal.
fn on_event(
    app: &mut App,
    terminal: &mut ratatui::Terminal<ratatui::backend::CrosstermBackend<std::io::Stdout>>,
    ev: Event,
) -> Result<(), TuiError> {
    match ev {
        Event::Key(k) if k.kind != KeyEventKind::Release => app.handle_key(&k),
        Event::Resize(_, _) => {
            terminal.autoresize().map_err(TuiError::Terminal)?;
            app.dirty = true;
        }
        _ => {}
    }
    Ok(())
}

async fn event_loop_async(
    app: &mut App,
    theme: &Theme,
    mut updates: tokio::sync::mpsc::UnboundedReceiver<Update>,
    redraw_hz: f64,
) -> Result<(), TuiError> {
    use futures_util::StreamExt;
    let backend = ratatui::backend::CrosstermBackend::new(std::io::stdout());
    let mut terminal = ratatui::Terminal::new(backend).map_err(TuiError::Terminal)?;
    terminal.clear().map_err(TuiError::Terminal)?;
    let mut events = crossterm::event::EventStream::new();
    let frame = Duration::from_secs_f64(1.0 / redraw_hz.clamp(1.0, 60.0));
    let mut next_draw = Instant::now();
    let mut stopping_since: Option<Instant> = None;
    let mut updates_open = true;
    loop {
        if app.dirty && Instant::now() >= next_draw {
            terminal
                .draw(|f| ui::draw(f, &app.state, theme, &app.keymap))
                .map_err(TuiError::Terminal)?;
            app.dirty = false;
            next_draw = Instant::now() + frame;
        }
        if app.state.quit {
            return Ok(());
        }
        // A signal: stop the rig, let its last telemetry reach the run log
        // (about 150 ms), then quit; the terminal is restored on the way out.
        if let Some(sig) = crate::signals::pending() {
            match stopping_since {
                None => {
                    app.on_signal(sig);
                    stopping_since = Some(Instant::now());
                }
                Some(t) if t.elapsed() >= Duration::from_millis(150) => return Ok(()),
                Some(_) => {}
            }
        }
        app.heartbeat(Instant::now());
        app.watch_profile(Instant::now());
        let wake = if app.dirty {
            next_draw
        } else {
            // Wake often enough to keep the rig's watchdog fed (1 s) and to
            // notice a signal.
            Instant::now() + Duration::from_millis(if stopping_since.is_some() { 20 } else { 200 })
        };
        tokio::select! {
            biased;
            ev = events.next() => match ev {
                Some(Ok(ev)) => on_event(app, &mut terminal, ev)?,
                // The terminal's input is gone: nothing can drive the console.
                Some(Err(_)) | None => return Ok(()),
            },
            u = updates.recv(), if updates_open => match u {
                Some(u) => app.ingest(u),
                None => updates_open = false,
            },
            _ = tokio::time::sleep_until(wake.into()) => {}
        }
        // Take whatever else is waiting before drawing: keys first.
        while let Some(ev) = ready(&mut events).await {
            match ev {
                Ok(ev) => on_event(app, &mut terminal, ev)?,
                Err(_) => return Ok(()),
            }
        }
        while let Ok(u) = updates.try_recv() {
            app.ingest(u);
        }
    }
}

/// The next terminal event if one is already waiting (never blocks; the
/// stream keeps the loop's waker for the next one).
async fn ready(events: &mut crossterm::event::EventStream) -> Option<std::io::Result<Event>> {
    use futures_util::StreamExt;
    std::future::poll_fn(|cx| match events.poll_next_unpin(cx) {
        std::task::Poll::Ready(ev) => std::task::Poll::Ready(ev),
        std::task::Poll::Pending => std::task::Poll::Ready(None),
    })
    .await
}

/// Tells the Vision pane when the vision thread dies of a panic.
struct VisionFarewell(Sender<Update>);

impl Drop for VisionFarewell {
    fn drop(&mut self) {
        if std::thread::panicking() {
            let _ = self
                .0
                .send(Update::Vision(feeds::vision::VisionUpdate::Error(
                    "the vision pipeline stopped on an internal error".into(),
                )));
        }
    }
}
