//! The loop thread's two paces: lock-step to the host's grants (simulated
//! time) and absolute wall-clock deadlines with period-error statistics,
//! overrun counting and an outbox that never drops events.

use super::state::{take_estop, LoopState};
use super::{Msg, Shared, BATCH};
use crate::rig::{Sample, Telemetry};
use crossbeam_channel::{Receiver, Sender, TrySendError};
use std::collections::VecDeque;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Period error statistics without allocation: a 1 µs histogram to 20 ms.
struct PeriodStats {
    buckets: Vec<u32>,
    max_us: f64,
    count: u64,
    overruns: u64,
    skipped: u64,
    first: Option<Instant>,
    last: Option<Instant>,
    first_index: u64,
    last_index: u64,
}

impl PeriodStats {
    fn new() -> Self {
        Self {
            buckets: vec![0; 20_001],
            max_us: 0.0,
            count: 0,
            overruns: 0,
            skipped: 0,
            first: None,
            last: None,
            first_index: 0,
            last_index: 0,
        }
    }
    #[inline]
    fn record(&mut self, err_us: f64, now: Instant, grid_index: u64) {
        if self.first.is_none() {
            self.first_index = grid_index;
        }
        self.last_index = grid_index;
        let b = (err_us.max(0.0) as usize).min(self.buckets.len() - 1);
        self.buckets[b] += 1;
        self.max_us = self.max_us.max(err_us);
        self.count += 1;
        if self.first.is_none() {
            self.first = Some(now);
        }
        self.last = Some(now);
    }
    fn percentile(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let target = (q * self.count as f64).ceil() as u64;
        let mut acc = 0u64;
        for (i, &c) in self.buckets.iter().enumerate() {
            acc += c as u64;
            if acc >= target {
                return i as f64;
            }
        }
        (self.buckets.len() - 1) as f64
    }
}

fn update_health(
    shared: &Arc<Mutex<Shared>>,
    w: &LoopState,
    dropped: u64,
    stats: Option<&PeriodStats>,
) {
    if let Ok(mut s) = shared.try_lock() {
        let h = &mut s.health;
        h.t_s = w.t_s;
        h.armed = w.servo.armed();
        h.tripped = w.servo.latched();
        h.steps = w.steps;
        h.telemetry_dropped = dropped;
        if let Some(st) = stats {
            h.period_error_p50_us = st.percentile(0.5);
            h.period_error_p99_us = st.percentile(0.99);
            h.period_error_max_us = st.max_us;
            h.overruns = st.overruns;
            h.skipped_periods = st.skipped;
            if let (Some(a), Some(b)) = (st.first, st.last) {
                let span = b.duration_since(a).as_secs_f64();
                if st.count > 1 && span > 0.0 {
                    h.servo_rate_hz = (st.count - 1) as f64 / span;
                    let periods = st.last_index.saturating_sub(st.first_index);
                    if periods > 0 {
                        h.mean_period_us = span * 1e6 / periods as f64;
                    }
                }
            }
        } else {
            h.servo_rate_hz = 1.0 / w.period_s;
        }
    }
}

/// Lock-step (simulated time): run to each grant as fast as possible; the
/// telemetry sends block rather than drop, since no deadline is at stake.
pub(super) fn run_lockstep(
    mut w: LoopState,
    rx: Receiver<Msg>,
    tx: Sender<Telemetry>,
    shared: Arc<Mutex<Shared>>,
    estop: Arc<AtomicBool>,
) {
    let mut batch: Vec<Sample> = Vec::with_capacity(BATCH);
    let mut until = 0.0f64;
    let mut alive = true;
    let mut reported = true;
    let half = w.period_s * 0.5;
    loop {
        // Drain commands; block for the next message once the grant is reached.
        let msg = if w.t_s + half >= until {
            if !reported {
                if !batch.is_empty()
                    && tx
                        .send(Telemetry::Samples(std::mem::replace(
                            &mut batch,
                            Vec::with_capacity(BATCH),
                        )))
                        .is_err()
                {
                    return;
                }
                update_health(&shared, &w, 0, None);
                if tx.send(Telemetry::Reached { t_s: w.t_s }).is_err() {
                    return;
                }
                reported = true;
            }
            match rx.recv() {
                Ok(m) => Some(m),
                Err(_) => return,
            }
        } else {
            rx.try_recv().ok()
        };
        match msg {
            Some(Msg::Shutdown) => return,
            Some(Msg::RunUntil { t_s, alive: a }) => {
                until = t_s;
                alive = a;
                reported = false;
                continue;
            }
            Some(Msg::Cmd(c)) => {
                if let Some(t) = w.apply(c) {
                    if tx.send(t).is_err() {
                        return;
                    }
                }
                continue;
            }
            None => {}
        }
        if let Some(t) = take_estop(&estop, &mut w) {
            if tx.send(t).is_err() {
                return;
            }
        }
        // A host waiting on its grant is alive; a silent grant is a hung host.
        if alive {
            w.servo.heartbeat();
        }
        let out = w.step();
        batch.push(out.sample);
        if let Some(t) = out.trip {
            if tx.send(Telemetry::Trip(t)).is_err() {
                return;
            }
        }
        if batch.len() >= BATCH
            && tx
                .send(Telemetry::Samples(std::mem::replace(
                    &mut batch,
                    Vec::with_capacity(BATCH),
                )))
                .is_err()
        {
            return;
        }
    }
}

