//! Replay of a recorded console session: the samples of its run log played
//! back at a chosen speed, with pause and seek, as the console's panes would
//! have received them from the rig, with the rig's recorded events (trips,
//! balls, refusals) at their times. Pure: the caller supplies wall-clock time.

use super::runlog::{RunData, DATA_FILE, MANIFEST_FILE};
use super::ExportError;
use crate::rig::{AxisMode, BallEvent, Sample, Telemetry, Trip};
use serde_json::Value;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The columns of a console session's `data.csv` (written by `tui::runlog`,
/// read back here): a servo sample's, as `telemetry.csv` has them.
pub const CONSOLE_COLUMNS: [&str; 12] = super::telemetry::SAMPLE_COLUMNS;

/// The columns replay cannot do without (voltages and armed are optional).
const NEEDED: [&str; 9] = {
    let c = CONSOLE_COLUMNS;
    [c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8]]
};

pub const MIN_SPEED: f64 = 0.125;
pub const MAX_SPEED: f64 = 64.0;

/// Why a run folder cannot be played back.
#[derive(Debug, Error)]
pub enum ReplayError {
    #[error(transparent)]
    Load(#[from] ExportError),
    #[error(
        "{}: not a console session (a '{kind}' run): replay needs column '{column}', the run has: {available}",
        dir.display()
    )]
    NotASession {
        dir: PathBuf,
        kind: String,
        column: String,
        available: String,
    },
    #[error("{}: the recording has no samples to play", file.display())]
    Empty { file: PathBuf },
    #[error("{}:{line}: t_s {message}", file.display())]
    BadTime {
        file: PathBuf,
        line: usize,
        message: String,
    },
}

/// Why one recorded event is skipped on playback.
#[derive(Debug, Error)]
pub enum EventError {
    #[error("time {0} is not finite")]
    TimeNotFinite(f64),
    #[error("trip: {0}")]
    Trip(serde_json::Error),
    #[error("ball: {0}")]
    Ball(serde_json::Error),
    #[error("refused: the reason is not text")]
    RefusalNotText,
    #[error("refused: no time recorded")]
    RefusalNoTime,
    #[error("not a trip, ball or refusal")]
    Unknown,
}

/// One of the rig's recorded events, due at session time `t_s`.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayEvent {
    pub t_s: f64,
    /// As the rig streamed it (a trip, a ball event, a refusal).
    pub telemetry: Telemetry,
}

/// What one step of playback delivered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Played<'a> {
    pub samples: &'a [Sample],
    pub events: &'a [ReplayEvent],
}

/// A session being played back.
#[derive(Debug, Clone)]
pub struct Replay {
    samples: Vec<Sample>,
    /// Recorded events in time order.
    events: Vec<ReplayEvent>,
    /// Index of the first event not yet delivered.
    next_event: usize,
    /// What loading skipped or noticed (a partial last line, unreadable events).
    pub notes: Vec<String>,
    /// Playback position in session time, seconds.
    position_s: f64,
    speed: f64,
    paused: bool,
    /// Index of the first sample not yet delivered.
    next: usize,
    pub source: String,
    /// The session's strikes (`strikes.csv`), each with the rig time it
    /// ended, in that order.
    pub strikes: Vec<(f64, crate::strike::sequence::StrikeRecord)>,
    /// The profile the session ran with: its manifest's name, source and
    /// effective text (empty for a run that kept none).
    pub profile_name: String,
    pub profile_source: String,
    pub profile_text: String,
    /// The session's sweeps, their points timed.
    pub sweeps: Vec<super::session::RecordedSweep>,
    /// What the Strike pane showed, step by step, in time order (`None`:
    /// a session that kept no steps; its strikes come from `strikes.csv`).
    pub strike_steps: Option<Vec<super::session::StrikeStep>>,
}

/// What the Strike pane showed at one point of a session.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StrikesAt {
    /// The strikes that had joined its history, in order.
    pub history: Vec<crate::strike::sequence::StrikeRecord>,
    /// The strike in progress, or the last one (none before the first).
    pub live: Option<super::session::StrikeStep>,
}

impl Replay {
    /// Load a recorded run folder. Any run with the console's columns plays.
    pub fn load(dir: &Path) -> Result<Self, ReplayError> {
        let data = RunData::load(dir)?;
        Self::from_data(&data)
    }

