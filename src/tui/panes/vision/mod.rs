//! Pane 2, Vision: what the camera pipeline reports (source, stats, preview,
//! the track of the ball and its launch fit, errors).

pub mod view;

use super::super::action::Action;
use super::super::effect::{Confirm, Effect, Level};
use super::super::feeds::calibrate::{CalibError, CalibUpdate};
use super::super::feeds::vision::{
    Bitmap, DetectorView, LaunchFit, TrackPoint, VisionControl, VisionStats, VisionUpdate,
};
use crate::profile::Profile;
use crate::rig::Trip;
use crate::sim::launch_calib::{LaunchCalibKind, LaunchCalibration};
use std::path::Path;

pub use view::{render, render_track};

#[derive(Debug, Clone, Default)]
pub struct VisionState {
    pub source: Option<String>,
    pub stats: Option<VisionStats>,
    pub preview: Option<Bitmap>,
    pub track: Vec<TrackPoint>,
    pub fit: Option<LaunchFit>,
    pub error: Option<String>,
    /// The adaptive detector's state (none with the fixed detector).
    pub detector: Option<DetectorView>,
    /// The pipeline's control, when there is a live one.
    pub control: Option<VisionControl>,
    /// The last launch calibration (running, finished or failed).
    pub calibration: Option<CalibJob>,
}

/// A launch calibration started from this pane.
#[derive(Debug, Clone, PartialEq)]
pub enum CalibJob {
    /// `done` of `of` launches tracked so far.
    Running {
        kind: LaunchCalibKind,
        done: u32,
        of: u32,
    },
    /// The result; `saved` once it is in the profile file.
    Done {
        result: LaunchCalibration,
        saved: bool,
    },
    Failed {
        kind: LaunchCalibKind,
        error: String,
    },
    /// The e-stop stopped it.
    Cancelled { kind: LaunchCalibKind },
}

/// What the pane needs to know to start a calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibGate<'a> {
    /// Why this rig cannot run one at all (`None`: it can).
    pub unavailable: Option<&'a str>,
    pub armed: bool,
    pub latched: Option<&'a Trip>,
}

/// The status-line text of a finished calibration.
pub fn result_text(r: &LaunchCalibration) -> String {
    match r {
        LaunchCalibration::Latency(l) => format!(
            "camera latency {:.2} ms ± {:.2} ms from {} launches (profile {:.2} ms; simulated world's truth {:.2} ms)",
            l.fit.latency_s * 1e3,
            l.fit.latency_sigma_s * 1e3,
            l.fit.launches_used,
            l.profile_latency_s * 1e3,
            l.truth_latency_s * 1e3
        ),
        LaunchCalibration::Drag(d) => {
            let [lo, hi] = d.ci95();
            format!(
                "drag coefficient {:.4} (95 % CI {lo:.4}–{hi:.4}) from {} launches (profile {:.4}; simulated world's truth {:.4})",
                d.drag_coefficient, d.fit.launches_used, d.profile_drag_coefficient, d.truth_drag_coefficient
            )
        }
    }
}

impl VisionState {
    /// One report from the vision feed; a launch fit is handed back for the
    /// Strike pane's prediction.
    pub fn ingest(&mut self, v: VisionUpdate) -> Option<LaunchFit> {
        match v {
            VisionUpdate::Source(s) => self.source = Some(s),
            VisionUpdate::Stats(st) => self.stats = Some(st),
            VisionUpdate::Preview(b) => self.preview = Some(b),
            VisionUpdate::TrackReset => self.reset_track(),
            VisionUpdate::Detection(p) => {
                self.track.push(p);
                if self.track.len() > 2000 {
                    self.track.remove(0);
                }
            }
            VisionUpdate::Fit(f) => {
                self.fit = Some(f);
                return Some(f);
            }
            VisionUpdate::Detector(d) => self.detector = Some(d),
            VisionUpdate::Error(e) => self.error = Some(e),
        }
        None
    }

    /// Is a calibration running?
    pub fn calibrating(&self) -> bool {
        matches!(self.calibration, Some(CalibJob::Running { .. }))
    }

