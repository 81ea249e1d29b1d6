//! The scorer's side of the observation contract: what the simulated world
//! knows about each ball (its true launch, its zone crossing, the paddle's
//! contact, its landing). The simulated rig streams these on a channel of
//! their own, apart from its telemetry: only `sim strike`, the world's
//! reports and tests read them; a plan, a calibration, the feedback and the
//! console's panes see only what a real rig reports.

use serde::{Deserialize, Serialize};

/// One fact about a simulated ball.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum TruthEvent {
    /// Fired at `speed_mps`, `tilt_from_vertical_rad` off vertical towards
    /// `azimuth_rad` (from the pan frame's x axis), from the launch point.
    Launched {
        t_s: f64,
        speed_mps: f64,
        tilt_from_vertical_rad: f64,
        azimuth_rad: f64,
    },
    /// The ball passed down through the strike-zone height, this far from
    /// the launch point along the paddle's radius and its swing (at the
    /// strike angle).
    CrossedZone {
        t_s: f64,
        speed_mps: f64,
        radial_offset_m: f64,
        swing_offset_m: f64,
    },
    /// The paddle met the ball.
    Struck {
        t_s: f64,
        paddle_speed_mps: f64,
        ball_speed_mps: f64,
        /// How far from the face's centre the ball touched it, m.
        face_offset_m: f64,
        /// The ball's height above the launch point at contact, m.
        height_m: f64,
        /// The ball's offsets from the launch point at contact, along the
        /// paddle's radius and its swing at the strike angle, m.
        radial_offset_m: f64,
        swing_offset_m: f64,
        /// The pan's and the tilt's speeds at contact, rad/s (the swing's
        /// state as the paddle met the ball).
        pan_velocity_rad_s: f64,
        tilt_velocity_rad_s: f64,
    },
    /// On the floor, `distance_m` from the launch point: `range_m` of it
    /// along the swing direction at the strike angle, `lateral_m` along the
    /// paddle's radius there.
    Landed {
        t_s: f64,
        distance_m: f64,
        range_m: f64,
        lateral_m: f64,
    },
}

impl TruthEvent {
    /// The same fact with every value NaN but for a landing's range and
    /// offset (what a technician measures), and its kind: for checking
    /// that nothing but the measured landing reaches a plan.
    pub fn poisoned(self) -> Self {
        let n = f64::NAN;
        match self {
            TruthEvent::Launched { .. } => TruthEvent::Launched {
                t_s: n,
                speed_mps: n,
                tilt_from_vertical_rad: n,
                azimuth_rad: n,
            },
            TruthEvent::CrossedZone { .. } => TruthEvent::CrossedZone {
                t_s: n,
                speed_mps: n,
                radial_offset_m: n,
                swing_offset_m: n,
            },
            TruthEvent::Struck { .. } => TruthEvent::Struck {
                t_s: n,
                paddle_speed_mps: n,
                ball_speed_mps: n,
                face_offset_m: n,
                height_m: n,
                radial_offset_m: n,
                swing_offset_m: n,
                pan_velocity_rad_s: n,
                tilt_velocity_rad_s: n,
            },
            TruthEvent::Landed {
                range_m, lateral_m, ..
            } => TruthEvent::Landed {
                t_s: n,
                distance_m: n,
                range_m,
                lateral_m,
            },
        }
    }

    pub fn t_s(&self) -> f64 {
        match *self {
            TruthEvent::Launched { t_s, .. }
            | TruthEvent::CrossedZone { t_s, .. }
            | TruthEvent::Struck { t_s, .. }
            | TruthEvent::Landed { t_s, .. } => t_s,
        }
    }
}

/// What the world knows of one strike's ball.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct StrikeTruth {
    /// The launch's vertical speed, m/s.
    pub v0_true_mps: Option<f64>,
    /// The ball's offsets from the launch point at the zone (or at the
    /// contact, when struck above it), along the paddle's radius and its swing, m.
    pub radial_offset_m: Option<f64>,
    pub swing_offset_m: Option<f64>,
    /// The paddle met the ball: when (rig time), how high, how far from the
    /// face's centre.
    pub struck: bool,
    pub contact_time_s: Option<f64>,
    pub contact_height_m: Option<f64>,
    pub face_offset_m: Option<f64>,
    /// The contact point's speed, and the pan's and tilt's, at contact.
    pub paddle_speed_mps: Option<f64>,
    pub pan_velocity_rad_s: Option<f64>,
    pub tilt_velocity_rad_s: Option<f64>,
    /// Where it came down: range along the target line and across it, m.
    pub landing_range_m: Option<f64>,
    pub landing_lateral_m: Option<f64>,
    pub landing_distance_m: Option<f64>,
}

