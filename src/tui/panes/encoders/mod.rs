//! Pane 1, Encoders: the live charts' state (series, pause, zoom, autoscale),
//! the axis the keys drive, and the set-point, step and controller keys.

pub mod step_watch;
pub mod view;

use super::super::action::Action;
use super::super::effect::{Effect, InputTarget, Level, TextInput};
use super::super::series::{AxisSeries, Channel};
use crate::profile::Profile;
use crate::rig::{AxisId, Command, ControllerKind, Sample};

pub use view::{chart_bounds, render};

/// Chart time windows the zoom keys step through, seconds.
pub const WINDOWS_S: [f64; 8] = [0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0];
/// How long the encoder charts keep data.
pub const RETENTION_S: f64 = 60.0;
/// Step sizes the `<` / `>` keys step through, rad.
pub const STEP_SIZES_RAD: [f64; 6] = [0.01, 0.05, 0.1, 0.2, 0.5, 1.0];

#[derive(Debug, Clone)]
pub struct EncodersState {
    pub series: AxisSeries,
    pub paused: bool,
    /// Samples not shown because the charts were paused.
    pub skipped: u64,
    pub window_index: usize,
    pub autoscale: bool,
    /// Y ranges frozen when autoscale was turned off: [axis][chart].
    pub fixed_ranges: [[Option<(f64, f64)>; 3]; 2],
    pub axis: AxisId,
    pub step_index: usize,
    pub controller: [ControllerKind; 2],
    /// The last step sent from this pane and the one before, with figures.
    pub steps: step_watch::StepWatch,
    /// The time cursor and its A/B marks (paused, or in a replay).
    pub cursor: Option<Cursor>,
    /// The console plays a recorded session (the cursor works unpaused).
    pub in_replay: bool,
    /// The window statistics are shown.
    pub stats_shown: bool,
}

/// The time cursor: where it reads, and the two marks.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Cursor {
    pub t_s: f64,
    pub a_s: Option<f64>,
    pub b_s: Option<f64>,
}

/// The series the cursor reads and the statistics cover, per axis, with
/// their names and units.
pub const READ_SERIES: [(Channel, &str, &str); 4] = [
    (Channel::Position, "pos", "rad"),
    (Channel::ReferencePosition, "ref", "rad"),
    (Channel::VelocityEstimated, "vel", "rad/s"),
    (Channel::Torque, "torque", "N·m"),
];

impl Default for EncodersState {
    fn default() -> Self {
        Self {
            series: AxisSeries::new(RETENTION_S, 200_000),
            paused: false,
            skipped: 0,
            window_index: 3,
            autoscale: true,
            fixed_ranges: [[None; 3]; 2],
            axis: AxisId::Pan,
            step_index: 2,
            controller: [ControllerKind::Model, ControllerKind::Model],
            steps: Default::default(),
            cursor: None,
            in_replay: false,
            stats_shown: false,
        }
    }
}

fn other(axis: AxisId) -> AxisId {
    match axis {
        AxisId::Pan => AxisId::Tilt,
        AxisId::Tilt => AxisId::Pan,
    }
}

impl EncodersState {
    pub fn window_s(&self) -> f64 {
        WINDOWS_S[self.window_index.min(WINDOWS_S.len() - 1)]
    }
    pub fn step_size_rad(&self) -> f64 {
        STEP_SIZES_RAD[self.step_index.min(STEP_SIZES_RAD.len() - 1)]
    }
    /// The time span the charts show.
    pub fn view_span(&self) -> (f64, f64) {
        let t1 = self.series.latest_t_s().unwrap_or(0.0);
        (t1 - self.window_s(), t1)
    }

    /// The cursor works on a still chart: paused, or a replay's.
    pub fn cursor_active(&self) -> bool {
        self.paused || self.in_replay
    }

    /// The span the statistics cover: A to B when both are set, else the
    /// visible window.
    pub fn stats_span(&self) -> (f64, f64) {
        match self.cursor {
            Some(Cursor {
                a_s: Some(a),
                b_s: Some(b),
                ..
            }) => (a.min(b), a.max(b)),
            _ => view::stepped_span(self.view_span()),
        }
    }

    /// Each series' reading at `t_s`, holding the previous sample (a
    /// zero-order hold): the sample's time and the values, per
    /// [`READ_SERIES`], then the tracking error (reference − measured).
    pub fn read_at(&self, axis: usize, t_s: f64) -> Option<(f64, [f64; 5])> {
        let i = self.series.index_at_or_before(t_s)?;
        let v = READ_SERIES.map(|(ch, _, _)| self.series.value(axis, ch, i).unwrap_or(f64::NAN));
        Some((self.series.time(i)?, [v[0], v[1], v[2], v[3], v[1] - v[0]]))
    }

