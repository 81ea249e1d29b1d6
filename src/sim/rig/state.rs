//! What the loop thread owns: the world's plant and the servo loop built from
//! the profile; one period's step, a missed period, commands between periods
//! and the e-stop flag.

use super::plant::Plant;
use super::try_design_lqg;
use super::SimOptions;
use crate::control::lqg::PanLqg;
use crate::control::servo::{loop_config, ServoConfig, ServoLoop};
use crate::model::dynamics::{JointState, PanTiltModel};
use crate::model::impact::ImpactModel;
use crate::profile::Profile;
use crate::rig::GainSet;
use crate::rig::{BallEvent, Command, RigRefusal, Sample, Telemetry, Trip};
use crate::sim::flight::SharedFlightLog;
use crate::sim::score::TruthEvent;
use crate::sim::world::World as SimWorld;
use crossbeam_channel::Sender;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::Normal;
use std::sync::atomic::{AtomicBool, Ordering};

/// Everything the loop thread owns: the world's plant, and the servo loop
/// built from the profile (as a real rig's controller is).
pub(super) struct LoopState {
    pub(super) plant: Plant,
    pub(super) servo: ServoLoop,
    gains: GainSet,
    /// The profile's model: the controllers are designed on it, never on the world's.
    profile_model: PanTiltModel,
    tilt_setpoint_rad: f64,
    pub(super) period_s: f64,
    /// Why the pan LQG could not be designed, if it could not.
    lqg_error: Option<String>,
    /// The host designs the controllers (see `SimOptions`).
    designs_from_host: bool,
    pub(super) t_s: f64,
    pub(super) steps: u64,
    /// The amplifier commands held between loop updates, V.
    voltage_v: [f64; 2],
    /// The world's truth about each ball, for the scorer (never telemetry).
    truth_tx: Sender<TruthEvent>,
}

/// The result of one period.
pub(super) struct StepOut {
    pub(super) sample: Sample,
    pub(super) trip: Option<Trip>,
}

impl LoopState {
    pub(super) fn new(
        p: &Profile,
        world: &SimWorld,
        opts: &SimOptions,
        truth_tx: Sender<TruthEvent>,
        flights: SharedFlightLog,
    ) -> Self {
        let wp = world.physics();
        let profile_model = PanTiltModel::from_profile(p);
        let gains = GainSet::from_profile(p);
        let (servo, lqg_error) = if opts.designs_from_host {
            (ServoLoop::bare(loop_config(p), &gains), None)
        } else {
            let lqg = try_design_lqg(&profile_model, p, &gains, p.control.tilt_setpoint_rad);
            let lqg_error = lqg.as_ref().err().map(|e| e.to_string());
            let servo = ServoLoop::new(ServoConfig::from_profile(p), &gains, lqg.ok());
            (servo, lqg_error)
        };
        let noise = wp.sim.encoder_noise_counts;
        let mut state = JointState::at(opts.start_rad[0], opts.start_rad[1]);
        state.stuck = [true, true];
        let mut s = Self {
            plant: Plant {
                model: PanTiltModel::from_profile(wp),
                state,
                ball_physics: crate::sim::ball::BallPhysics::of_world(wp, world.effects()),
                effects: world.effects().clone(),
                shots: opts.first_shot,
                amplifier_torque_nm: [0.0; 2],
                impact: ImpactModel::from_profile(wp),
                rng: ChaCha8Rng::seed_from_u64(opts.seed),
                launch_rng: {
                    let mut r = ChaCha8Rng::seed_from_u64(opts.seed);
                    r.set_stream(0x4c41_554e_4348);
                    r
                },
                encoder_noise: if noise > 0.0 {
                    Normal::new(0.0, noise).ok()
                } else {
                    None
                },
                ball: None,
                encoder_offset_rad: [
                    wp.sim.encoder_offset_pan_rad,
                    wp.sim.encoder_offset_tilt_rad,
                ],
                flights: crate::sim::flight::FlightWriter::new(flights, !opts.realtime),
                period_s: p.servo.period_s,
                p: wp.clone(),
                marker: std::sync::Arc::new(std::sync::atomic::AtomicBool::new(opts.paddle_marker)),
                wind_clock_offset_s: opts.wind_clock_offset_s,
                marker_live: false,
            },
            servo,
            gains,
            profile_model,
            tilt_setpoint_rad: p.control.tilt_setpoint_rad,
            period_s: p.servo.period_s,
            lqg_error,
            designs_from_host: opts.designs_from_host,
            t_s: 0.0,
            steps: 0,
            voltage_v: [0.0; 2],
            truth_tx,
        };
        if opts.paddle_marker {
            // The marker's "flight" starts with the rig.
            s.plant.step_marker(0.0);
            s.plant.flights.advance(0.0);
        }
        s
    }