    /// The pane's own keys.
    pub fn update(&mut self, action: &Action, gate: CalibGate) -> Vec<Effect> {
        match action {
            Action::CalibrateLatency => self.request_calibration(LaunchCalibKind::Latency, gate),
            Action::CalibrateDrag => self.request_calibration(LaunchCalibKind::Drag, gate),
            Action::SaveCalibration => match &self.calibration {
                Some(CalibJob::Done {
                    result,
                    saved: false,
                }) => vec![Effect::Confirm(Confirm::SaveCalibration(result.kind()))],
                Some(CalibJob::Done { saved: true, .. }) => vec![Effect::say(
                    Level::Info,
                    "the calibration is already in the profile",
                )],
                Some(CalibJob::Running { .. }) => vec![Effect::say(
                    Level::Warn,
                    "the calibration is still running: save it when it has finished",
                )],
                _ => vec![Effect::say(
                    Level::Info,
                    "no calibration to save: L calibrates the latency, C the drag",
                )],
            },
            Action::RelearnBackground => match &self.control {
                Some(c) => {
                    c.request_relearn();
                    self.reset_track();
                    vec![Effect::say(
                        Level::Info,
                        "re-learning the background from the next frames (keep the ball out of view)",
                    )]
                }
                None => vec![Effect::say(
                    Level::Warn,
                    "no live camera pipeline: nothing to re-learn",
                )],
            },
            _ => Vec::new(),
        }
    }

    /// May a calibration of `kind` start? The effect that starts it, or why not.
    fn request_calibration(&mut self, kind: LaunchCalibKind, gate: CalibGate) -> Vec<Effect> {
        let refuse = |why: String| vec![Effect::Say(Level::Warn, why)];
        if let Some(CalibJob::Running { kind: k, done, of }) = &self.calibration {
            return refuse(format!(
                "a {} calibration is running (launch {} of {of}): wait for it to finish",
                k.name(),
                (done + 1).min(*of)
            ));
        }
        if let Some(why) = gate.unavailable {
            return refuse(format!("no {} calibration: {why}", kind.name()));
        }
        if let Some(t) = gate.latched {
            return refuse(format!(
                "no {} calibration: the rig is e-stopped ({}); R clears the latch, then A arms",
                kind.name(),
                t.reason.describe()
            ));
        }
        if !gate.armed {
            return refuse(format!(
                "no {} calibration: the rig is disarmed and a calibration fires the launcher; A arms it",
                kind.name()
            ));
        }
        vec![Effect::Calibrate(kind)]
    }

    /// The job for `kind` has started on `of` launches.
    pub fn calibration_started(&mut self, kind: LaunchCalibKind, of: u32) {
        self.calibration = Some(CalibJob::Running { kind, done: 0, of });
    }

    /// A report from the calibration job: a message for the status line
    /// when it finished.
    pub fn on_calibration(&mut self, u: CalibUpdate) -> Option<Effect> {
        match u {
            CalibUpdate::Progress { kind, done, of } => {
                self.calibration = Some(CalibJob::Running { kind, done, of });
                None
            }
            CalibUpdate::Finished(_, Ok(result)) => {
                let text = format!("{}: s saves it into the profile", result_text(&result));
                self.calibration = Some(CalibJob::Done {
                    result,
                    saved: false,
                });
                Some(Effect::Say(Level::Ok, text))
            }
            CalibUpdate::Finished(kind, Err(CalibError::Cancelled)) => {
                self.calibration = Some(CalibJob::Cancelled { kind });
                Some(Effect::Say(
                    Level::Warn,
                    format!("{} calibration {}", kind.name(), CalibError::Cancelled),
                ))
            }
            CalibUpdate::Finished(kind, Err(error)) => {
                let error = error.to_string();
                let text = format!("{} calibration failed: {error}", kind.name());
                self.calibration = Some(CalibJob::Failed { kind, error });
                Some(Effect::Say(Level::Error, text))
            }
        }
    }

    /// Write the finished calibration into the profile file at `path`
    /// (comments kept, atomic; the operator said yes) and into `profile`.
    pub fn save_calibration(&mut self, path: Option<&Path>, profile: &mut Profile) -> Vec<Effect> {
        let Some(CalibJob::Done { result, saved }) = &mut self.calibration else {
            return vec![Effect::say(Level::Warn, "no calibration to save")];
        };
        let values = result.values();
        match crate::profile::ProfileEdit::new()
            .set_all(values.iter().copied())
            .noting(format!(
                "{} calibration in the console, {}",
                result.kind().name(),
                crate::export::runlog::local_date()
            ))
            .save(path)
        {
            Ok(edited) => {
                *saved = true;
                result.apply_to(profile);
                vec![Effect::say(Level::Ok, edited.describe())]
            }
            Err(e) => vec![Effect::say(Level::Error, format!("not saved: {e}"))],
        }
    }

    /// Forget the track and its fit (a new launch).
    pub fn reset_track(&mut self) {
        self.track.clear();
        self.fit = None;
    }
}

#[cfg(test)]
mod tests;