/// Events (trips, refusals, ball events) are never dropped: when the channel
/// is full they wait here and go out before the next samples.
struct Outbox {
    pending: VecDeque<Telemetry>,
    dropped_samples: u64,
}

impl Outbox {
    /// Flush waiting events; false when the host is gone.
    fn flush(&mut self, tx: &Sender<Telemetry>) -> bool {
        while let Some(t) = self.pending.pop_front() {
            match tx.try_send(t) {
                Ok(()) => {}
                Err(TrySendError::Full(t)) => {
                    self.pending.push_front(t);
                    return true;
                }
                Err(TrySendError::Disconnected(_)) => return false,
            }
        }
        true
    }
    fn event(&mut self, t: Telemetry, tx: &Sender<Telemetry>) -> bool {
        self.pending.push_back(t);
        self.flush(tx)
    }
    fn samples(&mut self, s: Vec<Sample>, tx: &Sender<Telemetry>) -> bool {
        if !self.flush(tx) {
            return false;
        }
        if !self.pending.is_empty() {
            self.dropped_samples += 1;
            return true;
        }
        match tx.try_send(Telemetry::Samples(s)) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => {
                self.dropped_samples += 1;
                true
            }
            Err(TrySendError::Disconnected(_)) => false,
        }
    }
}

fn set_timer_slack_ns(ns: u64) {
    // Linux: the default 50 µs timer slack would dominate the period error.
    #[cfg(target_os = "linux")]
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0);
    }
    #[cfg(not(target_os = "linux"))]
    let _ = ns;
}

/// Wall-clock pace: absolute deadlines t0 + n·period (no drift); sleep until
/// shortly before each, spin the rest; an overrun of a whole period is
/// counted and its loop updates skipped (the plant runs on with the torque held).
pub(super) fn run_realtime(
    mut w: LoopState,
    rx: Receiver<Msg>,
    tx: Sender<Telemetry>,
    shared: Arc<Mutex<Shared>>,
    estop: Arc<AtomicBool>,
) {
    set_timer_slack_ns(1_000);
    let period = Duration::from_secs_f64(w.period_s);
    let spin = Duration::from_micros(60);
    let mut stats = PeriodStats::new();
    let mut out_box = Outbox {
        pending: VecDeque::new(),
        dropped_samples: 0,
    };
    let mut batch: Vec<Sample> = Vec::with_capacity(BATCH);
    let t0 = Instant::now();
    let mut n: u32 = 0;
    loop {
        n = n.wrapping_add(1);
        let deadline = t0 + period * n;
        // Spin the last stretch only while armed: a disarmed rig has no
        // torque to time, and an idle console should not burn a core.
        let armed = w.servo.armed();
        let margin = if armed { spin } else { Duration::ZERO };
        let now = Instant::now();
        if deadline > now + margin {
            std::thread::sleep(deadline - now - margin);
        }
        while armed && Instant::now() < deadline {
            std::hint::spin_loop();
        }
        let woke = Instant::now();
        let late = woke.duration_since(deadline);
        if late >= period {
            // Overrun: the missed periods ran with the voltage held (the
            // amplifiers do not wait for the loop); catch up on them with the
            // safety checks only, not a burst of control updates.
            let missed = (late.as_nanos() / period.as_nanos()) as u32;
            if armed {
                stats.overruns += 1;
                stats.skipped += missed as u64;
            }
            for _ in 0..missed {
                if let Some(t) = w.step_missed() {
                    if !out_box.event(Telemetry::Trip(t), &tx) {
                        return;
                    }
                }
            }
            n = n.wrapping_add(missed);
        }
        // Period error is what matters while the loop drives the rig.
        if armed {
            stats.record(late.as_secs_f64() * 1e6, woke, n as u64);
        }
        if let Some(t) = take_estop(&estop, &mut w) {
            if !out_box.event(t, &tx) {
                return;
            }
        }
        while let Ok(m) = rx.try_recv() {
            match m {
                Msg::Shutdown => return,
                Msg::RunUntil { .. } => w.servo.heartbeat(),
                Msg::Cmd(c) => {
                    if let Some(t) = w.apply(c) {
                        if !out_box.event(t, &tx) {
                            return;
                        }
                    }
                }
            }
        }
        let out = w.step();
        batch.push(out.sample);
        if let Some(t) = out.trip {
            if !out_box.event(Telemetry::Trip(t), &tx) {
                return;
            }
        }
        if batch.len() >= BATCH {
            let full = std::mem::replace(&mut batch, Vec::with_capacity(BATCH));
            if !out_box.samples(full, &tx) {
                return;
            }
            if w.steps % 100 < BATCH as u64 {
                update_health(&shared, &w, out_box.dropped_samples, Some(&stats));
            }
        }
    }
}
