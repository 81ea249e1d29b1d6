//! The console's view of the simulated world: its camera, paced by the
//! rig's clock and drawing the ball the rig flies, through the vision
//! module's worker into the Vision pane; and the strikes on the simulated
//! rig, with the world's cameras and the lab's technician measuring each
//! landing. The console itself sees only the feeds and the strike factory.
//!
//! The rig worker's `LaunchRelay` tap shares the rig's time with the camera
//! (so frame times are rig times) and tells it of each launch (so it draws
//! that flight). With no ball in flight the camera idles at a few frames a
//! second to keep an idle console cheap.

use crate::profile::Profile;
use crate::rig::{BallEvent, Sample, Telemetry};
use crate::sim::camera::{BallTruth, SimCamera};
use crate::sim::flight::{FlightSeen, SharedFlightLog};
use crate::sim::score::{StrikeTruth, TapeMeasure};
use crate::sim::world::World;
use crate::strike::camera::StrikeCamera;
use crate::strike::sequence::Sequence;
use crate::tui::feeds::camera::WorkerFeed;
use crate::tui::feeds::rig::TelemetryTap;
use crate::tui::feeds::strike::{LandingSource, StrikeFactory, StrikeOrder, StrikeSetup};
use crate::vision::source::FrameSource;
use crate::vision::{Frame, VisionError};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Frames per second while no ball is in flight: enough to show the camera
/// is alive; each rendered frame costs a few milliseconds of CPU, so an idle
/// console stays cheap.
pub const IDLE_FRAME_RATE_HZ: f64 = 2.0;
/// The camera keeps full rate this long after the ball lands.
const AFTER_LANDING_S: f64 = 0.5;

/// What the rig worker and the camera share.
pub struct Shared {
    rig_t_bits: AtomicU64,
    flights: SharedFlightLog,
    /// The flight the camera draws (the latest launch), as it sees it.
    flight: Mutex<Option<(f64, FlightSeen)>>,
    physics: Profile,
}

impl Shared {
    /// For a camera of the world whose physics is `world`, drawing the
    /// simulated rig's `flights`.
    pub fn new(world: &World, flights: SharedFlightLog) -> Self {
        Self {
            rig_t_bits: AtomicU64::new(0),
            flights,
            flight: Mutex::new(None),
            physics: world.physics().clone(),
        }
    }
    pub fn rig_t_s(&self) -> f64 {
        f64::from_bits(self.rig_t_bits.load(Ordering::Relaxed))
    }
    fn set_rig_t_s(&self, t: f64) {
        self.rig_t_bits.store(t.to_bits(), Ordering::Relaxed);
    }
    /// Is a ball in the air (or just landed) at rig time `t_s`?
    pub fn active(&self, t_s: f64) -> bool {
        self.flight.lock().ok().is_some_and(|f| {
            f.as_ref().is_some_and(|(launched_s, seen)| {
                t_s >= launched_s - 0.1
                    && (seen.position_m(t_s).is_some()
                        || seen.position_m(t_s - AFTER_LANDING_S).is_some()
                        || t_s < launched_s + 0.05)
            })
        })
    }
    fn launched(&self, t_s: f64) {
        let Some(id) = self.flights.flight_at(t_s) else {
            return;
        };
        let seen = FlightSeen::new(self.flights.clone(), id, &self.physics);
        if let Ok(mut slot) = self.flight.lock() {
            *slot = Some((t_s, seen));
        }
    }
}

impl BallTruth for Shared {
    fn position_m(&self, t_s: f64) -> Option<(f64, f64)> {
        self.flight
            .lock()
            .ok()
            .and_then(|f| f.as_ref().and_then(|(_, seen)| seen.position_m(t_s)))
    }
    fn beyond_plane_m(&self, t_s: f64) -> f64 {
        self.flight.lock().ok().map_or(0.0, |f| {
            f.as_ref().map_or(0.0, |(_, seen)| seen.beyond_plane_m(t_s))
        })
    }
}

/// The rig worker's tap that tells the camera the time and the launches.
pub struct LaunchRelay {
    shared: Arc<Shared>,
}

impl LaunchRelay {
    pub fn new(shared: Arc<Shared>) -> Self {
        Self { shared }
    }
}

impl TelemetryTap for LaunchRelay {
    fn samples(&mut self, samples: &[Sample]) {
        if let Some(s) = samples.last() {
            self.shared.set_rig_t_s(s.t_s);
        }
    }

    fn event(&mut self, t: &Telemetry) {
        if let Telemetry::Ball(BallEvent::Launched { t_s }) = t {
            self.shared.launched(*t_s);
        }
    }
}

/// The simulated camera as a live source: frame `i` is taken when the rig's
/// clock passes its exposure, full rate while a ball flies, slow otherwise.
pub struct LiveSimCamera {
    camera: SimCamera,
    shared: Arc<Shared>,
    stop: Arc<AtomicBool>,
    period_s: f64,
    next_index: u64,
    dropped: u64,
}

impl LiveSimCamera {
    pub fn new(
        world: &World,
        shared: Arc<Shared>,
        stop: Arc<AtomicBool>,
        seed: u64,
    ) -> Result<Self, VisionError> {
        let truth: Arc<dyn BallTruth> = shared.clone();
        let camera = world.sim_camera(truth, u64::MAX, seed)?;
        Ok(Self {
            period_s: camera.view().period_s(),
            camera,
            shared,
            stop,
            next_index: 0,
            dropped: 0,
        })
    }
}

