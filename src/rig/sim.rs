//! The simulated rig, the embedded default: the servo loop and the plant model
//! (pan-tilt dynamics, encoders with noise, launcher, ball flight and paddle
//! contact) in one thread. In simulated time (the default) the thread runs in
//! lock-step with the host's grants, as fast as the CPU allows and
//! deterministic for a seed; at wall-clock pace it keeps absolute 1 kHz
//! deadlines, measures its period error, and counts and skips overruns.

use super::{BallEvent, Command, Health, Rig, RigError, Sample, Telemetry, Trip};
use crate::control::lqg::PanLqg;
use crate::control::servo::{ServoConfig, ServoLoop};
use crate::model::ball::BallModel;
use crate::model::dynamics::{JointState, PanTiltModel};
use crate::model::impact::ImpactModel;
use crate::profile::Profile;
use crate::rig::GainSet;
use crossbeam_channel::{bounded, Receiver, Sender, TrySendError};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How to run the simulated rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    pub realtime: bool,
    pub seed: u64,
    /// Start pose (pan, tilt), rad.
    pub start_rad: [f64; 2],
}

impl SimOptions {
    pub fn simulated(seed: u64) -> Self {
        Self {
            realtime: false,
            seed,
            start_rad: [0.0, 0.0],
        }
    }
    pub fn realtime(seed: u64) -> Self {
        Self {
            realtime: true,
            ..Self::simulated(seed)
        }
    }
}

/// Samples per telemetry batch (10 ms at 1 kHz).
pub const BATCH: usize = 10;
const TELEMETRY_CAPACITY: usize = 1024;
const COMMAND_CAPACITY: usize = 256;

enum Msg {
    Cmd(Command),
    RunUntil(f64),
    Shutdown,
}

/// Design the pan LQG at a tilt (allocates; runs between loop steps).
pub fn design_lqg(
    model: &PanTiltModel,
    p: &Profile,
    gains: &GainSet,
    tilt_rad: f64,
) -> Option<PanLqg> {
    try_design_lqg(model, p, gains, tilt_rad).ok()
}

/// As `design_lqg`, keeping the reason a design failed.
pub fn try_design_lqg(
    model: &PanTiltModel,
    p: &Profile,
    gains: &GainSet,
    tilt_rad: f64,
) -> Result<PanLqg, crate::control::lqg::ControlError> {
    PanLqg::design(
        model,
        tilt_rad,
        &gains.lqr_pan,
        &gains.kalman_pan,
        p.servo.period_s,
    )
}

/// A ball in flight, in the pan frame: x, y horizontal, z up from the launch point.
#[derive(Debug, Clone, Copy)]
struct BallSim {
    position_m: Vector3<f64>,
    velocity_mps: Vector3<f64>,
    struck: bool,
    crossed_zone: bool,
    last_face_distance_m: f64,
}

/// The plant side: dynamics, encoders, launcher and ball.
struct Plant {
    model: PanTiltModel,
    state: JointState,
    ball_model: BallModel,
    impact: ImpactModel,
    rng: ChaCha8Rng,
    encoder_noise: Option<Normal<f64>>,
    ball: Option<BallSim>,
    p: Profile,
}

impl Plant {
    fn encoder(&mut self) -> [i64; 2] {
        let mut c = [0i64; 2];
        for (i, ci) in c.iter_mut().enumerate() {
            let mut x = self.state.position_rad[i] / self.model.rad_per_count[i];
            if let Some(n) = &self.encoder_noise {
                x += n.sample(&mut self.rng);
            }
            *ci = x.floor() as i64;
        }
        c
    }

    fn launch(&mut self, t_s: f64, speed: Option<f64>) -> BallEvent {
        let l = &self.p.launcher;
        let speed_mps = speed.unwrap_or_else(|| {
            let n = Normal::new(l.speed_mean_mps, l.speed_sigma_mps.max(1e-12))
                .expect("sigma is positive");
            n.sample(&mut self.rng).max(0.1)
        });
        let tilt = if l.angle_sigma_rad > 0.0 {
            Normal::new(0.0, l.angle_sigma_rad)
                .expect("sigma is positive")
                .sample(&mut self.rng)
                .abs()
        } else {
            0.0
        };
        let azimuth = self.rng.random_range(0.0..std::f64::consts::TAU);
        let r = self.p.paddle.radius_from_pan_axis_m;
        let a = self.p.strike.pan_strike_angle_rad;
        let dir = Vector3::new(
            tilt.sin() * azimuth.cos(),
            tilt.sin() * azimuth.sin(),
            tilt.cos(),
        );
        self.ball = Some(BallSim {
            position_m: Vector3::new(r * a.cos(), r * a.sin(), 0.0),
            velocity_mps: dir * speed_mps,
            struck: false,
            crossed_zone: false,
            last_face_distance_m: f64::INFINITY,
        });
        BallEvent::Launched {
            t_s,
            speed_mps,
            tilt_from_vertical_rad: tilt,
            azimuth_rad: azimuth,
        }
    }

