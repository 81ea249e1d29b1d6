//! The Vision pane's launch calibrations, started on their own thread and
//! cancelled by the e-stop (the job fires the launcher on its rig).

use super::App;
use crate::sim::launch_calib::LaunchCalibKind;
use crate::tui::effect::Level;

impl App {
    /// Start a calibration job on its own thread (the pane allowed it).
    pub(super) fn start_calibration(&mut self, kind: LaunchCalibKind) {
        let Some(c) = &self.calibrator else {
            return;
        };
        let s = &mut self.state;
        match c.spawn(kind, s.profile.clone(), self.jobs.clone()) {
            Ok(job) => {
                self.calibration = Some(job.cancel);
                s.vision.calibration_started(kind, c.launches);
                s.say(
                    Level::Info,
                    format!("{} calibration: {} launches …", kind.name(), c.launches),
                );
            }
            Err(e) => s.say(
                Level::Error,
                format!("cannot start the {} calibration: {e}", kind.name()),
            ),
        }
    }

    /// The e-stop: a running calibration stops after its launch in hand
    /// and reports "cancelled by e-stop" to the Vision pane.
    pub(super) fn cancel_calibration(&mut self) {
        if let Some(c) = self.calibration.take() {
            if self.state.vision.calibrating() {
                self.state
                    .say(Level::Warn, "e-stop: cancelling the calibration");
            }
            c.cancel();
        }
    }
}