    pub fn from_data(data: &RunData) -> Result<Self, ReplayError> {
        let mut cols = Vec::with_capacity(NEEDED.len());
        for name in NEEDED {
            match data.column(name) {
                Some(c) => cols.push(c),
                None => {
                    return Err(ReplayError::NotASession {
                        dir: data.dir.clone(),
                        kind: data.manifest.kind.clone(),
                        column: name.into(),
                        available: data.columns.join(", "),
                    })
                }
            }
        }
        let file = data.dir.join(DATA_FILE);
        if cols[0].is_empty() {
            return Err(ReplayError::Empty { file });
        }
        // Playback finds its place by binary search: the clock must be finite
        // and never go backwards. Line 1 is the header.
        for (k, t) in cols[0].iter().enumerate() {
            let message = if !t.is_finite() {
                Some(format!("is {t}, not a finite time"))
            } else if k > 0 && *t < cols[0][k - 1] {
                Some(format!("goes backwards ({} after {})", t, cols[0][k - 1]))
            } else {
                None
            };
            if let Some(message) = message {
                return Err(ReplayError::BadTime {
                    file,
                    line: k + 2,
                    message,
                });
            }
        }
        let opt = |name: &str| data.column(name);
        let (pv, tv, armed) = (opt("pan_voltage_v"), opt("tilt_voltage_v"), opt("armed"));
        let n = cols[0].len();
        let mut samples = Vec::with_capacity(n);
        for k in 0..n {
            let is_armed = armed.is_some_and(|a| a[k] != 0.0);
            samples.push(Sample {
                t_s: cols[0][k],
                counts: [0, 0],
                position_rad: [cols[1][k], cols[2][k]],
                velocity_est_rad_s: [cols[3][k], cols[4][k]],
                reference_rad: [cols[5][k], cols[6][k]],
                reference_velocity_rad_s: [0.0, 0.0],
                torque_nm: [cols[7][k], cols[8][k]],
                voltage_v: [pv.map_or(0.0, |v| v[k]), tv.map_or(0.0, |v| v[k])],
                mode: [AxisMode::Idle; 2],
                armed: is_armed,
                tripped: false,
            });
        }
        let start = samples.first().map_or(0.0, |s| s.t_s);
        let mut notes = data.notes.clone();
        let events = recorded_events(
            &data.manifest.extra,
            &data.dir.join(MANIFEST_FILE),
            &mut notes,
        );
        Ok(Self {
            samples,
            events,
            next_event: 0,
            position_s: start,
            speed: 1.0,
            paused: false,
            next: 0,
            source: data.dir.display().to_string(),
            strikes: match super::session::strike_records(&data.dir) {
                Ok(mut s) => {
                    s.sort_by(|a, b| a.0.total_cmp(&b.0));
                    s
                }
                Err(e) => {
                    notes.push(format!("strikes not replayed: {e}"));
                    Vec::new()
                }
            },
            profile_name: data.manifest.profile.name.clone(),
            profile_source: data.manifest.profile.source.clone(),
            profile_text: data.manifest.profile.text.clone(),
            strike_steps: match super::session::strike_steps(&data.dir) {
                Ok(Some(read)) => {
                    notes.extend(read.skipped);
                    Some(read.steps)
                }
                Ok(None) => None,
                Err(e) => {
                    notes.push(format!("strike steps not replayed: {e}"));
                    None
                }
            },
            sweeps: match super::session::recorded_sweeps(data) {
                Ok(s) => s,
                Err(e) => {
                    notes.push(format!("sweeps not replayed: {e}"));
                    Vec::new()
                }
            },
            notes,
        })
    }

    /// The sweep under way or last ended at session time `t_s`: its points
    /// measured by then, and whether its last point is among them.
    pub fn sweep_at(&self, t_s: f64) -> Option<(super::session::RecordedSweep, bool)> {
        let s = self
            .sweeps
            .iter()
            .rev()
            .find(|s| s.points.first().is_some_and(|p| p.t_s <= t_s))?;
        let points: Vec<_> = s.points.iter().filter(|p| p.t_s <= t_s).cloned().collect();
        let ended = points.len() == s.points.len() && s.end_s().is_none_or(|e| e <= t_s);
        Some((
            super::session::RecordedSweep {
                points,
                ..s.clone()
            },
            ended,
        ))
    }