    fn ball_accel(&self, v: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, -self.ball_model.gravity_mps2)
            - v * (self.ball_model.k_per_m * v.norm())
    }

    /// Advance the ball one step; report what happened to it.
    fn step_ball(&mut self, t_s: f64, dt: f64) -> Option<BallEvent> {
        let mut b = self.ball?;
        // RK4 on (position, velocity).
        let (p0, v0) = (b.position_m, b.velocity_mps);
        let k1v = self.ball_accel(&v0);
        let k2v = self.ball_accel(&(v0 + k1v * (dt / 2.0)));
        let k3v = self.ball_accel(&(v0 + k2v * (dt / 2.0)));
        let k4v = self.ball_accel(&(v0 + k3v * dt));
        let k2p = v0 + k1v * (dt / 2.0);
        let k3p = v0 + k2v * (dt / 2.0);
        let k4p = v0 + k3v * dt;
        b.position_m = p0 + (v0 + k2p * 2.0 + k3p * 2.0 + k4p) * (dt / 6.0);
        b.velocity_mps = v0 + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0);
        let mut event = None;
        let zone = self.p.strike.zone_height_m;
        if !b.crossed_zone
            && !b.struck
            && b.velocity_mps.z < 0.0
            && p0.z > zone
            && b.position_m.z <= zone
        {
            b.crossed_zone = true;
            event = Some(BallEvent::CrossedZone {
                t_s,
                speed_mps: b.velocity_mps.norm(),
            });
        }
        // Paddle contact: the face centre sits on the paddle circle at the
        // strike-zone height; its normal leans up from the swing direction by the tilt.
        if !b.struck {
            let (th1, th2) = (self.state.position_rad[0], self.state.position_rad[1]);
            let (w1, w2) = (self.state.velocity_rad_s[0], self.state.velocity_rad_s[1]);
            let r = self.p.paddle.radius_from_pan_axis_m;
            let centre = Vector3::new(r * th1.cos(), r * th1.sin(), zone);
            let tangent = Vector3::new(-th1.sin(), th1.cos(), 0.0);
            let normal = tangent * th2.cos() + Vector3::z() * th2.sin();
            let rel = b.position_m - centre;
            let d = rel.dot(&normal);
            let radius = self.p.ball.diameter_m / 2.0;
            let in_face = (rel - normal * d).norm() <= self.p.paddle.face_radius_m;
            if in_face && d <= radius && b.last_face_distance_m > radius {
                // Contact-point velocity: swing (ω1 × r) plus the face turning about the tilt axis.
                let paddle_v = tangent * (w1 * r)
                    + (Vector3::z() * th2.cos() - tangent * th2.sin()) * (w2 * d.max(0.0));
                if let Some(v_out) = self
                    .impact
                    .outgoing_velocity(b.velocity_mps, paddle_v, normal)
                {
                    b.velocity_mps = v_out;
                    b.struck = true;
                    event = Some(BallEvent::Struck {
                        t_s,
                        paddle_speed_mps: paddle_v.norm(),
                        ball_speed_mps: v_out.norm(),
                    });
                }
            }
            b.last_face_distance_m = if in_face { d } else { f64::INFINITY };
        }
        let floor = -self.p.launcher.height_above_floor_m;
        if b.position_m.z <= floor {
            let a = self.p.strike.pan_strike_angle_rad;
            let r = self.p.paddle.radius_from_pan_axis_m;
            let launch = Vector3::new(r * a.cos(), r * a.sin(), 0.0);
            let dxy = (b.position_m - launch).xy();
            self.ball = None;
            return Some(BallEvent::Landed {
                t_s,
                distance_m: dxy.norm(),
            });
        }
        self.ball = Some(b);
        event
    }
}

