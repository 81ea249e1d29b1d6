//! Replay of a recorded console session: the samples of its run log played
//! back at a chosen speed, with pause and seek, as the console's panes would
//! have received them from the rig. Pure: the caller supplies wall-clock time.

use super::runlog::RunData;
use super::ExportError;
use crate::rig::{AxisMode, Sample};
use std::path::Path;

/// Columns a console session records (see `tui::runlog`).
const NEEDED: [&str; 9] = [
    "t_s",
    "pan_rad",
    "tilt_rad",
    "pan_vel_rad_s",
    "tilt_vel_rad_s",
    "pan_ref_rad",
    "tilt_ref_rad",
    "pan_torque_nm",
    "tilt_torque_nm",
];

pub const MIN_SPEED: f64 = 0.125;
pub const MAX_SPEED: f64 = 64.0;

/// A session being played back.
#[derive(Debug, Clone)]
pub struct Replay {
    samples: Vec<Sample>,
    /// Playback position in session time, seconds.
    position_s: f64,
    speed: f64,
    paused: bool,
    /// Index of the first sample not yet delivered.
    next: usize,
    pub source: String,
}

impl Replay {
    /// Load a recorded run folder. Any run with the console's columns plays.
    pub fn load(dir: &Path) -> Result<Self, ExportError> {
        let data = RunData::load(dir)?;
        Self::from_data(&data)
    }

    pub fn from_data(data: &RunData) -> Result<Self, ExportError> {
        let mut cols = Vec::with_capacity(NEEDED.len());
        for name in NEEDED {
            match data.column(name) {
                Some(c) => cols.push(c),
                None => {
                    return Err(ExportError::MissingColumn {
                        kind: "replay".into(),
                        column: name.into(),
                        available: data.columns.join(", "),
                    })
                }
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
        Ok(Self {
            samples,
            position_s: start,
            speed: 1.0,
            paused: false,
            next: 0,
            source: data.dir.display().to_string(),
        })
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
    }
    pub fn seek_by(&mut self, dt_s: f64) {
        self.seek(self.position_s + dt_s);
    }

    /// Advance by `wall_dt_s` of wall-clock time at the current speed and
    /// return the samples that became due (none while paused).
    pub fn advance(&mut self, wall_dt_s: f64) -> &[Sample] {
        if self.paused || !(wall_dt_s.is_finite() && wall_dt_s > 0.0) {
            return &[];
        }
        self.position_s = (self.position_s + wall_dt_s * self.speed).min(self.end_s());
        let from = self.next;
        let to = from + self.samples[from..].partition_point(|s| s.t_s <= self.position_s);
        self.next = to;
        &self.samples[from..to]
    }

    /// The recorded samples in the `span_s` before the playback position.
    pub fn history(&self, span_s: f64) -> &[Sample] {
        let lo = self
            .samples
            .partition_point(|s| s.t_s < self.position_s - span_s);
        &self.samples[lo..self.next.max(lo)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::runlog::{ManifestInfo, RunLog, RunStatus};

    fn session(dir: &Path, n: usize) -> std::path::PathBuf {
        let cols = [
            "t_s",
            "pan_rad",
            "tilt_rad",
            "pan_vel_rad_s",
            "tilt_vel_rad_s",
            "pan_ref_rad",
            "tilt_ref_rad",
            "pan_torque_nm",
            "tilt_torque_nm",
            "pan_voltage_v",
            "tilt_voltage_v",
            "armed",
        ];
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
}
