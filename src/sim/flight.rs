//! The ball the world's cameras draw is the plant's ball: its flight as the
//! simulated rig integrates it (drag, Magnus lift after a strike, the
//! paddle's contact), sampled every servo period and shared with the
//! cameras, which render a frame only once rig time has passed its exposure.
//! So a camera sees the ball the rig struck, leaving the face, and not a
//! closed form of the model the track fit assumes. A flight starts at the
//! launcher's firing (the rig's Launched event) and its ball is in the
//! scene from the moment it leaves the tube.

use super::camera::BallTruth;
use crate::profile::{LineOfSight, Profile};
use nalgebra::Vector3;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

/// Flights kept for cameras still rendering them.
const FLIGHTS_KEPT: usize = 4;

/// One launch's flight: positions in the pan frame, m, every `dt_s` from
/// `t_launch_s` (the first sample is the launch point).
#[derive(Debug, Clone)]
struct FlightSamples {
    id: u64,
    /// When the launcher fired (the rig's Launched event).
    t_launch_s: f64,
    /// When the ball left the tube: before it, it is not in the scene.
    exit_s: f64,
    dt_s: f64,
    positions_m: Vec<Vector3<f64>>,
    /// When the ball reached the floor (none while it flies).
    ended_s: Option<f64>,
}

#[derive(Debug, Default)]
struct LogInner {
    flights: std::collections::VecDeque<FlightSamples>,
    /// Rig time the plant has simulated to.
    simulated_s: f64,
    next_id: u64,
    /// The rig stopped: nothing more will be simulated.
    closed: bool,
}

/// The plant's flights, written by the simulated rig's loop and read by
/// the world's cameras.
#[derive(Debug, Default)]
pub struct FlightLog {
    inner: Mutex<LogInner>,
    advanced: Condvar,
}

/// Shared between a simulated rig and its cameras.
pub type SharedFlightLog = Arc<FlightLog>;

impl FlightLog {
    pub fn shared() -> SharedFlightLog {
        Arc::new(Self::default())
    }

    /// The plant fired a ball at rig time `t_s`; it leaves the tube at
    /// `at_m` at `exit_s` (samples from `t_s` on, every `dt_s`).
    pub fn launch(&self, t_s: f64, exit_s: f64, dt_s: f64, at_m: Vector3<f64>) {
        if let Ok(mut g) = self.inner.lock() {
            Self::launch_in(&mut g, t_s, exit_s, dt_s, at_m);
        }
    }

    fn launch_in(g: &mut LogInner, t_s: f64, exit_s: f64, dt_s: f64, at_m: Vector3<f64>) {
        let id = g.next_id;
        g.next_id += 1;
        if let Some(last) = g.flights.back_mut() {
            last.ended_s.get_or_insert(t_s);
        }
        g.flights.push_back(FlightSamples {
            id,
            t_launch_s: t_s,
            exit_s,
            dt_s,
            positions_m: vec![at_m],
            ended_s: None,
        });
        while g.flights.len() > FLIGHTS_KEPT {
            g.flights.pop_front();
        }
    }

    /// The ball's position one period on (none: it left the scene at `t_s`).
    pub fn record(&self, t_s: f64, at_m: Option<Vector3<f64>>) {
        if let Ok(mut g) = self.inner.lock() {
            Self::record_in(&mut g, t_s, at_m);
        }
    }

    fn record_in(g: &mut LogInner, t_s: f64, at_m: Option<Vector3<f64>>) {
        if let Some(f) = g.flights.back_mut().filter(|f| f.ended_s.is_none()) {
            match at_m {
                Some(p) => f.positions_m.push(p),
                None => f.ended_s = Some(t_s),
            }
        }
    }

    /// Rig time has reached `t_s`.
    pub fn advance(&self, t_s: f64) {
        if let Ok(mut g) = self.inner.lock() {
            if t_s > g.simulated_s {
                g.simulated_s = t_s;
                self.advanced.notify_all();
            }
        }
    }

    /// The rig stopped (a camera waiting on it gives up).
    pub fn close(&self) {
        if let Ok(mut g) = self.inner.lock() {
            g.closed = true;
            self.advanced.notify_all();
        }
    }

    /// Rig time simulated so far.
    pub fn simulated_s(&self) -> f64 {
        self.inner.lock().map_or(f64::INFINITY, |g| {
            if g.closed {
                f64::INFINITY
            } else {
                g.simulated_s
            }
        })
    }

    /// Wait (at most `timeout`) until rig time reaches `t_s`; true once it has.
    pub fn wait_simulated(&self, t_s: f64, timeout: Duration) -> bool {
        let Ok(g) = self.inner.lock() else {
            return true;
        };
        match self
            .advanced
            .wait_timeout_while(g, timeout, |g| !g.closed && g.simulated_s < t_s)
        {
            Ok((g, _)) => g.closed || g.simulated_s >= t_s,
            Err(_) => true,
        }
    }

    /// The flight launched last at or before `t_s` (its id).
    pub fn flight_at(&self, t_s: f64) -> Option<u64> {
        let g = self.inner.lock().ok()?;
        g.flights
            .iter()
            .rev()
            .find(|f| f.t_launch_s <= t_s + 1e-9)
            .map(|f| f.id)
    }

    /// When flight `id` came down (none while it flies, or unknown).
    pub fn ended_s(&self, id: u64) -> Option<f64> {
        let g = self.inner.lock().ok()?;
        g.flights.iter().find(|f| f.id == id)?.ended_s
    }