impl StrikeTruth {
    /// Take one fact in.
    pub fn take(&mut self, ev: &TruthEvent) {
        match *ev {
            TruthEvent::Launched {
                speed_mps,
                tilt_from_vertical_rad,
                ..
            } => {
                *self = StrikeTruth {
                    v0_true_mps: Some(speed_mps * tilt_from_vertical_rad.cos()),
                    ..StrikeTruth::default()
                }
            }
            TruthEvent::CrossedZone {
                radial_offset_m,
                swing_offset_m,
                ..
            } => {
                self.radial_offset_m = Some(radial_offset_m);
                self.swing_offset_m = Some(swing_offset_m);
            }
            TruthEvent::Struck {
                t_s,
                face_offset_m,
                height_m,
                radial_offset_m,
                swing_offset_m,
                paddle_speed_mps,
                pan_velocity_rad_s,
                tilt_velocity_rad_s,
                ..
            } => {
                let known = |v: f64| v.is_finite().then_some(v);
                self.paddle_speed_mps = known(paddle_speed_mps);
                self.pan_velocity_rad_s = known(pan_velocity_rad_s);
                self.tilt_velocity_rad_s = known(tilt_velocity_rad_s);
                self.struck = true;
                self.contact_time_s = Some(t_s);
                self.contact_height_m = Some(height_m);
                self.face_offset_m = Some(face_offset_m);
                self.radial_offset_m = Some(radial_offset_m);
                self.swing_offset_m = Some(swing_offset_m);
            }
            TruthEvent::Landed {
                distance_m,
                range_m,
                lateral_m,
                ..
            } => {
                self.landing_range_m = Some(range_m);
                self.landing_lateral_m = Some(lateral_m);
                self.landing_distance_m = Some(distance_m);
            }
        }
    }

    /// Landed after the paddle met it.
    pub fn landed_struck(&self) -> bool {
        self.struck && self.landing_range_m.is_some()
    }
}

/// The simulated lab's technician with a tape: once a struck ball is down,
/// its landing as measured by hand — the world's landing plus the tape's
/// error (`strike.landing_tape_sigma_m`), in range and across. What the
/// feedback gets on the simulated rig, through the same path as
/// `--landing-m` and the console's prompt.
#[derive(Debug)]
pub struct TapeMeasure {
    noise: Option<rand_distr::Normal<f64>>,
    rng: rand_chacha::ChaCha8Rng,
}

impl TapeMeasure {
    pub fn new(sigma_m: f64, seed: u64) -> Self {
        use rand::SeedableRng;
        Self {
            noise: (sigma_m > 0.0)
                .then(|| rand_distr::Normal::new(0.0, sigma_m).ok())
                .flatten(),
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5441_5045),
        }
    }

    /// The landing as typed, once the world has it (none for a ball the
    /// paddle never met: no technician measures a miss).
    pub fn measure(&mut self, t: &StrikeTruth) -> Option<crate::strike::sequence::TypedLanding> {
        use rand_distr::Distribution;
        if !t.landed_struck() {
            return None;
        }
        let mut e = || self.noise.map_or(0.0, |n| n.sample(&mut self.rng));
        let range_m = (t.landing_range_m? + e()).max(0.0);
        let lateral_m = t.landing_lateral_m.map(|l| l + e());
        Some(crate::strike::sequence::TypedLanding { range_m, lateral_m })
    }
}

impl TruthEvent {
    /// A fact from the emulator's event log (its JSON line), if the line
    /// is one (`ball_launched`, `ball_crossed_zone`, `ball_struck`,
    /// `ball_landed`).
    pub fn from_log(v: &serde_json::Value) -> Option<Self> {
        let f = |k: &str| v.get(k).and_then(serde_json::Value::as_f64);
        let t_s = f("t_s")?;
        Some(match v.get("event")?.as_str()? {
            "ball_launched" => TruthEvent::Launched {
                t_s,
                speed_mps: f("speed_mps")?,
                tilt_from_vertical_rad: f("tilt_from_vertical_rad")?,
                azimuth_rad: f("azimuth_rad")?,
            },
            "ball_crossed_zone" => TruthEvent::CrossedZone {
                t_s,
                speed_mps: f("speed_mps")?,
                radial_offset_m: f("radial_offset_m")?,
                swing_offset_m: f("swing_offset_m")?,
            },
            "ball_struck" => TruthEvent::Struck {
                t_s,
                paddle_speed_mps: f("paddle_speed_mps")?,
                ball_speed_mps: f("ball_speed_mps")?,
                face_offset_m: f("face_offset_m")?,
                height_m: f("height_m")?,
                radial_offset_m: f("radial_offset_m")?,
                swing_offset_m: f("swing_offset_m")?,
                // Logs from before these were kept have none.
                pan_velocity_rad_s: f("pan_velocity_rad_s").unwrap_or(f64::NAN),
                tilt_velocity_rad_s: f("tilt_velocity_rad_s").unwrap_or(f64::NAN),
            },
            "ball_landed" => TruthEvent::Landed {
                t_s,
                distance_m: f("distance_m")?,
                range_m: f("range_m")?,
                lateral_m: f("lateral_m")?,
            },
            _ => return None,
        })
    }
}
