//! Pane 5, Strike (for now the launch test): the target distance and
//! strike-zone height, the current launch with its camera fit and predicted
//! fall through the zone, what really happened, and the history of tests.

pub mod landing;
pub mod run;
pub mod view;

use super::super::action::{Action, PaneId};
use super::super::effect::{Effect, InputTarget, Level, TextInput};
use super::super::feeds::vision::{LaunchFit, TrackPoint};
use super::step_selection;
use crate::model::ball::BallModel;
use crate::profile::Profile;
use crate::rig::{BallEvent, Command};

pub use view::render;

/// The furthest target a launch test may name.
pub const MAX_TARGET_DISTANCE_M: f64 = 20.0;
/// The highest strike zone above the launch point.
pub const MAX_ZONE_HEIGHT_M: f64 = 3.0;

/// Why a typed launch-test setting is refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StrikeInputError {
    #[error("must be within (0, {max_m}] m, got {value_m}")]
    TargetDistance { value_m: f64, max_m: f64 },
    #[error("must be within (0, {max_m}] m above the launch point, got {value_m}")]
    ZoneHeight { value_m: f64, max_m: f64 },
    #[error("the landing {0}")]
    Landing(#[from] crate::strike::sequence::TypedLandingError),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StrikeField {
    TargetDistance,
    ZoneHeight,
}

impl StrikeField {
    pub const ALL: [StrikeField; 2] = [StrikeField::TargetDistance, StrikeField::ZoneHeight];
    pub fn label(self) -> &'static str {
        match self {
            StrikeField::TargetDistance => "target distance (m)",
            StrikeField::ZoneHeight => "strike-zone height (m)",
        }
    }
}

/// One launch test: what was predicted from the camera and what happened.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LaunchTest {
    pub number: u32,
    pub zone_height_m: f64,
    pub target_distance_m: f64,
    /// Rig time of the launch and the speed the rig says it fired at.
    pub launched_t_s: Option<f64>,
    pub rig_speed_mps: Option<f64>,
    pub fit: Option<LaunchFit>,
    /// Predicted fall through the zone: seconds after launch, and speed.
    pub predicted_t_s: Option<f64>,
    pub predicted_speed_mps: Option<f64>,
    /// Where the prediction could not be made (e.g. the apex is below the zone).
    pub prediction_error: Option<String>,
    /// When the camera saw the ball pass down through the zone (seconds
    /// after the fit's launch, the camera's clock) and how fast.
    pub crossed_t_s: Option<f64>,
    pub crossed_speed_mps: Option<f64>,
    /// The height crossings are measured at (the profile's zone).
    pub rig_zone_height_m: f64,
    /// The test ended with no crossing seen (the ball lost, or a new test asked for).
    pub landed: bool,
    /// The last detection taken.
    pub last_point: Option<TrackPoint>,
    /// When the test began (wall clock), for ending one the camera lost.
    pub started: Option<std::time::Instant>,
}

/// A launch test whose crossing the camera has not seen after this long
/// has ended (lost), s of wall time.
pub const LAUNCH_TEST_LOST_S: f64 = 8.0;