/// Everything the loop thread owns.
struct World {
    plant: Plant,
    servo: ServoLoop,
    gains: GainSet,
    /// Why the pan LQG could not be designed, if it could not.
    lqg_error: Option<String>,
    t_s: f64,
    steps: u64,
    torque_nm: [f64; 2],
}

/// The result of one period.
struct StepOut {
    sample: Sample,
    trip: Option<Trip>,
    ball: Option<BallEvent>,
}

impl World {
    fn new(p: &Profile, opts: &SimOptions) -> Self {
        let model = PanTiltModel::from_profile(p);
        let gains = GainSet::from_profile(p);
        let lqg = try_design_lqg(&model, p, &gains, p.control.tilt_setpoint_rad);
        let lqg_error = lqg.as_ref().err().map(|e| e.to_string());
        let servo = ServoLoop::new(ServoConfig::from_profile(p), &gains, lqg.ok());
        let noise = p.sim.encoder_noise_counts;
        let mut state = JointState::at(opts.start_rad[0], opts.start_rad[1]);
        state.stuck = [true, true];
        Self {
            plant: Plant {
                model,
                state,
                ball_model: BallModel::from_profile(p),
                impact: ImpactModel::from_profile(p),
                rng: ChaCha8Rng::seed_from_u64(opts.seed),
                encoder_noise: if noise > 0.0 {
                    Normal::new(0.0, noise).ok()
                } else {
                    None
                },
                ball: None,
                p: p.clone(),
            },
            servo,
            gains,
            lqg_error,
            t_s: 0.0,
            steps: 0,
            torque_nm: [0.0; 2],
        }
    }

    /// Apply a command between periods; returns telemetry to report.
    fn apply(&mut self, cmd: Command) -> Option<Telemetry> {
        match &cmd {
            Command::Launch { speed_mps } => {
                if let Some(s) = speed_mps {
                    if !(s.is_finite() && *s > 0.0) {
                        return Some(Telemetry::Refused {
                            reason: format!("launch speed must be positive, got {s}"),
                        });
                    }
                }
                let ev = self.plant.launch(self.t_s, *speed_mps);
                return Some(Telemetry::Ball(ev));
            }
            Command::SetGains(g) => {
                let tilt = self.plant.p.control.tilt_setpoint_rad;
                match PanLqg::design(
                    &self.plant.model,
                    tilt,
                    &g.lqr_pan,
                    &g.kalman_pan,
                    self.plant.p.servo.period_s,
                ) {
                    Ok(l) => {
                        self.gains = (**g).clone();
                        self.servo.set_pid_gains(g);
                        self.servo.set_lqg(Some(l));
                        self.lqg_error = None;
                    }
                    Err(e) => {
                        return Some(Telemetry::Refused {
                            reason: format!("gains refused: LQG design failed: {e}"),
                        })
                    }
                }
                return None;
            }
            Command::SetController {
                kind: crate::rig::ControllerKind::Lqg,
                ..
            } if self.servo.lqg().is_none() => {
                return Some(Telemetry::Refused {
                    reason: format!(
                        "no pan LQG: its design failed: {}",
                        self.lqg_error.as_deref().unwrap_or("unknown reason")
                    ),
                });
            }
            _ => {}
        }
        self.servo
            .apply(&cmd)
            .err()
            .map(|reason| Telemetry::Refused { reason })
    }

    /// One servo period: sample the encoders, run the loop, step the plant.
    #[inline]
    fn step(&mut self) -> StepOut {
        let dt = self.plant.p.servo.period_s;
        let counts = self.plant.encoder();
        let out = self.servo.step(self.t_s, counts);
        self.torque_nm = out.sample.torque_nm;
        self.plant
            .model
            .step(&mut self.plant.state, self.torque_nm, dt);
        let ball = self.plant.step_ball(self.t_s, dt);
        self.steps += 1;
        self.t_s = self.steps as f64 * dt;
        StepOut {
            sample: out.sample,
            trip: out.new_trip,
            ball,
        }
    }

    /// A period whose loop update was missed (real-time overrun): the plant
    /// runs on with the torque held, as an amplifier would.
    fn step_plant_only(&mut self) {
        let dt = self.plant.p.servo.period_s;
        self.plant
            .model
            .step(&mut self.plant.state, self.torque_nm, dt);
        let _ = self.plant.step_ball(self.t_s, dt);
        self.steps += 1;
        self.t_s = self.steps as f64 * dt;
    }
}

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