    /// The fit the Friction pane showed at session time `t_s`: that of the
    /// last sweep to have finished (`done`) by then, if it recorded one.
    pub fn fit_at(&self, t_s: f64) -> Option<&Value> {
        self.sweeps
            .iter()
            .filter(|s| s.ended == "done" && s.end_s().is_some_and(|e| e <= t_s))
            .max_by(|a, b| {
                a.end_s()
                    .unwrap_or(0.0)
                    .total_cmp(&b.end_s().unwrap_or(0.0))
            })
            .and_then(|s| s.fit.as_ref())
    }

    /// The Strike pane as it was at session time `t_s`: from the session's
    /// strike steps, the strikes that had joined the history and the
    /// newest step; from an older session's `strikes.csv`, the strikes
    /// that had ended (their records as far as the file keeps them).
    pub fn strikes_at(&self, t_s: f64) -> StrikesAt {
        let Some(steps) = &self.strike_steps else {
            return StrikesAt {
                history: self.strikes_until(t_s),
                live: None,
            };
        };
        let n = steps.partition_point(|s| s.t_s <= t_s);
        let shown = &steps[..n];
        StrikesAt {
            history: shown
                .iter()
                .filter(|s| s.joined)
                .map(|s| s.record.clone())
                .collect(),
            live: shown.last().cloned(),
        }
    }

    /// The strikes that had ended by session time `t_s`.
    pub fn strikes_until(&self, t_s: f64) -> Vec<crate::strike::sequence::StrikeRecord> {
        self.strikes
            .iter()
            .take_while(|(t, _)| *t <= t_s)
            .map(|(_, r)| r.clone())
            .collect()
    }

    pub fn start_s(&self) -> f64 {
        self.samples.first().map_or(0.0, |s| s.t_s)
    }
    pub fn end_s(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.t_s)
    }
    pub fn duration_s(&self) -> f64 {
        self.end_s() - self.start_s()
    }
    pub fn position_s(&self) -> f64 {
        self.position_s
    }
    pub fn speed(&self) -> f64 {
        self.speed
    }
    pub fn paused(&self) -> bool {
        self.paused
    }
    pub fn finished(&self) -> bool {
        self.next >= self.samples.len()
    }
    pub fn len(&self) -> usize {
        self.samples.len()
    }
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    pub fn toggle_pause(&mut self) {
        self.paused = !self.paused;
    }
    /// Double or halve the speed (clamped to 1/8..64×).
    pub fn faster(&mut self) {
        self.speed = (self.speed * 2.0).min(MAX_SPEED);
    }
    pub fn slower(&mut self) {
        self.speed = (self.speed / 2.0).max(MIN_SPEED);
    }

    /// Jump to session time `t_s` (clamped to the recording). The caller
    /// should rebuild its charts from `history`.
    pub fn seek(&mut self, t_s: f64) {
        let t = if t_s.is_finite() {
            t_s.clamp(self.start_s(), self.end_s())
        } else {
            self.position_s
        };
        self.position_s = t;
        self.next = self.samples.partition_point(|s| s.t_s <= t);
        self.next_event = self.events.partition_point(|e| e.t_s <= t);
    }
    pub fn seek_by(&mut self, dt_s: f64) {
        self.seek(self.position_s + dt_s);
    }

    /// Advance by `wall_dt_s` of wall-clock time at the current speed and
    /// return the samples that became due (none while paused).
    pub fn advance(&mut self, wall_dt_s: f64) -> &[Sample] {
        self.play(wall_dt_s).samples
    }

    /// Like `advance`, with the recorded events that became due as well.
    pub fn play(&mut self, wall_dt_s: f64) -> Played<'_> {
        if self.paused || !(wall_dt_s.is_finite() && wall_dt_s > 0.0) {
            return Played {
                samples: &[],
                events: &[],
            };
        }
        self.position_s = (self.position_s + wall_dt_s * self.speed).min(self.end_s());
        let pos = self.position_s;
        let from = self.next;
        let to = from + self.samples[from..].partition_point(|s| s.t_s <= pos);
        self.next = to;
        let e_from = self.next_event;
        let e_to = e_from + self.events[e_from..].partition_point(|e| e.t_s <= pos);
        self.next_event = e_to;
        Played {
            samples: &self.samples[from..to],
            events: &self.events[e_from..e_to],
        }
    }

    /// Every recorded event, in time order.
    pub fn events(&self) -> &[ReplayEvent] {
        &self.events
    }

    /// The recorded samples in the `span_s` before the playback position.
    pub fn history(&self, span_s: f64) -> &[Sample] {
        let lo = self
            .samples
            .partition_point(|s| s.t_s < self.position_s - span_s);
        &self.samples[lo..self.next.max(lo)]
    }
}