impl FrameSource for LiveSimCamera {
    fn next_frame(&mut self) -> Result<Option<Frame>, VisionError> {
        let idle_step = ((1.0 / IDLE_FRAME_RATE_HZ) / self.period_s)
            .round()
            .max(1.0) as u64;
        loop {
            if self.stop.load(Ordering::Relaxed) {
                return Ok(None);
            }
            let now = self.shared.rig_t_s();
            let first = self.camera.view().config.first_frame_s;
            // The newest frame whose exposure has ended (its last row's,
            // with a rolling shutter).
            let cfg = &self.camera.view().config;
            let half_exposure = 0.5 * (cfg.exposure_s + cfg.readout_s);
            let newest = ((now - half_exposure - first) / self.period_s).floor();
            if newest < 0.0 {
                std::thread::sleep(Duration::from_millis(5));
                continue;
            }
            let newest = newest as u64;
            let active = self.shared.active(now);
            let want = if active {
                self.next_index
            } else {
                self.next_index.div_ceil(idle_step) * idle_step
            };
            if want > newest {
                let wait_s =
                    (want as f64 * self.period_s + first + half_exposure - now).clamp(0.0005, 0.25);
                std::thread::sleep(Duration::from_secs_f64(wait_s));
                continue;
            }
            // Fell behind: skip to the newest frame.
            let index = if active && newest > want {
                self.dropped += newest - want;
                newest
            } else {
                want.max(if active { newest } else { want })
            };
            self.next_index = index + 1;
            // A frame the driver dropped never arrives.
            if self.camera.view().delivery(index).0 == crate::sim::camera::Delivery::Dropped {
                continue;
            }
            let (image, t_s) = self.camera.render(index)?;
            return Ok(Some(Frame { image, t_s, index }));
        }
    }

    fn nominal_period_s(&self) -> Option<f64> {
        Some(self.period_s)
    }

    fn describe(&self) -> String {
        format!("simulated camera ({})", self.camera.describe())
    }

    fn dropped_frames(&self) -> u64 {
        self.dropped
    }
}

/// The vision pipeline on the simulated camera, as the console's vision feed.
pub struct SimVisionFeed;

impl SimVisionFeed {
    /// The vision pipeline on the world's camera; `shared` comes from the
    /// rig worker's `LaunchRelay`.
    #[allow(clippy::new_ret_no_self)]
    pub fn new(
        p: &Profile,
        world: &World,
        shared: Arc<Shared>,
        seed: u64,
    ) -> Result<WorkerFeed, VisionError> {
        let camera_stop = Arc::new(AtomicBool::new(false));
        let source = LiveSimCamera::new(world, shared, camera_stop.clone(), seed)?;
        WorkerFeed::adaptive(p, Box::new(source), camera_stop)
    }
}

/// Strikes on the simulated rig: each with the world's camera (or, asked
/// for two, both of its cameras, as `sim strike --cameras 2`) rendering the
/// launch and the profile's detector finding the ball.
///
/// The landing of each struck ball is measured by the lab's technician
/// (the world's landing and the tape's error, from the rig's `truth`
/// events), and typed in as at the console's prompt.
pub fn sim_factory(
    p: crate::profile::Profile,
    world: std::sync::Arc<crate::sim::world::World>,
    seed: u64,
    flights: SharedFlightLog,
    truth: crossbeam_channel::Receiver<crate::sim::score::TruthEvent>,
) -> StrikeFactory {
    use crate::sim::strike_camera::{DualSimStrikeCamera, SharedDetectorCache, SimStrikeCamera};
    use crate::strike::sequence::SequenceConfig;
    let count = std::sync::atomic::AtomicU64::new(0);
    // The detectors' background is learnt on the first strike and kept, as
    // `sim strike` keeps it across its launches.
    let caches = [
        SharedDetectorCache::default(),
        SharedDetectorCache::default(),
    ];
    Box::new(move |order: StrikeOrder| {
        let n = count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let cfg = SequenceConfig {
            second_camera: order.two_cameras,
            ..SequenceConfig::from_profile(&p)
        };
        let seq = Sequence::new(&p, cfg, order.target_m, order.corrections)?;
        let seed = seed.wrapping_add(n);
        let cam: Box<dyn StrikeCamera + Send> = if order.two_cameras {
            Box::new(
                DualSimStrikeCamera::new(&p, world.clone(), true, seed, flights.clone())?
                    .sharing_caches(&caches[0], &caches[1]),
            )
        } else {
            Box::new(
                SimStrikeCamera::new(&p, world.clone(), true, seed, flights.clone())?
                    .sharing_cache(&caches[0]),
            )
        };
        let rx = truth.clone();
        let mut tape = TapeMeasure::new(p.strike.landing_tape_sigma_m, seed);
        let mut seen = StrikeTruth::default();
        let landing: LandingSource = Box::new(move || {
            while let Ok(ev) = rx.try_recv() {
                seen.take(&ev);
            }
            tape.measure(&seen)
        });
        Ok(StrikeSetup {
            seq,
            camera: cam,
            landing: Some(landing),
        })
    })
}