    /// The window statistics of `axis` over [`Self::stats_span`]: the
    /// [`READ_SERIES`] and the tracking error, by the library's
    /// `export::window::series_stats`.
    pub fn window_stats(&self, axis: usize) -> Vec<crate::export::window::SeriesStats> {
        use crate::export::window::series_stats;
        let (t0, t1) = self.stats_span();
        let (_, v) = self.series.columns(t0, t1);
        let col = |ch: Channel| &v[axis][ch.index()];
        let mut out: Vec<_> = READ_SERIES
            .iter()
            .map(|(ch, name, _)| series_stats(name, col(*ch).iter().copied()))
            .collect();
        let err = col(Channel::ReferencePosition)
            .iter()
            .zip(col(Channel::Position))
            .map(|(r, y)| r - y);
        out.push(series_stats("track err", err));
        out
    }

    fn move_cursor(&mut self, by: impl Fn(&Self, f64) -> f64) -> Vec<Effect> {
        if !self.cursor_active() {
            return vec![Effect::say(
                Level::Warn,
                "pause the charts first (p): the cursor reads a still chart",
            )];
        }
        let Some(latest) = self.series.latest_t_s() else {
            return vec![Effect::say(Level::Warn, "no samples to read yet")];
        };
        let (t0, _) = self.view_span();
        let first = self.series.time(0).unwrap_or(latest);
        let mut c = self.cursor.unwrap_or(Cursor {
            t_s: latest,
            ..Default::default()
        });
        let t = by(self, c.t_s).clamp(t0.max(first), latest);
        // On a sample: the one at or before the asked time.
        c.t_s = self
            .series
            .index_at_or_before(t)
            .and_then(|i| self.series.time(i))
            .unwrap_or(t);
        self.cursor = Some(c);
        Vec::new()
    }

    fn step_cursor(&mut self, n: i32) -> Vec<Effect> {
        self.move_cursor(|s, t| {
            let i = s.series.index_at_or_before(t).unwrap_or(0) as i64 + n as i64;
            let last = s.series.len().saturating_sub(1) as i64;
            s.series.time(i.clamp(0, last) as usize).unwrap_or(t)
        })
    }

    /// Apply one of this pane's actions; `armed` is the rig's state now.
    pub fn update(&mut self, action: &Action, armed: bool) -> Vec<Effect> {
        match *action {
            Action::TogglePause => {
                self.paused = !self.paused;
                if !self.paused {
                    self.skipped = 0;
                    if !self.in_replay {
                        // Live again: the cursor has nothing still to read.
                        self.cursor = None;
                    }
                }
            }
            Action::CursorStep(n) => return self.step_cursor(n),
            Action::CursorJump(f) => {
                let w = self.window_s();
                return self.move_cursor(|_, t| t + f * w);
            }
            Action::MarkA | Action::MarkB => {
                let fx = self.move_cursor(|_, t| t);
                if let Some(c) = self.cursor.as_mut() {
                    if *action == Action::MarkA {
                        c.a_s = Some(c.t_s);
                    } else {
                        c.b_s = Some(c.t_s);
                    }
                }
                return fx;
            }
            Action::ClearMarks => self.cursor = None,
            Action::ToggleStats => self.stats_shown = !self.stats_shown,
            Action::ZoomIn => self.window_index = self.window_index.saturating_sub(1),
            Action::ZoomOut => self.window_index = (self.window_index + 1).min(WINDOWS_S.len() - 1),
            Action::ToggleAutoscale => {
                self.autoscale = !self.autoscale;
                if !self.autoscale {
                    // Freeze the ranges the charts show now.
                    let (t0, t1) = self.view_span();
                    for axis in 0..2 {
                        self.fixed_ranges[axis] =
                            [0, 1, 2].map(|c| chart_bounds(&self.series, axis, c, t0, t1));
                    }
                }
            }
            Action::ToggleAxis => self.axis = other(self.axis),
            Action::BeginSetPoint => {
                let current = self
                    .series
                    .latest(self.axis.index(), Channel::ReferencePosition)
                    .unwrap_or(0.0);
                let target = InputTarget::SetPoint(self.axis);
                return vec![Effect::Input(TextInput::new(
                    target,
                    format!("{current:.3}"),
                ))];
            }
            Action::Step(sign) => {
                if !armed {
                    return vec![Effect::say(Level::Warn, "arm the rig first (A)")];
                }
                let a = self.axis.index();
                let base = self
                    .series
                    .latest(a, Channel::ReferencePosition)
                    .filter(|_| {
                        // Idle axes report a stale reference: step from where it is.
                        self.series
                            .latest(a, Channel::Torque)
                            .is_some_and(|t| t != 0.0)
                    })
                    .or_else(|| self.series.latest(a, Channel::Position))
                    .unwrap_or(0.0);
                return set_point(self.axis, base + sign.signum() * self.step_size_rad());
            }
            Action::StepSizeUp => {
                self.step_index = (self.step_index + 1).min(STEP_SIZES_RAD.len() - 1)
            }
            Action::StepSizeDown => self.step_index = self.step_index.saturating_sub(1),
            Action::ToggleController => {
                let axis = self.axis;
                // The pan goes round its model-based controller, the
                // report's PID and the LQG; the tilt switches between its
                // model-based controller and the report's PID.
                let k = &mut self.controller[axis.index()];
                *k = match (axis, *k) {
                    (AxisId::Pan, ControllerKind::Model) => ControllerKind::Pid,
                    (AxisId::Pan, ControllerKind::Pid) => ControllerKind::Lqg,
                    (AxisId::Pan, ControllerKind::Lqg) => ControllerKind::Model,
                    (AxisId::Tilt, ControllerKind::Model) => ControllerKind::Pid,
                    (AxisId::Tilt, _) => ControllerKind::Model,
                };
                let kind = *k;
                return vec![
                    Effect::say(Level::Info, format!("{}: controller {kind:?}", axis.name())),
                    Effect::Rig(Command::SetController { axis, kind }),
                ];
            }
            Action::IdleAxis => {
                let axis = self.axis;
                return vec![
                    Effect::say(Level::Info, format!("{}: idle", axis.name())),
                    Effect::Rig(Command::Idle { axis }),
                ];
            }
            Action::HomeAxis => {
                if !armed {
                    return vec![Effect::say(Level::Warn, "arm the rig first (A)")];
                }
                let axis = self.axis;
                return vec![
                    Effect::say(
                        Level::Info,
                        format!(
                            "{}: home, held at 0 rad (a freely turning axis is taken as its nearest equivalent angle)",
                            axis.name()
                        ),
                    ),
                    Effect::Rig(Command::SetPoint {
                        axis,
                        position_rad: 0.0,
                    }),
                ];
            }
            _ => {}
        }
        Vec::new()
    }