/// The console's events from a manifest's `extra.events` (see
/// `tui::runlog`): `{"trip": Trip}`, `{"ball": BallEvent}` and
/// `{"refused": reason, "t_s": t}`. An entry that cannot be read, or a
/// refusal without a time (older recordings), is skipped with a note.
fn recorded_events(extra: &Value, manifest: &Path, notes: &mut Vec<String>) -> Vec<ReplayEvent> {
    let Some(list) = extra.get("events") else {
        return Vec::new();
    };
    let Some(list) = list.as_array() else {
        notes.push(format!(
            "{}: extra.events is not a list: no events replayed",
            manifest.display()
        ));
        return Vec::new();
    };
    let mut events = Vec::with_capacity(list.len());
    let mut skipped = Vec::new();
    for (i, v) in list.iter().enumerate() {
        match parse_event(v) {
            Ok(e) => events.push(e),
            Err(why) => skipped.push(format!("[{i}] {why}")),
        }
    }
    if !skipped.is_empty() {
        let shown: Vec<&str> = skipped.iter().take(3).map(String::as_str).collect();
        notes.push(format!(
            "{}: {} recorded event(s) skipped: {}{}",
            manifest.display(),
            skipped.len(),
            shown.join("; "),
            if skipped.len() > shown.len() {
                "; …"
            } else {
                ""
            }
        ));
    }
    // Stable: events recorded at the same time keep their order.
    events.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    events
}