    /// Apply a command between periods; returns telemetry to report.
    pub(super) fn apply(&mut self, cmd: Command) -> Option<Telemetry> {
        match &cmd {
            Command::Launch { speed_mps } => {
                if let Some(s) = speed_mps {
                    if !(s.is_finite() && *s > 0.0) {
                        return Some(Telemetry::Refused {
                            reason: RigRefusal::LaunchSpeed { speed_mps: *s },
                        });
                    }
                }
                let truth = self.plant.launch(self.t_s, *speed_mps);
                let _ = self.truth_tx.send(truth);
                // All a rig reports of it: it fired, and when.
                return Some(Telemetry::Ball(BallEvent::Launched { t_s: self.t_s }));
            }
            Command::SetGains(g) if !self.designs_from_host => {
                match PanLqg::from_gains(
                    &self.profile_model,
                    g,
                    self.tilt_setpoint_rad,
                    self.period_s,
                ) {
                    Ok(l) => {
                        self.gains = (**g).clone();
                        self.servo.set_pid_gains(g);
                        self.servo.set_lqg(Some(&l));
                        self.lqg_error = None;
                    }
                    Err(e) => {
                        return Some(Telemetry::Refused {
                            reason: RigRefusal::GainsLqgDesign(e.to_string()),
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
                    reason: match &self.lqg_error {
                        Some(e) => RigRefusal::LqgDesignFailed(e.clone()),
                        None => RigRefusal::Loop(crate::rig::Refusal::NoLqgDesign),
                    },
                });
            }
            _ => {}
        }
        self.servo
            .apply(&cmd)
            .err()
            .map(|r| Telemetry::Refused { reason: r.into() })
    }

    /// The world's amplifiers turn the loop's voltage commands into torque.
    fn step_plant(&mut self) {
        let dt = self.period_s;
        let command_nm = [
            self.plant.model.voltage_to_torque_nm(0, self.voltage_v[0]),
            self.plant.model.voltage_to_torque_nm(1, self.voltage_v[1]),
        ];
        let torque_nm = self.plant.drive_torque_nm(command_nm, dt);
        self.plant.model.step(&mut self.plant.state, torque_nm, dt);
        if let Some(truth) = self.plant.step_ball(self.t_s, dt) {
            let _ = self.truth_tx.send(truth);
        }
        self.steps += 1;
        self.t_s = self.steps as f64 * dt;
        self.plant.step_marker(self.t_s);
        self.plant.flights.advance(self.t_s);
    }

    /// One servo period: sample the encoders, run the loop, step the plant.
    #[inline]
    pub(super) fn step(&mut self) -> StepOut {
        let counts = self.plant.encoder();
        let out = self.servo.step(self.t_s, counts);
        self.voltage_v = out.sample.voltage_v;
        self.step_plant();
        StepOut {
            sample: out.sample,
            trip: out.new_trip,
        }
    }

    /// A period whose control update was missed (real-time overrun): the plant
    /// runs on with the voltage held, as an amplifier would, and the safety
    /// layer still checks it; a trip zeroes the voltage at once.
    pub(super) fn step_missed(&mut self) -> Option<Trip> {
        let counts = self.plant.encoder();
        let trip = self.servo.check_only(self.t_s, counts);
        if trip.is_some() || !self.servo.armed() {
            self.voltage_v = [0.0; 2];
        }
        self.step_plant();
        trip
    }
}

/// The loop's side of the e-stop path: a flag that cannot be full, checked
/// at the start of every period.
pub(super) fn take_estop(flag: &AtomicBool, w: &mut LoopState) -> Option<Telemetry> {
    if !flag.swap(false, Ordering::AcqRel) {
        return None;
    }
    let before = w.servo.latched();
    let _ = w.servo.apply(&Command::EStop);
    match (before, w.servo.latched()) {
        (None, Some(t)) => Some(Telemetry::Trip(t)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::flight::FlightLog;

    /// 0.3 s of a constant voltage on both axes from rest: the motor
    /// angles every period, and the paddle face's tilt at the end.
    fn run(world: &SimWorld) -> (Vec<[f64; 2]>, f64, f64) {
        let loaded = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t").unwrap();
        let (tx, _rx) = crossbeam_channel::unbounded();
        let opts = SimOptions::simulated(1);
        let mut s = LoopState::new(&loaded.profile, world, &opts, tx, FlightLog::shared());
        s.voltage_v = [4.0, 3.0];
        let mut angles = Vec::new();
        for _ in 0..300 {
            s.step_plant();
            angles.push(s.plant.state.position_rad);
        }
        let face = s.plant.face_tilt_rad();
        (angles, face, s.plant.state.position_rad[1])
    }

    /// Each of the plant's effects changes what the joints or the face do,
    /// and at their nominal zero the plant is the exact world's.
    #[test]
    fn each_plant_effect_changes_the_motion_and_none_leaves_it_as_it_was() {
        let loaded = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t").unwrap();
        let exact = SimWorld::exact(&loaded.profile);
        let (base, face, motor) = run(&exact);
        assert_eq!(face, motor);
        let zeroed = exact.clone().with_effect("tilt.backlash_rad", 0.0).unwrap();
        assert_eq!(run(&zeroed).0, base);
        for key in [
            "pan.amplifier_time_constant_s",
            "tilt.amplifier_time_constant_s",
        ] {
            let (a, _, _) = run(&exact.clone().with_effect(key, 0.0016).unwrap());
            assert_ne!(a, base, "{key}");
            // A lagging amplifier: the axis has moved less by the end.
            let i = usize::from(key.starts_with("tilt"));
            assert!(
                (a[299][i] - base[0][i]).abs() < (base[299][i] - base[0][i]).abs(),
                "{key}"
            );
        }
        for key in [
            "pan.friction.stribeck_velocity_rad_s",
            "tilt.friction.stribeck_velocity_rad_s",
        ] {
            let (a, _, _) = run(&exact.clone().with_effect(key, 0.2).unwrap());
            assert_ne!(a, base, "{key}");
        }
        let b = 0.006;
        let (a, face, motor) = run(&exact.clone().with_effect("tilt.backlash_rad", b).unwrap());
        assert_eq!(a, base, "backlash is between the motor and the face");
        let gap = (face - motor).abs();
        assert!(gap > 0.25 * b && gap <= 0.5 * b + 1e-12, "{gap}");
    }

    /// A rig's shots are numbered on from `first_shot`: each draws its own
    /// fire delay, spin and ball, so fresh rigs (one per launch) do not all
    /// fly the world's first ball.
    #[test]
    fn a_rig_numbers_its_shots_from_its_first() {
        use crate::sim::ball::ShotEffects;
        let loaded = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t").unwrap();
        let world = SimWorld::build(&loaded, &crate::sim::world::WorldSpec::Perturbed, 3).unwrap();
        let launch = |first_shot: u64| {
            let (tx, _rx) = crossbeam_channel::unbounded();
            let opts = SimOptions {
                first_shot,
                ..SimOptions::simulated(1)
            };
            let mut s = LoopState::new(&loaded.profile, &world, &opts, tx, FlightLog::shared());
            s.plant.launch(1.0, None);
            let b = s.plant.ball.as_ref().unwrap();
            (
                s.plant.shots,
                b.exit_s - 1.0,
                b.s.spin_rad_s,
                b.s.drag_scale,
            )
        };
        for k in [0u64, 1, 7] {
            let want = ShotEffects::draw(world.effects(), k);
            let (shots, delay, spin, drag) = launch(k);
            assert_eq!(shots, k + 1);
            assert!((delay - want.fire_delay_s).abs() < 1e-12, "{k}: {delay}");
            assert_eq!((spin, drag), (want.spin_rad_s, want.drag_scale), "{k}");
        }
        assert_ne!(launch(0).3, launch(1).3, "each shot its own ball");
    }
}