    /// A typed set point for `axis`: checked against the profile's limits.
    pub fn commit_set_point(
        &self,
        axis: AxisId,
        v: f64,
        profile: &Profile,
        armed: bool,
    ) -> Result<Vec<Effect>, SetPointError> {
        let a = match axis {
            AxisId::Pan => &profile.pan,
            AxisId::Tilt => &profile.tilt,
        };
        if v < a.position_min_rad || v > a.position_max_rad {
            return Err(SetPointError::OutsideLimits {
                axis,
                value_rad: v,
                min_rad: a.position_min_rad,
                max_rad: a.position_max_rad,
            });
        }
        if !armed {
            return Err(SetPointError::NotArmed);
        }
        Ok(set_point(axis, v))
    }

    /// New samples; true when the charts or the step figures changed.
    pub fn push_samples(&mut self, batch: &[Sample]) -> bool {
        let stepped = self.steps.push(batch);
        stepped | self.push_to_charts(batch)
    }

    fn push_to_charts(&mut self, batch: &[Sample]) -> bool {
        if self.paused {
            self.skipped += batch.len() as u64;
            false
        } else {
            for smp in batch {
                self.series.push(smp);
            }
            true
        }
    }

    /// A replay's history at its new position replaces the charts.
    pub fn replace_history(&mut self, history: &[Sample]) {
        self.series.clear();
        self.skipped = 0;
        for smp in history {
            self.series.push(smp);
        }
    }

    /// The rig refused something: a refused switch to the LQG leaves the PID.
    pub fn on_refused(&mut self, reason: &crate::rig::RigRefusal) {
        if reason.lqg_unavailable() {
            self.controller[AxisId::Pan.index()] = ControllerKind::Pid;
        }
    }
}

/// Why a typed set point is refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SetPointError {
    #[error("{value_rad} rad is outside the {} limits [{min_rad}, {max_rad}] rad", axis.name())]
    OutsideLimits {
        axis: AxisId,
        value_rad: f64,
        min_rad: f64,
        max_rad: f64,
    },
    #[error("the rig is not armed (Esc, then A to arm)")]
    NotArmed,
}

fn set_point(axis: AxisId, position_rad: f64) -> Vec<Effect> {
    vec![
        Effect::say(
            Level::Info,
            format!("{}: set point {position_rad:.3} rad", axis.name()),
        ),
        Effect::Rig(Command::SetPoint { axis, position_rad }),
    ]
}

#[cfg(test)]
mod tests;
