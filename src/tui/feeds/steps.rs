//! The Calibrate pane's steps, run for the console: a step that drives the
//! rig runs on the rig worker's thread with the console's own rig lent to
//! it (`RigJob`, the worker's `JobRig`), so the charts, the run log and the
//! e-stop keep working while it runs; a step that only reads the camera or
//! the host runs on a thread of its own. What each step does is the
//! binary's `StepRunner` (the same library calls, or the same CLI command,
//! as `calibrate all`); this module only carries the jobs and their
//! reports (`StepUpdate`) back to the console.

use crate::checklist::Step;
use crate::profile::Profile;
use crate::rig::Rig;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Why a step job has no result.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibError {
    /// The step itself failed (its message).
    #[error("{0}")]
    Failed(String),
    /// The e-stop (or `Esc`) stopped it.
    #[error("cancelled by e-stop")]
    Cancelled,
    /// It panicked.
    #[error("the calibration stopped on an internal error")]
    Internal,
}

/// Stops a running step job (the e-stop, `Esc`).
#[derive(Debug, Clone, Default)]
pub struct CalibCancel(Arc<AtomicBool>);

impl CalibCancel {
    pub fn cancel(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

/// What a finished step measured.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepResult {
    /// Its values: profile keys (saved when accepted) or named figures.
    pub values: Vec<(String, f64)>,
    /// Each value's 95 % interval, where it has one.
    pub ci95: BTreeMap<String, [f64; 2]>,
    /// One line on what it did and saw.
    pub summary: String,
    /// The run folders it wrote, where it has them.
    pub run_logs: Vec<String>,
    /// What else it wrote (the background's folder), kept in its record.
    pub files: Vec<String>,
}

impl StepResult {
    pub fn new(summary: impl Into<String>) -> Self {
        Self {
            summary: summary.into(),
            ..Self::default()
        }
    }

    pub fn value(mut self, key: &str, v: f64) -> Self {
        self.values.push((key.to_string(), v));
        self
    }

    pub fn ci(mut self, key: &str, ci: [f64; 2]) -> Self {
        self.ci95.insert(key.to_string(), ci);
        self
    }
}

/// What a step job reports.
#[derive(Debug, Clone, PartialEq)]
pub enum StepUpdate {
    /// `fraction` of the step done after `elapsed_s` of wall time.
    Progress {
        step: Step,
        fraction: f64,
        elapsed_s: f64,
    },
    /// Its result, or why there is none.
    Finished(Step, Result<StepResult, CalibError>),
    /// The calibration report was written (its `report.md`), or why not.
    Report(Result<String, String>),
    /// The saved background against the camera's view (none: nothing to
    /// compare).
    View(Option<crate::checklist::BackgroundView>),
}

/// Where a step runs on this console's rig.
#[derive(Debug, Clone, PartialEq)]
pub enum Place {
    /// On the rig (it arms it and moves it): asks first.
    Rig,
    /// On the host alone (the camera, the host's timing).
    Host,
    /// Not here, and why.
    Unavailable(String),
}

/// A step's work: the step, the profile as the console has it, the lent
/// rig (for a `Place::Rig` step), progress in 0..=1, and whether to stop.
pub type StepFn = dyn Fn(
        Step,
        &Profile,
        Option<&mut dyn Rig>,
        &mut dyn FnMut(f64),
        &dyn Fn() -> bool,
    ) -> Result<StepResult, String>
    + Send
    + Sync;

/// Writes the calibration report into a folder: its `report.md`.
pub type ReportFn = dyn Fn(&Path) -> Result<String, String> + Send + Sync;

/// Compares the saved background with the camera's view now (none: no
/// background saved to compare).
pub type ViewFn = dyn Fn() -> Option<crate::checklist::BackgroundView> + Send + Sync;

/// How this console runs the checklist's steps (the binary builds it).
#[derive(Clone)]
pub struct StepRunner {
    /// The rig's name, for the records (`sim`, `serial:/dev/ttyUSB0`).
    pub rig_name: String,
    place: Arc<dyn Fn(Step) -> Place + Send + Sync>,
    run: Arc<StepFn>,
    report: Arc<ReportFn>,
    /// The console's camera, when it has one to compare the background with.
    view: Option<Arc<ViewFn>>,
}

impl std::fmt::Debug for StepRunner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StepRunner")
            .field("rig_name", &self.rig_name)
            .finish_non_exhaustive()
    }
}

impl StepRunner {
    pub fn new(
        rig_name: impl Into<String>,
        place: impl Fn(Step) -> Place + Send + Sync + 'static,
        run: impl Fn(
                Step,
                &Profile,
                Option<&mut dyn Rig>,
                &mut dyn FnMut(f64),
                &dyn Fn() -> bool,
            ) -> Result<StepResult, String>
            + Send
            + Sync
            + 'static,
        report: impl Fn(&Path) -> Result<String, String> + Send + Sync + 'static,
    ) -> Self {
        Self {
            rig_name: rig_name.into(),
            place: Arc::new(place),
            run: Arc::new(run),
            report: Arc::new(report),
            view: None,
        }
    }

    /// Compare the saved background with the camera's view through `view`.
    pub fn with_view(
        mut self,
        view: impl Fn() -> Option<crate::checklist::BackgroundView> + Send + Sync + 'static,
    ) -> Self {
        self.view = Some(Arc::new(view));
        self
    }