struct Shared {
    health: Health,
}

/// The simulated rig. Dropping it stops its thread.
pub struct SimRig {
    tx: Sender<Msg>,
    rx: Receiver<Telemetry>,
    shared: Arc<Mutex<Shared>>,
    realtime: bool,
    granted_s: f64,
    period_s: f64,
    thread: Option<JoinHandle<()>>,
}

impl SimRig {
    pub fn new(p: &Profile, opts: SimOptions) -> Result<SimRig, RigError> {
        let (tx, cmd_rx) = bounded::<Msg>(COMMAND_CAPACITY);
        let (tel_tx, rx) = bounded::<Telemetry>(TELEMETRY_CAPACITY);
        let shared = Arc::new(Mutex::new(Shared {
            health: Health::default(),
        }));
        let world = World::new(p, &opts);
        let sh = shared.clone();
        let realtime = opts.realtime;
        let thread = std::thread::Builder::new()
            .name("servo-sim".into())
            .spawn(move || {
                if realtime {
                    run_realtime(world, cmd_rx, tel_tx, sh)
                } else {
                    run_lockstep(world, cmd_rx, tel_tx, sh)
                }
            })
            .map_err(|e| RigError::Other(format!("cannot start the servo thread: {e}")))?;
        Ok(SimRig {
            tx,
            rx,
            shared,
            realtime,
            granted_s: 0.0,
            period_s: p.servo.period_s,
            thread: Some(thread),
        })
    }
}

impl Drop for SimRig {
    fn drop(&mut self) {
        let _ = self.tx.try_send(Msg::Shutdown);
        // Unblock a lock-step thread waiting to send telemetry.
        while self.rx.try_recv().is_ok() {}
        if let Some(t) = self.thread.take() {
            // Keep draining until the thread has seen the shutdown.
            while !t.is_finished() {
                while self.rx.try_recv().is_ok() {}
                std::thread::sleep(Duration::from_millis(1));
            }
            let _ = t.join();
        }
    }
}

fn update_health(
    shared: &Arc<Mutex<Shared>>,
    w: &World,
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
            h.servo_rate_hz = 1.0 / w.plant.p.servo.period_s;
        }
    }
}

/// Lock-step (simulated time): run to each grant as fast as possible; the
/// telemetry sends block rather than drop, since no deadline is at stake.
fn run_lockstep(
    mut w: World,
    rx: Receiver<Msg>,
    tx: Sender<Telemetry>,
    shared: Arc<Mutex<Shared>>,
) {
    let mut batch: Vec<Sample> = Vec::with_capacity(BATCH);
    let mut until = 0.0f64;
    let mut reported = true;
    let half = w.plant.p.servo.period_s * 0.5;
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
            Some(Msg::RunUntil(t)) => {
                until = t;
                reported = false;
                continue;
            }
            Some(Msg::Cmd(c)) => {
                w.servo.heartbeat();
                if let Some(t) = w.apply(c) {
                    if tx.send(t).is_err() {
                        return;
                    }
                }
                continue;
            }
            None => {}
        }
        // The lock-step host is always present: its grants are its heartbeat.
        w.servo.heartbeat();
        let out = w.step();
        batch.push(out.sample);
        if let Some(t) = out.trip {
            if tx.send(Telemetry::Trip(t)).is_err() {
                return;
            }
        }
        if let Some(b) = out.ball {
            if tx.send(Telemetry::Ball(b)).is_err() {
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
fn run_realtime(
    mut w: World,
    rx: Receiver<Msg>,
    tx: Sender<Telemetry>,
    shared: Arc<Mutex<Shared>>,
) {
    set_timer_slack_ns(1_000);
    let period = Duration::from_secs_f64(w.plant.p.servo.period_s);
    let spin = Duration::from_micros(60);
    let mut stats = PeriodStats::new();
    let mut dropped = 0u64;
    let mut batch: Vec<Sample> = Vec::with_capacity(BATCH);
    let t0 = Instant::now();
    let mut n: u32 = 0;
    let send = |t: Telemetry, dropped: &mut u64| match tx.try_send(t) {
        Ok(()) => true,
        Err(TrySendError::Full(_)) => {
            *dropped += 1;
            true
        }
        Err(TrySendError::Disconnected(_)) => false,
    };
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
            // Overrun: skip the missed updates rather than catching up in a burst.
            let missed = (late.as_nanos() / period.as_nanos()) as u32;
            stats.overruns += 1;
            stats.skipped += missed as u64;
            for _ in 0..missed {
                w.step_plant_only();
            }
            n = n.wrapping_add(missed);
        }
        // Period error is what matters while the loop drives the rig.
        if armed {
            stats.record(late.as_secs_f64() * 1e6, woke, n as u64);
        }
        while let Ok(m) = rx.try_recv() {
            match m {
                Msg::Shutdown => return,
                Msg::RunUntil(_) => w.servo.heartbeat(),
                Msg::Cmd(c) => {
                    if let Some(t) = w.apply(c) {
                        if !send(t, &mut dropped) {
                            return;
                        }
                    }
                }
            }
        }
        let out = w.step();
        batch.push(out.sample);
        if let Some(t) = out.trip {
            if !send(Telemetry::Trip(t), &mut dropped) {
                return;
            }
        }
        if let Some(b) = out.ball {
            if !send(Telemetry::Ball(b), &mut dropped) {
                return;
            }
        }
        if batch.len() >= BATCH {
            let full = std::mem::replace(&mut batch, Vec::with_capacity(BATCH));
            if !send(Telemetry::Samples(full), &mut dropped) {
                return;
            }
            if w.steps % 100 < BATCH as u64 {
                update_health(&shared, &w, dropped, Some(&stats));
            }
        }
    }
}