fn parse_event(v: &Value) -> Result<ReplayEvent, EventError> {
    let finite = |t: f64| {
        if t.is_finite() {
            Ok(t)
        } else {
            Err(EventError::TimeNotFinite(t))
        }
    };
    if let Some(trip) = v.get("trip") {
        let trip: Trip = serde_json::from_value(trip.clone()).map_err(EventError::Trip)?;
        return Ok(ReplayEvent {
            t_s: finite(trip.t_s)?,
            telemetry: Telemetry::Trip(trip),
        });
    }
    if let Some(ball) = v.get("ball") {
        let ball: BallEvent = serde_json::from_value(ball.clone()).map_err(EventError::Ball)?;
        let t = ball.t_s();
        return Ok(ReplayEvent {
            t_s: finite(t)?,
            telemetry: Telemetry::Ball(ball),
        });
    }
    if let Some(reason) = v.get("refused") {
        let reason = reason
            .as_str()
            .ok_or(EventError::RefusalNotText)?
            .to_string();
        let t = v
            .get("t_s")
            .and_then(Value::as_f64)
            .ok_or(EventError::RefusalNoTime)?;
        return Ok(ReplayEvent {
            t_s: finite(t)?,
            telemetry: Telemetry::Refused {
                reason: crate::rig::RigRefusal::Recorded(reason),
            },
        });
    }
    Err(EventError::Unknown)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::runlog::{ManifestInfo, RunLog, RunStatus};

    fn session(dir: &Path, n: usize) -> std::path::PathBuf {
        let cols = CONSOLE_COLUMNS;
        let mut log = RunLog::create(dir, "console", &cols, ManifestInfo::default()).unwrap();
        for k in 0..n {
            let t = k as f64 * 0.01;
            log.row(&[
                t,
                t.sin(),
                0.5,
                t.cos(),
                0.0,
                t.sin(),
                0.5,
                0.1,
                0.2,
                1.0,
                2.0,
                1.0,
            ])
            .unwrap();
        }
        log.finish(RunStatus::Completed).unwrap()
    }

    #[test]
    fn plays_at_speed_pauses_and_seeks() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = session(tmp.path(), 1001);
        let mut r = Replay::load(&dir).unwrap();
        assert!((r.duration_s() - 10.0).abs() < 1e-9);
        // 1 s of wall time at 1x delivers ~100 samples
        let n = r.advance(1.0).len();
        assert!((99..=101).contains(&n), "{n}");
        r.faster();
        r.faster();
        assert_eq!(r.speed(), 4.0);
        let n = r.advance(0.5).len();
        assert!((199..=201).contains(&n), "{n}");
        r.toggle_pause();
        assert!(r.advance(1.0).is_empty());
        r.toggle_pause();
        r.seek(8.0);
        assert!((r.position_s() - 8.0).abs() < 1e-9);
        assert!(r.history(1.0).len() >= 99);
        let s = r.advance(0.1);
        assert!(s.first().unwrap().t_s > 8.0);
        r.seek(1e9);
        assert!(r.finished());
        r.seek_by(-100.0);
        assert_eq!(r.position_s(), 0.0);
        let first = r.advance(0.005);
        assert!(first.iter().all(|s| s.armed && s.voltage_v == [1.0, 2.0]));
    }

    #[test]
    fn a_run_without_the_columns_is_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let mut log = RunLog::create(
            tmp.path(),
            "sweep",
            &["voltage_v", "torque_nm"],
            ManifestInfo::default(),
        )
        .unwrap();
        log.row(&[1.0, 2.0]).unwrap();
        let dir = log.finish(RunStatus::Completed).unwrap();
        let e = Replay::load(&dir).unwrap_err();
        assert!(
            e.to_string().contains("t_s") || e.to_string().contains("pan_rad"),
            "{e}"
        );
    }

    #[test]
    fn recorded_events_play_at_their_times_and_bad_ones_are_noted() {
        use crate::rig::{AxisId, TripReason};
        let tmp = tempfile::tempdir().unwrap();
        let cols = [
            "t_s",
            "pan_rad",
            "tilt_rad",
            "pan_vel_rad_s",
            "tilt_vel_rad_s",
        ];
        let cols: Vec<&str> = cols
            .iter()
            .copied()
            .chain(NEEDED[5..].iter().copied())
            .collect();
        let mut log =
            RunLog::create(tmp.path(), "console", &cols, ManifestInfo::default()).unwrap();
        for k in 0..301 {
            let mut row = vec![0.0; cols.len()];
            row[0] = 10.0 + k as f64 * 0.01;
            log.row(&row).unwrap();
        }
        let trip = Trip {
            reason: TripReason::VelocityLimit,
            axis: Some(AxisId::Tilt),
            t_s: 12.5,
            value: 31.0,
        };
        let ball = BallEvent::Launched { t_s: 11.0 };
        log.set_extra(
            "events",
            serde_json::json!([
                {"trip": trip},
                {"ball": ball},
                {"refused": "arming while latched", "t_s": 11.5},
                {"refused": "no time"},
                {"mystery": 1},
            ]),
        );
        let dir = log.finish(RunStatus::Completed).unwrap();
        let mut r = Replay::load(&dir).unwrap();
        assert_eq!(r.events().len(), 3);
        assert!(
            r.notes
                .iter()
                .any(|n| n.contains("2 recorded event(s) skipped")),
            "{:?}",
            r.notes
        );
        let p = r.play(1.2);
        assert_eq!(p.events.len(), 1, "{:?}", p.events);
        assert!(matches!(p.events[0].telemetry, Telemetry::Ball(_)));
        let p = r.play(0.5);
        assert!(matches!(
            &p.events[0].telemetry,
            Telemetry::Refused { reason } if reason.to_string() == "arming while latched"
        ));
        // A seek past an event skips it; a seek back delivers it again.
        r.seek(12.6);
        assert!(r.play(0.1).events.is_empty());
        r.seek(12.0);
        let p = r.play(1.0);
        assert_eq!(p.events.len(), 1);
        assert_eq!(p.events[0].telemetry, Telemetry::Trip(trip));
    }

    #[test]
    fn a_clock_that_goes_backwards_names_the_line_and_an_empty_run_is_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let mut log =
            RunLog::create(tmp.path(), "console", &NEEDED, ManifestInfo::default()).unwrap();
        for t in [0.0, 0.01, 0.005] {
            let mut row = [0.0; NEEDED.len()];
            row[0] = t;
            log.row(&row).unwrap();
        }
        let dir = log.finish(RunStatus::Completed).unwrap();
        let e = Replay::load(&dir).unwrap_err().to_string();
        assert!(e.contains("data.csv:4: t_s goes backwards"), "{e}");

        let log = RunLog::create(tmp.path(), "console", &NEEDED, ManifestInfo::default()).unwrap();
        let dir = log.finish(RunStatus::Completed).unwrap();
        let e = Replay::load(&dir).unwrap_err().to_string();
        assert!(e.contains("no samples to play"), "{e}");
    }
}