    /// Flight `id`'s position at `t_s`, pan frame (linear between samples).
    pub fn position_m(&self, id: u64, t_s: f64) -> Option<Vector3<f64>> {
        let g = self.inner.lock().ok()?;
        let f = g.flights.iter().find(|f| f.id == id)?;
        if t_s < f.exit_s || f.ended_s.is_some_and(|e| t_s > e) {
            return None;
        }
        let x = (t_s - f.t_launch_s) / f.dt_s;
        let i = x.floor() as usize;
        let a = f.positions_m.get(i)?;
        match f.positions_m.get(i + 1) {
            Some(b) => Some(a + (b - a) * (x - i as f64)),
            // Past the last sample (rig time not there yet): the last one.
            None => Some(*a),
        }
    }
}

/// One change to the log, queued by a writer that must not block.
#[derive(Debug, Clone, Copy)]
enum Op {
    Launch(f64, f64, f64, Vector3<f64>),
    Record(f64, Option<Vector3<f64>>),
    Advance(f64),
}

/// The simulated rig's side of the log. In simulated time every change is
/// published at once (the log is then the same, run after run); at
/// wall-clock pace the servo loop never waits on a camera reading the log:
/// changes queue while the log is busy and go in with the next period's.
#[derive(Debug)]
pub struct FlightWriter {
    log: SharedFlightLog,
    blocking: bool,
    pending: Vec<Op>,
}

impl FlightWriter {
    pub fn new(log: SharedFlightLog, blocking: bool) -> Self {
        Self {
            log,
            blocking,
            pending: Vec::with_capacity(64),
        }
    }

    pub fn launch(&mut self, t_s: f64, exit_s: f64, dt_s: f64, at_m: Vector3<f64>) {
        self.pending.push(Op::Launch(t_s, exit_s, dt_s, at_m));
    }

    pub fn record(&mut self, t_s: f64, at_m: Option<Vector3<f64>>) {
        self.pending.push(Op::Record(t_s, at_m));
    }

    /// Rig time has reached `t_s`: publish what is queued (at wall-clock
    /// pace, only if the log is free now).
    pub fn advance(&mut self, t_s: f64) {
        self.pending.push(Op::Advance(t_s));
        let guard = if self.blocking {
            self.log.inner.lock().ok()
        } else {
            self.log.inner.try_lock().ok()
        };
        let Some(mut g) = guard else {
            // A camera holds it: next period. (Bounded: a stuck reader
            // leaves the oldest changes queued, never the loop waiting.)
            if self.pending.len() > 100_000 {
                self.pending.drain(..50_000);
            }
            return;
        };
        for op in self.pending.drain(..) {
            match op {
                Op::Launch(t, exit, dt, at) => FlightLog::launch_in(&mut g, t, exit, dt, at),
                Op::Record(t, at) => FlightLog::record_in(&mut g, t, at),
                Op::Advance(t) => {
                    if t > g.simulated_s {
                        g.simulated_s = t;
                    }
                }
            }
        }
        drop(g);
        self.log.advanced.notify_all();
    }
}

/// One flight as a camera of the world sees it: across its image and up
/// from the launch point, and beyond the launch plane along its line of
/// sight (the camera's world: its physics places the launch point).
pub struct FlightSeen {
    log: SharedFlightLog,
    id: u64,
    launch_m: Vector3<f64>,
    across: Vector3<f64>,
    beyond: Vector3<f64>,
}

impl FlightSeen {
    /// Flight `id` of `log` seen by the camera of the world whose physics is `world`.
    pub fn new(log: SharedFlightLog, id: u64, world: &Profile) -> Self {
        let a = world.strike.pan_strike_angle_rad;
        let r = world.paddle.radius_from_pan_axis_m;
        let radial = Vector3::new(a.cos(), a.sin(), 0.0);
        let swing = Vector3::new(-a.sin(), a.cos(), 0.0);
        // As `World::launch_seen_by_camera`: looking along the radius, the
        // image's x axis is the swing and away is in towards the pan axis;
        // looking along the swing, x is the radius and away is the swing.
        let (across, beyond) = match world.strike.camera_line_of_sight {
            LineOfSight::Radial => (swing, -radial),
            LineOfSight::Swing => (radial, swing),
        };
        Self {
            log,
            id,
            launch_m: radial * r,
            across,
            beyond,
        }
    }

    fn relative_m(&self, t_s: f64) -> Option<Vector3<f64>> {
        self.log.position_m(self.id, t_s).map(|p| p - self.launch_m)
    }
}

impl BallTruth for FlightSeen {
    fn position_m(&self, t_s: f64) -> Option<(f64, f64)> {
        let d = self.relative_m(t_s)?;
        Some((d.dot(&self.across), d.z))
    }

    fn beyond_plane_m(&self, t_s: f64) -> f64 {
        self.relative_m(t_s).map_or(0.0, |d| d.dot(&self.beyond))
    }

    fn known_until_s(&self) -> f64 {
        self.log.simulated_s()
    }

    fn wait_known(&self, t_s: f64, timeout: Duration) -> bool {
        self.log.wait_simulated(t_s, timeout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flight_is_read_between_its_samples_and_ends_where_it_landed() {
        let log = FlightLog::shared();
        log.launch(1.0, 1.0, 0.001, Vector3::new(0.2, 0.0, 0.0));
        for i in 1..=10 {
            log.record(
                1.0 + i as f64 * 1e-3,
                Some(Vector3::new(0.2, 0.0, i as f64 * 0.01)),
            );
        }
        log.record(1.011, None);
        let id = log.flight_at(1.005).unwrap();
        let p = log.position_m(id, 1.0025).unwrap();
        assert!((p.z - 0.025).abs() < 1e-12, "{p:?}");
        assert!(log.position_m(id, 0.999).is_none());
        assert!(log.position_m(id, 1.02).is_none());
        assert!(!log.wait_simulated(1.0, Duration::from_millis(1)));
        log.advance(1.011);
        assert!(log.wait_simulated(1.0, Duration::from_millis(1)));
    }
}
