//! The Vision pane's launch calibrations (camera latency, drag) on a job
//! thread: the library's `sim::launch_calib` run against the rig's
//! launches, reporting each launch and then the result as `Update`s. The
//! e-stop cancels a running job: it stops after the launch in hand.

use crate::profile::Profile;
use crate::sim::launch_calib::{
    self, LaunchCalibError, LaunchCalibKind, LaunchCalibration, LaunchSource,
};
use crate::sim::world::World;
use crate::vision::{Progress, VisionError};
use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Launches per console calibration.
pub const CONSOLE_LAUNCHES: u32 = 10;

/// What a calibration job reports.
#[derive(Debug, Clone, PartialEq)]
pub enum CalibUpdate {
    /// `done` of `of` launches tracked.
    Progress {
        kind: LaunchCalibKind,
        done: u32,
        of: u32,
    },
    /// The result, or why there is none.
    Finished(LaunchCalibKind, Result<LaunchCalibration, CalibError>),
}

/// Why a calibration job has no result.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibError {
    /// The calibration itself failed (the library's message).
    #[error("{0}")]
    Failed(String),
    /// The e-stop stopped it.
    #[error("cancelled by e-stop")]
    Cancelled,
    /// It panicked.
    #[error("the calibration stopped on an internal error")]
    Internal,
}

type RunFn = dyn Fn(LaunchCalibKind, &Profile, Progress<'_>) -> Result<LaunchCalibration, CalibError>
    + Send
    + Sync;

/// Where a calibration job reports its progress and result (the console's
/// update channel implements it where its `Update` is defined).
pub trait CalibSink {
    fn report(&self, update: CalibUpdate);
}

/// Stops a running calibration job after the launch it is on.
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

/// A started job: its cancel switch and its thread.
#[derive(Debug)]
pub struct CalibHandle {
    pub cancel: CalibCancel,
    pub thread: std::thread::JoinHandle<()>,
}

/// Runs calibrations on the console's rig.
#[derive(Clone)]
pub struct Calibrator {
    /// Launches per run.
    pub launches: u32,
    run: Arc<RunFn>,
}

impl std::fmt::Debug for Calibrator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Calibrator")
            .field("launches", &self.launches)
            .finish_non_exhaustive()
    }
}

impl Calibrator {
    /// A calibrator from a run function (tests give their own).
    pub fn new(
        launches: u32,
        run: impl Fn(LaunchCalibKind, &Profile, Progress<'_>) -> Result<LaunchCalibration, CalibError>
            + Send
            + Sync
            + 'static,
    ) -> Self {
        Self {
            launches,
            run: Arc::new(run),
        }
    }

    /// The simulated rig's: launches of its `world` from `seed`, the same
    /// runs as `ballstriker [--seed N] calibrate latency|drag --launches N`.
    pub fn simulated(world: Arc<World>, seed: u64, launches: u32) -> Self {
        Self::new(launches, move |kind, p, progress| {
            let src = LaunchSource {
                world: world.clone(),
                seed,
                launches,
            };
            launch_calib::calibrate(kind, p, &src, progress).map_err(|e| match e {
                LaunchCalibError::Vision(VisionError::Stopped { .. }) => CalibError::Cancelled,
                e => CalibError::Failed(e.to_string()),
            })
        })
    }

    /// Run one calibration here (blocking), reporting on `tx`; `cancel`
    /// stops it after the launch in hand.
    pub fn run_blocking(
        &self,
        kind: LaunchCalibKind,
        profile: &Profile,
        tx: &dyn CalibSink,
        cancel: &CalibCancel,
    ) {
        let of = self.launches;
        tx.report(CalibUpdate::Progress { kind, done: 0, of });
        let mut progress = |done: u32, of: u32| {
            tx.report(CalibUpdate::Progress { kind, done, of });
            // The run asks after each launch whether to go on.
            if cancel.is_cancelled() {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        };
        let result = if cancel.is_cancelled() {
            Err(CalibError::Cancelled)
        } else {
            // A panic in the fit is reported, not left as a job that never ends.
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                (self.run)(kind, profile, &mut progress)
            }))
            .unwrap_or(Err(CalibError::Internal))
        };
        // An e-stop during the last launch's fit still cancels it.
        let result = if cancel.is_cancelled() {
            Err(CalibError::Cancelled)
        } else {
            result
        };
        tx.report(CalibUpdate::Finished(kind, result));
    }

    /// Start one calibration on its own thread with a copy of the profile.
    pub fn spawn(
        &self,
        kind: LaunchCalibKind,
        profile: Profile,
        tx: impl CalibSink + Send + 'static,
    ) -> std::io::Result<CalibHandle> {
        let me = self.clone();
        let cancel = CalibCancel::default();
        let c = cancel.clone();
        let thread = std::thread::Builder::new()
            .name("calibration".into())
            .spawn(move || me.run_blocking(kind, &profile, &tx, &c))?;
        Ok(CalibHandle { cancel, thread })
    }
}

#[cfg(test)]
mod tests {
    use super::super::rig::Update;
    use super::*;
    use crate::profile;

    fn updates(rx: &crossbeam_channel::Receiver<Update>) -> Vec<CalibUpdate> {
        rx.try_iter()
            .map(|u| match u {
                Update::Calibration(c) => c,
                other => panic!("not a calibration update: {other:?}"),
            })
            .collect()
    }

