//! Pane 2, Vision: what the camera pipeline reports (source, stats, preview,
//! the track of the ball and its launch fit, errors). Its `L` and `C` open
//! the Calibrate pane on the checklist's latency and drag steps.

pub mod view;

use super::super::action::Action;
use super::super::effect::{Effect, Level};
use super::super::feeds::vision::{
    Bitmap, DetectorView, LaunchFit, TrackPoint, VisionControl, VisionStats, VisionUpdate,
};
use crate::checklist::Step;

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

    /// The pane's own keys.
    pub fn update(&mut self, action: &Action) -> Vec<Effect> {
        match action {
            // The camera's latency and the drag are checklist steps: they
            // run on the Calibrate pane, on this console's rig and camera.
            Action::CalibrateLatency => vec![Effect::OpenStep(Step::Latency)],
            Action::CalibrateDrag => vec![Effect::OpenStep(Step::Drag)],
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

    /// Forget the track and its fit (a new launch).
    pub fn reset_track(&mut self) {
        self.track.clear();
        self.fit = None;
    }
}

#[cfg(test)]
mod tests;