impl Rig for SimRig {
    fn name(&self) -> String {
        if self.realtime {
            "simulated (wall clock)".into()
        } else {
            "simulated".into()
        }
    }

    fn is_realtime(&self) -> bool {
        self.realtime
    }

    fn send(&self, cmd: Command) -> Result<(), RigError> {
        match self.tx.try_send(Msg::Cmd(cmd)) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(_)) => Err(RigError::QueueFull),
            Err(TrySendError::Disconnected(_)) => Err(RigError::Disconnected),
        }
    }

    fn telemetry(&self) -> &Receiver<Telemetry> {
        &self.rx
    }

    fn run_for(&mut self, dt_s: f64) -> Result<Vec<Telemetry>, RigError> {
        let mut out = Vec::new();
        if !(dt_s.is_finite() && dt_s >= 0.0) {
            return Err(RigError::Other(format!("run_for: bad duration {dt_s}")));
        }
        if self.realtime {
            let end = Instant::now() + Duration::from_secs_f64(dt_s);
            let _ = self.tx.try_send(Msg::RunUntil(0.0));
            let mut last_beat = Instant::now();
            loop {
                let now = Instant::now();
                if now >= end {
                    break;
                }
                if now.duration_since(last_beat) > Duration::from_millis(100) {
                    let _ = self.tx.try_send(Msg::RunUntil(0.0));
                    last_beat = now;
                }
                match self
                    .rx
                    .recv_timeout((end - now).min(Duration::from_millis(50)))
                {
                    Ok(t) => out.push(t),
                    Err(crossbeam_channel::RecvTimeoutError::Timeout) => {}
                    Err(crossbeam_channel::RecvTimeoutError::Disconnected) => {
                        return Err(RigError::Disconnected)
                    }
                }
            }
            while let Ok(t) = self.rx.try_recv() {
                out.push(t);
            }
            return Ok(out);
        }
        // Lock-step: grant time on the period grid, then collect until it is reached.
        let steps = (dt_s / self.period_s).round();
        self.granted_s += steps * self.period_s;
        self.tx
            .send(Msg::RunUntil(self.granted_s))
            .map_err(|_| RigError::Disconnected)?;
        loop {
            match self.rx.recv() {
                Ok(Telemetry::Reached { t_s }) if t_s + 0.5 * self.period_s >= self.granted_s => {
                    break
                }
                Ok(Telemetry::Reached { .. }) => {}
                Ok(t) => out.push(t),
                Err(_) => return Err(RigError::Disconnected),
            }
        }
        Ok(out)
    }

    fn health(&self) -> Health {
        self.shared.lock().map(|s| s.health).unwrap_or_default()
    }
}

/// Flatten the samples out of a telemetry list.
pub fn samples(t: &[Telemetry]) -> impl Iterator<Item = &Sample> {
    t.iter().flat_map(|m| match m {
        Telemetry::Samples(s) => s.as_slice(),
        _ => &[],
    })
}