impl LaunchTest {
    /// Predicted minus actual crossing time, ms.
    pub fn time_error_ms(&self) -> Option<f64> {
        Some((self.predicted_t_s? - self.crossed_t_s?) * 1000.0)
    }
    pub fn finished(&self) -> bool {
        self.crossed_t_s.is_some() || self.landed
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct StrikeState {
    pub target_distance_m: f64,
    pub zone_height_m: f64,
    pub selected: usize,
    pub current: Option<LaunchTest>,
    pub history: Vec<LaunchTest>,
    pub launches: u32,
    /// The strikes: the live one, their history, the learned correction.
    pub strikes: run::Strikes,
}

impl StrikeState {
    pub fn field(&self) -> StrikeField {
        StrikeField::ALL[self.selected.min(StrikeField::ALL.len() - 1)]
    }

    /// The profile's target and zone, no launches yet.
    pub fn new(p: &Profile) -> Self {
        Self {
            target_distance_m: p.strike.target_distance_m,
            zone_height_m: p.strike.zone_height_m,
            selected: 0,
            current: None,
            history: Vec::new(),
            launches: 0,
            strikes: run::Strikes::new(p),
        }
    }

    /// Apply one of this pane's actions.
    pub fn update(&mut self, action: &Action, p: &Profile, armed: bool) -> Vec<Effect> {
        match action {
            Action::SelectPrev | Action::SelectNext => step_selection(
                &mut self.selected,
                StrikeField::ALL.len(),
                *action == Action::SelectNext,
            ),
            Action::Edit => {
                let v = match self.field() {
                    StrikeField::TargetDistance => self.target_distance_m,
                    StrikeField::ZoneHeight => self.zone_height_m,
                };
                let target = InputTarget::Field(PaneId::Strike, self.selected.min(1));
                return vec![Effect::Input(TextInput::new(target, v))];
            }
            Action::Launch => {
                if self.strikes.running() {
                    return vec![Effect::say(Level::Warn, "a strike is running")];
                }
                return self.launch(p, armed);
            }
            Action::Strike => return self.begin_strike(p),
            Action::ToggleCameras => return self.toggle_cameras(),
            Action::ResetCorrections => return self.reset_corrections(),
            Action::ClearHistory => {
                self.history.clear();
                self.strikes.history.clear();
            }
            _ => {}
        }
        Vec::new()
    }

    /// A typed value for field `index`.
    pub fn commit(
        &mut self,
        index: usize,
        v: f64,
        p: &Profile,
    ) -> Result<Vec<Effect>, StrikeInputError> {
        match StrikeField::ALL.get(index) {
            Some(StrikeField::TargetDistance) => {
                if v <= 0.0 || v > MAX_TARGET_DISTANCE_M {
                    return Err(StrikeInputError::TargetDistance {
                        value_m: v,
                        max_m: MAX_TARGET_DISTANCE_M,
                    });
                }
                self.target_distance_m = v;
            }
            Some(StrikeField::ZoneHeight) => {
                if v <= 0.0 || v > MAX_ZONE_HEIGHT_M {
                    return Err(StrikeInputError::ZoneHeight {
                        value_m: v,
                        max_m: MAX_ZONE_HEIGHT_M,
                    });
                }
                self.zone_height_m = v;
                if let Some(cur) = &mut self.current {
                    if !cur.finished() {
                        cur.zone_height_m = v;
                    }
                }
                self.repredict(p);
            }
            None => {}
        }
        Ok(Vec::new())
    }

    fn new_test(&mut self, p: &Profile) {
        self.launches += 1;
        self.current = Some(LaunchTest {
            number: self.launches,
            zone_height_m: self.zone_height_m,
            target_distance_m: self.target_distance_m,
            rig_zone_height_m: p.strike.zone_height_m,
            started: Some(std::time::Instant::now()),
            ..Default::default()
        });
    }

    fn launch(&mut self, p: &Profile, armed: bool) -> Vec<Effect> {
        if !armed {
            return vec![Effect::say(Level::Warn, "arm the rig first (A)")];
        }
        if let Some(c) = self.current.as_mut().filter(|c| !c.finished()) {
            let lost = c
                .started
                .is_none_or(|t| t.elapsed().as_secs_f64() > LAUNCH_TEST_LOST_S);
            if !lost {
                return vec![Effect::say(Level::Warn, "a ball is still in flight")];
            }
            // Ended without a crossing seen: kept in the history as such.
            c.landed = true;
            let done = c.clone();
            if !self.history.iter().any(|h| h.number == done.number) {
                self.history.push(done);
            }
        }
        self.new_test(p);
        vec![
            Effect::ResetTrack,
            Effect::say(Level::Info, format!("launch test #{}", self.launches)),
            Effect::Rig(Command::Launch { speed_mps: None }),
        ]
    }

    /// Predict the current launch's fall through the zone from its fit.
    pub fn repredict(&mut self, p: &Profile) {
        let model = BallModel::from_profile(p);
        if let Some(cur) = &mut self.current {
            let Some(fit) = cur.fit else { return };
            // Compare where the rig reports crossings (the profile's zone height).
            match model.predict(fit.v0_mps, cur.rig_zone_height_m) {
                Ok(pr) => {
                    cur.predicted_t_s = Some(pr.strike_time_s);
                    cur.predicted_speed_mps = Some(pr.strike_speed_mps);
                    cur.prediction_error = None;
                }
                Err(e) => {
                    cur.predicted_t_s = None;
                    cur.predicted_speed_mps = None;
                    cur.prediction_error = Some(e.to_string());
                }
            }
        }
    }

    /// The camera fitted a launch.
    pub fn on_fit(&mut self, fit: LaunchFit, p: &Profile) {
        if let Some(cur) = &mut self.current {
            if !cur.finished() {
                cur.fit = Some(fit);
            }
        }
        self.repredict(p);
    }

    /// The rig reported the ball; `recorded` when it is a replay's (a
    /// recorded launch starts a test of its own, with no camera fit).
    pub fn on_ball(&mut self, b: BallEvent, recorded: bool, p: &Profile) -> Vec<Effect> {
        if recorded && matches!(b, BallEvent::Launched { .. }) {
            self.new_test(p);
        }
        let Some(cur) = &mut self.current else {
            return Vec::new();
        };
        let BallEvent::Launched { t_s } = b;
        cur.launched_t_s = Some(t_s);
        if recorded {
            // A replay has no camera: the recorded launch is all there is.
            cur.landed = true;
        }
        self.finish_if_done()
    }

    /// A detection of the current launch (the camera's clock): the ball
    /// seen passing down through the zone ends the test, with the crossing
    /// the camera saw against the one its fit predicted.
    pub fn on_detection(&mut self, point: TrackPoint) -> Vec<Effect> {
        let Some(cur) = &mut self.current else {
            return Vec::new();
        };
        if cur.finished() {
            return Vec::new();
        }
        let zone = cur.rig_zone_height_m;
        if let (Some(prev), Some(fit)) = (cur.last_point, cur.fit) {
            let falling = point.height_m < prev.height_m;
            if falling && prev.height_m >= zone && point.height_m < zone && point.t_s > prev.t_s {
                let w = (prev.height_m - zone) / (prev.height_m - point.height_m);
                let t = prev.t_s + w * (point.t_s - prev.t_s);
                cur.crossed_t_s = Some(t - fit.launch_t_s);
                cur.crossed_speed_mps =
                    Some((prev.height_m - point.height_m) / (point.t_s - prev.t_s));
            }
        }
        cur.last_point = Some(point);
        self.finish_if_done()
    }

    /// Report the current test once it has ended (and only once).
    fn finish_if_done(&mut self) -> Vec<Effect> {
        let Some(cur) = &self.current else {
            return Vec::new();
        };
        if !cur.finished() || self.history.iter().any(|h| h.number == cur.number) {
            return Vec::new();
        }
        let done = cur.clone();
        let msg = match done.time_error_ms() {
            Some(e) => format!(
                "launch #{}: predicted {:.3} s, crossed {:.3} s ({e:+.1} ms)",
                done.number,
                done.predicted_t_s.unwrap_or(f64::NAN),
                done.crossed_t_s.unwrap_or(f64::NAN)
            ),
            None => format!("launch #{}: no prediction to compare", done.number),
        };
        self.history.push(done);
        if self.history.len() > 200 {
            self.history.remove(0);
        }
        vec![Effect::say(Level::Info, msg)]
    }

    /// A replay sought to session time `t`: launches after it have not happened yet.
    pub fn forget_after(&mut self, t: f64) {
        self.history
            .retain(|l| l.launched_t_s.is_none_or(|l0| l0 <= t));
        if self
            .current
            .as_ref()
            .is_some_and(|l| l.launched_t_s.is_none_or(|l0| l0 > t))
        {
            self.current = None;
        }
    }
}

#[cfg(test)]
mod tests;