    /// The e-stop during launch 3 stops the run when that launch is done:
    /// no fourth launch starts, and the result is "cancelled by e-stop".
    #[test]
    fn a_cancel_stops_the_run_after_the_launch_in_hand() {
        let loaded = profile::parse(profile::EMBEDDED_DEFAULT, "<embedded>").unwrap();
        let cancel = CalibCancel::default();
        let started = Arc::new(std::sync::atomic::AtomicU32::new(0));
        let (c, n) = (cancel.clone(), started.clone());
        let cal = Calibrator::new(10, move |_, _, progress| {
            for launch in 1..=10 {
                n.store(launch, Ordering::SeqCst);
                if launch == 3 {
                    c.cancel(); // the operator's key, mid-launch
                }
                if progress(launch, 10).is_break() {
                    return Err(CalibError::Cancelled);
                }
            }
            Err(CalibError::Failed("ran to the end".into()))
        });
        let (tx, rx) = crossbeam_channel::unbounded();
        cal.run_blocking(LaunchCalibKind::Drag, &loaded.profile, &tx, &cancel);
        assert_eq!(started.load(Ordering::SeqCst), 3);
        let got = updates(&rx);
        let dones: Vec<u32> = got
            .iter()
            .filter_map(|u| match u {
                CalibUpdate::Progress { done, .. } => Some(*done),
                _ => None,
            })
            .collect();
        assert_eq!(dones, vec![0, 1, 2, 3]);
        assert_eq!(
            got.last(),
            Some(&CalibUpdate::Finished(
                LaunchCalibKind::Drag,
                Err(CalibError::Cancelled)
            ))
        );
        assert_eq!(CalibError::Cancelled.to_string(), "cancelled by e-stop");
        // A panic that is not a cancel is still an internal error.
        let boom = Calibrator::new(2, |_, _, _| panic!("fit blew up"));
        boom.run_blocking(
            LaunchCalibKind::Drag,
            &loaded.profile,
            &tx,
            &CalibCancel::default(),
        );
        assert_eq!(
            updates(&rx).last(),
            Some(&CalibUpdate::Finished(
                LaunchCalibKind::Drag,
                Err(CalibError::Internal)
            ))
        );
    }

    /// On the simulated rig: cancelled after its first launch, a ten-launch
    /// run stops early and says so.
    #[test]
    fn a_cancelled_simulated_calibration_stops_early() {
        let loaded = profile::parse(profile::EMBEDDED_DEFAULT, "<embedded>").unwrap();
        let world = Arc::new(World::perturbed(&loaded, 5).unwrap());
        let cal = Calibrator::simulated(world, 5, 10);
        let (tx, rx) = crossbeam_channel::unbounded();
        let job = cal
            .spawn(LaunchCalibKind::Latency, loaded.profile.clone(), tx)
            .unwrap();
        let mut last_done = 0;
        let finished = loop {
            match rx.recv_timeout(std::time::Duration::from_secs(120)) {
                Ok(Update::Calibration(CalibUpdate::Progress { done, .. })) => {
                    last_done = done;
                    if done == 1 {
                        job.cancel.cancel();
                    }
                }
                Ok(Update::Calibration(CalibUpdate::Finished(_, r))) => break r,
                other => panic!("{other:?}"),
            }
        };
        job.thread.join().unwrap();
        assert_eq!(finished, Err(CalibError::Cancelled));
        assert!(last_done < 10, "ran {last_done} launches of 10");
    }

    /// The console's latency calibration on the simulated rig gives what
    /// the CLI's library call gives for the same world and seed, reporting
    /// every launch on the way.
    #[test]
    fn a_simulated_latency_calibration_runs_in_the_worker() {
        let loaded = profile::parse(profile::EMBEDDED_DEFAULT, "<embedded>").unwrap();
        let seed = 3;
        let world = Arc::new(World::perturbed(&loaded, seed).unwrap());
        let launches = 3;
        let cal = Calibrator::simulated(world.clone(), seed, launches);
        let (tx, rx) = crossbeam_channel::unbounded();
        cal.spawn(LaunchCalibKind::Latency, loaded.profile.clone(), tx)
            .unwrap()
            .thread
            .join()
            .unwrap();
        let got: Vec<CalibUpdate> = rx
            .try_iter()
            .map(|u| match u {
                Update::Calibration(c) => c,
                other => panic!("not a calibration update: {other:?}"),
            })
            .collect();
        let dones: Vec<u32> = got
            .iter()
            .filter_map(|u| match u {
                CalibUpdate::Progress { done, of, .. } => {
                    assert_eq!(*of, launches);
                    Some(*done)
                }
                _ => None,
            })
            .collect();
        assert_eq!(dones, vec![0, 1, 2, 3]);
        let Some(CalibUpdate::Finished(
            LaunchCalibKind::Latency,
            Ok(LaunchCalibration::Latency(l)),
        )) = got.last()
        else {
            panic!("no latency result: {got:?}");
        };
        // The CLI's path: the same library call on the same world and seed.
        let src = LaunchSource {
            world: world.clone(),
            seed,
            launches,
        };
        let cli =
            launch_calib::calibrate_latency(&loaded.profile, &src, &mut crate::vision::never_stop)
                .unwrap();
        assert!(
            (l.fit.latency_s - cli.fit.latency_s).abs() < 2e-3,
            "console {} s, CLI {} s",
            l.fit.latency_s,
            cli.fit.latency_s
        );
        assert_eq!(
            l.truth_latency_s,
            world.truth(&loaded.profile).camera_latency_s
        );
        // And it is near the world's truth, not the profile's 30 ms: launch
        // events measure the latency plus the launcher's fire delay.
        let fire_delay_s = world.truth(&loaded.profile).launcher_fire_delay_s;
        let measurable_s = l.truth_latency_s + fire_delay_s;
        assert!(
            (l.fit.latency_s - measurable_s).abs() < 3e-3,
            "fitted {} s, world {} s (latency {} s and fire delay {} s)",
            l.fit.latency_s,
            measurable_s,
            l.truth_latency_s,
            fire_delay_s
        );
    }
}
