//! A closed-loop run recorded as it goes: the run log is created before
//! anything moves (its manifest's start is the run's real start), the rig's
//! raw telemetry goes to `telemetry.csv` from the first period (decimated,
//! the rate in the manifest's `extra.telemetry`), and the run's rows go to
//! `data.csv`, each batch the rig delivers handed to the OS in one write, so
//! a killed run leaves what happened up to the kill.

use super::super::{maybe_plot, start_log, CmdResult, Ctx, Output};
use crate::cli::report::RunFiles;
use anyhow::{bail, Context};
use ballstriker::export::runlog::{RunLog, RunStatus};
use ballstriker::export::telemetry::{TelemetryLog, TELEMETRY_FILE};
use ballstriker::rig::{AxisId, Command, LinkFailure, Rig, Sample, Telemetry, Trip};
use ballstriker::sim::rig::samples;
use serde_json::{json, Value};
use std::fs::File;
use std::path::{Path, PathBuf};

/// One sample in ten: 100 Hz from the 1 kHz loop (as the friction sweep).
pub const TELEMETRY_DECIMATION: u64 = 10;

/// A run stopped by a signal (the rig already disarmed, the periods that
/// show it recorded).
#[derive(Debug)]
pub struct Interrupted {
    pub signal: i32,
    pub trips: Vec<Trip>,
}

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "interrupted by {}: the rig was disarmed at zero torque",
            ballstriker::signals::name(self.signal)
        )
    }
}

impl std::error::Error for Interrupted {}