    /// Whether this console has a camera to compare the background with.
    pub fn has_view(&self) -> bool {
        self.view.is_some()
    }

    /// Compare the saved background with the camera's view on a thread of
    /// its own, reporting on `tx`; nothing when there is no camera.
    pub fn spawn_view(&self, tx: crossbeam_channel::Sender<super::rig::Update>) -> bool {
        let Some(f) = self.view.clone() else {
            return false;
        };
        std::thread::Builder::new()
            .name("calibration-view".into())
            .spawn(move || {
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f()))
                    .unwrap_or_else(|_| {
                        Some(crate::checklist::BackgroundView::NoCamera(
                            "the comparison stopped on an internal error".into(),
                        ))
                    });
                let _ = tx.send(super::rig::Update::Step(StepUpdate::View(r)));
            })
            .is_ok()
    }

    pub fn place(&self, step: Step) -> Place {
        (self.place)(step)
    }

    /// Run `step` here (blocking), reporting on `tx`: progress as it goes,
    /// then the result. `cancel` (the e-stop) ends it as cancelled.
    pub fn run_blocking(
        &self,
        step: Step,
        profile: &Profile,
        rig: Option<&mut dyn Rig>,
        tx: &crossbeam_channel::Sender<super::rig::Update>,
        cancel: &CalibCancel,
    ) {
        use super::rig::Update;
        let t0 = Instant::now();
        let report = |u: StepUpdate| {
            let _ = tx.send(Update::Step(u));
        };
        report(StepUpdate::Progress {
            step,
            fraction: 0.0,
            elapsed_s: 0.0,
        });
        let mut last = Instant::now();
        let mut progress = |fraction: f64| {
            // At most ten reports a second.
            if last.elapsed().as_secs_f64() >= 0.1 || fraction >= 1.0 {
                last = Instant::now();
                report(StepUpdate::Progress {
                    step,
                    fraction: fraction.clamp(0.0, 1.0),
                    elapsed_s: t0.elapsed().as_secs_f64(),
                });
            }
        };
        let stop = || cancel.is_cancelled();
        let result = if cancel.is_cancelled() {
            Err(CalibError::Cancelled)
        } else {
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                (self.run)(step, profile, rig, &mut progress, &stop)
            }))
            .map_or(Err(CalibError::Internal), |r| r.map_err(CalibError::Failed))
        };
        let result = if cancel.is_cancelled() {
            Err(CalibError::Cancelled)
        } else {
            result
        };
        report(StepUpdate::Finished(step, result));
    }

    /// Write the report into `dir` on a thread of its own, reporting on `tx`.
    pub fn spawn_report(
        &self,
        dir: PathBuf,
        tx: crossbeam_channel::Sender<super::rig::Update>,
    ) -> std::io::Result<()> {
        let f = self.report.clone();
        std::thread::Builder::new()
            .name("calibration-report".into())
            .spawn(move || {
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(&dir)))
                    .unwrap_or_else(|_| Err("the report stopped on an internal error".into()));
                let _ = tx.send(super::rig::Update::Step(StepUpdate::Report(r)));
            })
            .map(|_| ())
    }

    /// Run a host step on a thread of its own.
    pub fn spawn_host(
        &self,
        step: Step,
        profile: Profile,
        tx: crossbeam_channel::Sender<super::rig::Update>,
        cancel: CalibCancel,
    ) -> std::io::Result<()> {
        let me = self.clone();
        std::thread::Builder::new()
            .name("calibration-step".into())
            .spawn(move || me.run_blocking(step, &profile, None, &tx, &cancel))
            .map(|_| ())
    }

    /// A rig step as a job for the rig worker, which lends it the rig.
    pub fn rig_job(
        &self,
        step: Step,
        profile: Profile,
        tx: crossbeam_channel::Sender<super::rig::Update>,
        cancel: CalibCancel,
    ) -> RigJob {
        let me = self.clone();
        let c = cancel.clone();
        RigJob::new(cancel, move |rig: Result<&mut dyn Rig, String>| match rig {
            Ok(rig) => me.run_blocking(step, &profile, Some(rig), &tx, &c),
            Err(why) => {
                let _ = tx.send(super::rig::Update::Step(StepUpdate::Finished(
                    step,
                    Err(CalibError::Failed(why)),
                )));
            }
        })
    }
}

type JobFn = Box<dyn FnOnce(Result<&mut dyn Rig, String>) + Send>;

/// Work the rig worker runs on its thread with its rig lent to it (or, when
/// it cannot lend it, with why not). Cancelled, the lent rig refuses every
/// command but the stopping ones.
#[derive(Clone)]
pub struct RigJob {
    run: Arc<Mutex<Option<JobFn>>>,
    pub cancel: CalibCancel,
}

impl RigJob {
    pub fn new(
        cancel: CalibCancel,
        run: impl FnOnce(Result<&mut dyn Rig, String>) + Send + 'static,
    ) -> Self {
        Self {
            run: Arc::new(Mutex::new(Some(Box::new(run)))),
            cancel,
        }
    }

    /// The work, once.
    pub fn take(&self) -> Option<JobFn> {
        self.run.lock().ok().and_then(|mut g| g.take())
    }
}

impl std::fmt::Debug for RigJob {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("RigJob")
    }
}

impl PartialEq for RigJob {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.run, &other.run)
    }
}
