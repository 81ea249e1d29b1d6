//! The Vision pane's launch calibrations, started on their own thread.

use super::App;
use crate::tui::effect::Level;
use crate::vision::launch_calib::LaunchCalibKind;

impl App {
    /// Start a calibration job on its own thread (the pane allowed it).
    pub(super) fn start_calibration(&mut self, kind: LaunchCalibKind) {
        let Some(c) = &self.calibrator else {
            return;
        };
        let s = &mut self.state;
        match c.spawn(kind, s.profile.clone(), self.jobs.clone()) {
            Ok(_) => {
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
}