/// A batch of samples from the rig: while running, or the periods after a
/// signal's disarm.
pub enum Batch<'a> {
    Run(&'a [Sample]),
    Disarm(&'a [Sample]),
}

/// Send `cmds`, then let `duration_s` of rig time pass in chunks, handing
/// each chunk's samples to `on` and collecting trips. Commands the rig
/// refuses are errors (after their chunk is handed on). With
/// `watch_signals`, a pending signal disarms the rig, hands on the periods
/// that show it, and ends the run with [`Interrupted`].
pub fn run_phase(
    rig: &mut dyn Rig,
    cmds: Vec<Command>,
    duration_s: f64,
    watch_signals: bool,
    mut on: impl FnMut(Batch<'_>) -> anyhow::Result<()>,
) -> anyhow::Result<Vec<Trip>> {
    for c in cmds {
        rig.send(c)?;
    }
    let mut trips = Vec::new();
    let mut left = duration_s;
    // At wall-clock pace a signal is noticed within a 20 ms chunk.
    let step = if rig.is_realtime() { 0.02 } else { 0.1 };
    let mut batch = Vec::new();
    while left > 1e-9 {
        if let (true, Some(sig)) = (watch_signals, ballstriker::signals::pending()) {
            // Zero torque and disarm first (the loop applies it at its next
            // period), then record the periods that show it.
            let _ = rig.send(Command::Disarm);
            let tel = rig.run_for(0.02)?;
            batch.clear();
            batch.extend(samples(&tel).copied());
            on(Batch::Disarm(&batch))?;
            return Err(Interrupted { signal: sig, trips }.into());
        }
        let chunk = left.min(step);
        let tel = rig.run_for(chunk)?;
        left -= chunk;
        let mut refused = None;
        let mut failed = None;
        for t in &tel {
            match t {
                Telemetry::Refused { reason } => {
                    refused.get_or_insert_with(|| reason.clone());
                }
                Telemetry::Trip(tr) => trips.push(*tr),
                Telemetry::Link(e) if e.is_failure() => {
                    failed.get_or_insert_with(|| e.clone());
                }
                _ => {}
            }
        }
        batch.clear();
        batch.extend(samples(&tel).copied());
        on(Batch::Run(&batch))?;
        // A failed link comes first: what the rig refused after it (a set
        // point once the host disarmed it) follows from it.
        if let Some(event) = failed {
            return Err(LinkFailure {
                event,
                run_s: duration_s - left,
                link: rig.health().link,
            }
            .into());
        }
        if let Some(reason) = refused {
            bail!("the rig refused: {reason}");
        }
    }
    Ok(trips)
}

/// Where a phase's time zero is, and so which of its samples are rows.
#[derive(Debug, Clone, Copy)]
pub enum Zero {
    /// At this rig time, from the phase's first sample.
    At(f64),
    /// At the first sample whose reference on the axis is this (the period
    /// the loop took a new set point); all the phase's samples from its
    /// first if none is.
    Reference(f64),
    /// None: a hold before the run is not logged, except the periods that
    /// show a signal's disarm.
    Hold,
}

/// What a row holds.
#[derive(Debug, Clone)]
pub enum RowKind {
    /// The run columns (`super::RUN_COLUMNS`).
    Run,
    /// Rig against model (`super::VALIDATION_COLUMNS`), sample by sample
    /// while the model has one.
    Validation { model: Vec<Sample> },
}

/// A phase's samples (kept: the metrics need them) and the rows they make.
#[derive(Debug)]
pub struct Rows {
    axis: AxisId,
    kind: RowKind,
    zero: Zero,
    /// Every sample of the phase so far.
    pub samples: Vec<Sample>,
    /// The first logged sample's index and time zero, once known.
    first: Option<(usize, f64)>,
    /// Samples up to here have been made rows (or skipped).
    done: usize,
}

impl Rows {
    pub fn new(axis: AxisId, kind: RowKind, zero: Zero) -> Self {
        Self {
            axis,
            kind,
            zero,
            samples: Vec::new(),
            first: None,
            done: 0,
        }
    }

    /// The samples from time zero, and time zero (the phase's first sample's
    /// time when it has not been found).
    pub fn logged(&self) -> (&[Sample], f64) {
        match self.first {
            Some((k, t0)) => (&self.samples[k..], t0),
            None => (&self.samples, self.samples.first().map_or(0.0, |s| s.t_s)),
        }
    }

    fn matches(&self, s: &Sample, target: f64) -> bool {
        // (A serial rig reports the reference in single precision.)
        (s.reference_rad[self.axis.index()] - target).abs() <= 1e-6 * target.abs().max(1.0)
    }

    /// Take a batch; the rows it completes.
    fn push(&mut self, batch: &[Sample]) -> Vec<Vec<f64>> {
        let from = self.samples.len();
        self.samples.extend_from_slice(batch);
        if self.first.is_none() {
            match self.zero {
                Zero::At(t0) if !self.samples.is_empty() => self.first = Some((0, t0)),
                Zero::Reference(target) => {
                    if let Some(k) = self.samples[from..]
                        .iter()
                        .position(|s| self.matches(s, target))
                    {
                        self.first = Some((from + k, self.samples[from + k].t_s));
                    }
                }
                _ => {}
            }
        }
        self.pending()
    }

    /// The phase ended (`disarm_from`: at a signal, the index of the first
    /// period after the disarm): fix time zero if it is still unknown, and
    /// return the rows left.
    fn end(&mut self, disarm_from: Option<usize>) -> Vec<Vec<f64>> {
        if self.first.is_none() {
            let k = match (self.zero, disarm_from) {
                (Zero::Hold, Some(k)) => Some(k),
                (Zero::Hold, None) => None,
                _ => Some(0),
            };
            if let Some(s) = k.and_then(|k| self.samples.get(k).map(|s| (k, s.t_s))) {
                self.first = Some(s);
            }
        }
        self.pending()
    }

    fn pending(&mut self) -> Vec<Vec<f64>> {
        let Some((k0, t0)) = self.first else {
            return Vec::new();
        };
        let i = self.axis.index();
        let mut out = Vec::new();
        for k in self.done.max(k0)..self.samples.len() {
            let s = &self.samples[k];
            match &self.kind {
                RowKind::Run => out.push(vec![
                    s.t_s - t0,
                    s.reference_rad[i],
                    s.position_rad[i],
                    s.velocity_est_rad_s[i],
                    s.reference_velocity_rad_s[i],
                    s.torque_nm[i],
                ]),
                RowKind::Validation { model } => {
                    if let Some(m) = model.get(k - k0) {
                        out.push(vec![
                            s.t_s - t0,
                            s.position_rad[i],
                            m.position_rad[i],
                            s.velocity_est_rad_s[i],
                            m.velocity_est_rad_s[i],
                        ]);
                    }
                }
            }
        }
        self.done = self.samples.len();
        out
    }
}

/// A run being recorded.
pub struct RunStream {
    kind: &'static str,
    log: RunLog,
    raw: TelemetryLog,
    /// `--csv`: the rows again, flushed per batch.
    csv: Option<(PathBuf, csv::Writer<File>)>,
    /// The last sample the rig sent (any phase).
    last: Option<Sample>,
}

impl RunStream {
    /// Create the run log (status "running", the telemetry's rate in
    /// `extra.telemetry`), its `telemetry.csv`, and the `--csv` copy.
    pub fn start(
        ctx: &Ctx,
        kind: &'static str,
        columns: &[&str],
        mut extra: Value,
        csv: Option<&Path>,
    ) -> anyhow::Result<Self> {
        let servo_rate_hz = 1.0 / ctx.profile.profile.servo.period_s;
        if !extra.is_object() {
            extra = json!({});
        }
        extra["realtime"] = json!(ctx.global.realtime);
        extra["seed"] = json!(ctx.seed());
        extra["telemetry"] = json!([TelemetryLog::describe(
            TELEMETRY_FILE,
            servo_rate_hz,
            TELEMETRY_DECIMATION
        )]);
        let csv = match csv {
            Some(path) => {
                let mut w = csv::Writer::from_path(path)
                    .with_context(|| format!("{}: cannot write", path.display()))?;
                w.write_record(columns)?;
                w.flush()
                    .with_context(|| format!("{}: cannot write", path.display()))?;
                Some((path.to_path_buf(), w))
            }
            None => None,
        };
        let log = start_log(ctx, kind, columns, extra)?;
        let raw = TelemetryLog::create(log.dir(), TELEMETRY_FILE, TELEMETRY_DECIMATION)?;
        Ok(Self {
            kind,
            log,
            raw,
            csv,
            last: None,
        })
    }

    fn write(&mut self, rows: &[Vec<f64>]) -> anyhow::Result<()> {
        if rows.is_empty() {
            return Ok(());
        }
        self.log.rows_batch(rows)?;
        if let Some((path, w)) = &mut self.csv {
            for r in rows {
                w.write_record(r.iter().map(|v| v.to_string()))?;
            }
            w.flush()
                .with_context(|| format!("{}: cannot write", path.display()))?;
        }
        Ok(())
    }

    fn take(&mut self, rows: &mut Rows, b: Batch<'_>) -> anyhow::Result<()> {
        let (batch, disarm) = match b {
            Batch::Run(s) => (s, false),
            Batch::Disarm(s) => (s, true),
        };
        self.raw.samples(batch)?;
        if let Some(s) = batch.last() {
            self.last = Some(*s);
        }
        let from = rows.samples.len();
        let mut out = rows.push(batch);
        if disarm {
            out.extend(rows.end(Some(from)));
        }
        self.write(&out)
    }

    /// Run one phase on the rig (see [`run_phase`]), recording it as it goes.
    pub fn run(
        &mut self,
        rig: &mut dyn Rig,
        cmds: Vec<Command>,
        duration_s: f64,
        rows: &mut Rows,
    ) -> anyhow::Result<Vec<Trip>> {
        let trips = run_phase(rig, cmds, duration_s, true, |b| self.take(rows, b))?;
        let left = rows.end(None);
        self.write(&left)?;
        Ok(trips)
    }

    /// Finish the run with a typed report as its result; returns where it
    /// was written (the report's `log` and `plot`).
    pub fn complete_report<R: serde::Serialize>(
        self,
        ctx: &Ctx,
        plot_kind: &str,
        report: &R,
    ) -> anyhow::Result<RunFiles> {
        self.record(ctx, plot_kind, serde_json::to_value(report)?)
    }

    fn record(self, ctx: &Ctx, plot_kind: &str, result: Value) -> anyhow::Result<RunFiles> {
        let mut log = self.log;
        log.set_result(result);
        let dir = log.finish(RunStatus::Completed)?;
        Ok(RunFiles {
            log: dir.display().to_string(),
            plot: maybe_plot(ctx, &dir, plot_kind)?,
        })
    }

    /// A phase ended with `e`: a signal's interruption is finalised as
    /// interrupted and reported with the signal's exit status; a failed
    /// link as failed, reported with exit status 1 (the run failed: the
    /// rig refused nothing, the input was fine); any other error is
    /// recorded as the run's failure and returned.
    pub fn stopped(self, e: anyhow::Error) -> CmdResult {
        let mut log = self.log;
        if let Some(f) = e.downcast_ref::<LinkFailure>() {
            let reason = f.to_string();
            let result = json!({
                "ok": false,
                "failed": reason,
                "rows": log.rows(),
                "telemetry_rows": self.raw.rows(),
                "link": f.link,
                "last_torque_nm": self.last.map(|s| s.torque_nm),
                "last_armed": self.last.map(|s| s.armed),
            });
            log.set_result(result.clone());
            let dir = log.finish(RunStatus::Failed {
                reason: reason.clone(),
            })?;
            let mut result = result;
            result["log"] = json!(dir.display().to_string());
            let out = Output::new(
                result,
                format!("{}: failed: {reason}; log {}", self.kind, dir.display()),
            );
            return Ok(out.failed());
        }
        let Some(int) = e.downcast_ref::<Interrupted>() else {
            let _ = log.finish(RunStatus::Failed {
                reason: format!("{e:#}"),
            });
            return Err(e);
        };
        let reason = int.to_string();
        let result = json!({
            "ok": false,
            "interrupted": ballstriker::signals::name(int.signal),
            "rows": log.rows(),
            "telemetry_rows": self.raw.rows(),
            "trips": crate::cli::report::TripReport::list(&int.trips),
            "last_torque_nm": self.last.map(|s| s.torque_nm),
            "last_armed": self.last.map(|s| s.armed),
        });
        log.set_result(result.clone());
        let dir = log.finish(RunStatus::Interrupted {
            reason: reason.clone(),
        })?;
        let mut result = result;
        result["log"] = json!(dir.display().to_string());
        let mut out = Output::new(
            result,
            format!("{}: {reason}; log {}", self.kind, dir.display()),
        );
        out.status = ballstriker::signals::exit_status(int.signal);
        Ok(out)
    }
}
