//! The plant side of the simulated rig: the world's pan-tilt dynamics,
//! encoders with noise and offsets, the launcher, the ball's flight
//! (`sim::ball`: drag, wind, Magnus lift) and its contact with the paddle,
//! and the effects the host's models leave out (`sim::effects`): the
//! launcher's fire delay, Stribeck friction, the tilt's backlash and the
//! amplifiers' bandwidth.

use crate::model::dynamics::{JointState, PanTiltModel};
use crate::model::impact::ImpactModel;
use crate::profile::Profile;
use crate::sim::ball::{BallPhysics, BallState, ShotEffects};
use crate::sim::effects::Effects;
use crate::sim::flight::FlightWriter;
use crate::sim::score::TruthEvent;
use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// A ball in flight, in the pan frame: x, y horizontal, z up from the launch point.
#[derive(Debug, Clone, Copy)]
pub(super) struct BallSim {
    /// Position, velocity, spin (rad/s: the launch's, plus the paddle's
    /// tangential impulse) and this ball's own drag.
    pub(super) s: BallState,
    /// Rig time the ball leaves the tube (the firing, plus the launcher's delay).
    pub(super) exit_s: f64,
    struck: bool,
    crossed_zone: bool,
    last_face_distance_m: f64,
}

/// The plant side: dynamics, amplifiers, encoders, launcher and ball, all the
/// world's (never the profile's).
pub(super) struct Plant {
    pub(super) model: PanTiltModel,
    pub(super) state: JointState,
    /// The world's ball physics (shared with the world's own launches).
    pub(super) ball_physics: BallPhysics,
    /// The effects the host's models leave out.
    pub(super) effects: Effects,
    /// Shots fired so far (keys each shot's effect draws).
    pub(super) shots: u64,
    /// The torque each amplifier delivers now (its bandwidth lags the command), N·m.
    pub(super) amplifier_torque_nm: [f64; 2],
    pub(super) impact: ImpactModel,
    pub(super) rng: ChaCha8Rng,
    /// The launcher's own stream: the n-th launch of a seed is the same
    /// however long the rig ran (and drew encoder noise) before it.
    pub(super) launch_rng: ChaCha8Rng,
    pub(super) encoder_noise: Option<Normal<f64>>,
    pub(super) ball: Option<BallSim>,
    /// The world's physics in the profile's shape.
    pub(super) p: Profile,
    /// Where each encoder's zero lies from the true zero, rad.
    pub(super) encoder_offset_rad: [f64; 2],
    /// The ball's flight, for the world's cameras.
    pub(super) flights: FlightWriter,
    pub(super) period_s: f64,
    /// A marker ball is fixed on the face (see `SimOptions::paddle_marker`
    /// and `SimRig::paddle_marker`): the technician's hand, shared.
    pub(super) marker: std::sync::Arc<std::sync::atomic::AtomicBool>,
    /// The marker's path is being written into the flights.
    pub(super) marker_live: bool,
    /// Added to the rig's clock for the draught's gusts (`SimOptions`), s.
    pub(super) wind_clock_offset_s: f64,
}

impl Plant {
    pub(super) fn encoder(&mut self) -> [i64; 2] {
        let mut c = [0i64; 2];
        for (i, ci) in c.iter_mut().enumerate() {
            let mut x = (self.state.position_rad[i] + self.encoder_offset_rad[i])
                / self.model.rad_per_count[i];
            if let Some(n) = &self.encoder_noise {
                x += n.sample(&mut self.rng);
            }
            *ci = x.floor() as i64;
        }
        c
    }

    pub(super) fn launch(&mut self, t_s: f64, speed: Option<f64>) -> TruthEvent {
        let l = &self.p.launcher;
        let speed_mps = speed.unwrap_or_else(|| {
            let n = Normal::new(l.speed_mean_mps, l.speed_sigma_mps.max(1e-12))
                .expect("sigma is positive");
            n.sample(&mut self.launch_rng).max(0.1)
        });
        let tilt = if l.angle_sigma_rad > 0.0 {
            Normal::new(0.0, l.angle_sigma_rad)
                .expect("sigma is positive")
                .sample(&mut self.launch_rng)
                .abs()
        } else {
            0.0
        };
        let azimuth = self.launch_rng.random_range(0.0..std::f64::consts::TAU);
        let r = self.p.paddle.radius_from_pan_axis_m;
        let a = self.p.strike.pan_strike_angle_rad;
        let dir = Vector3::new(
            tilt.sin() * azimuth.cos(),
            tilt.sin() * azimuth.sin(),
            tilt.cos(),
        );
        let at = Vector3::new(r * a.cos(), r * a.sin(), 0.0);
        let shot = ShotEffects::draw(&self.effects, self.shots);
        self.shots += 1;
        let exit_s = t_s + shot.fire_delay_s;
        self.marker
            .store(false, std::sync::atomic::Ordering::Relaxed);
        self.marker_live = false;
        self.flights.launch(t_s, exit_s, self.period_s, at);
        self.ball = Some(BallSim {
            s: BallState {
                position_m: at,
                velocity_mps: dir * speed_mps,
                spin_rad_s: shot.spin_rad_s,
                drag_scale: shot.drag_scale,
            },
            exit_s,
            struck: false,
            crossed_zone: false,
            last_face_distance_m: f64::INFINITY,
        });
        TruthEvent::Launched {
            t_s,
            speed_mps,
            tilt_from_vertical_rad: tilt,
            azimuth_rad: azimuth,
        }
    }

    /// The paddle face's tilt: the motor's, less the backlash where the
    /// load presses the face (the torque the drive must give to hold it
    /// against gravity and the swing's centrifugal torque; the transit
    /// across the gap is not modelled).
    pub(super) fn face_tilt_rad(&self) -> f64 {
        let th2 = self.state.position_rad[1];
        let b = self.effects.get("tilt.backlash_rad");
        if b == 0.0 {
            return th2;
        }
        let load_nm = self.model.gravity_nm(th2)[1]
            + self.model.coupling_nm(th2, self.state.velocity_rad_s)[1];
        th2 - 0.5 * b * (load_nm / 0.01).tanh()
    }

    /// Where a marker ball fixed on the face's centre is: on the face's
    /// normal (its swing side), a ball's radius out, pan frame, m.
    pub(super) fn marker_position_m(&self) -> Vector3<f64> {
        let (th1, th2) = (self.state.position_rad[0], self.face_tilt_rad());
        let r = self.p.paddle.radius_from_pan_axis_m;
        let zone = self.p.strike.zone_height_m;
        let centre = Vector3::new(r * th1.cos(), r * th1.sin(), zone);
        let tangent = Vector3::new(-th1.sin(), th1.cos(), 0.0);
        let normal = tangent * th2.cos() + Vector3::z() * th2.sin();
        centre + normal * (self.p.ball.diameter_m / 2.0)
    }

    /// The marker's path for the cameras, one period on: a "flight" that
    /// starts when the marker is fixed and ends when it is taken off (a
    /// launch takes it off: the technician does before launching).
    pub(super) fn step_marker(&mut self, t_s: f64) {
        use std::sync::atomic::Ordering;
        let on = self.marker.load(Ordering::Relaxed) && self.ball.is_none();
        if on {
            let at = self.marker_position_m();
            if self.marker_live {
                self.flights.record(t_s, Some(at));
            } else {
                self.flights.launch(t_s, t_s, self.period_s, at);
                self.marker_live = true;
            }
        } else if self.marker_live && self.ball.is_none() {
            self.flights.record(t_s, None);
            self.marker_live = false;
        }
    }

    /// The torque the joints get over the next `dt` for the amplifiers'
    /// commanded torque: the amplifier's first-order lag (its bandwidth),
    /// and the Stribeck part of friction (stiction falling to the Coulomb
    /// level over the Stribeck speed) that the model's Karnopp switch drops
    /// at once. Nothing changes with both at their nominal zero.
    pub(super) fn drive_torque_nm(&mut self, command_nm: [f64; 2], dt: f64) -> [f64; 2] {
        let mut out = command_nm;
        for (i, axis) in ["pan", "tilt"].into_iter().enumerate() {
            let tau = self
                .effects
                .get(&format!("{axis}.amplifier_time_constant_s"));
            if tau > 0.0 {
                // The mean over the step of a first-order response to a step
                // in the command, and where it ends.
                let x = dt / tau;
                let decay = (-x).exp();
                let from = self.amplifier_torque_nm[i];
                out[i] = command_nm[i] + (from - command_nm[i]) * (1.0 - decay) / x;
                self.amplifier_torque_nm[i] = command_nm[i] + (from - command_nm[i]) * decay;
            }
            let vs = self
                .effects
                .get(&format!("{axis}.friction.stribeck_velocity_rad_s"));
            let v = self.state.velocity_rad_s[i];
            if vs > 0.0 && v != 0.0 && !self.state.stuck[i] {
                let f = &self.model.friction[i];
                let coulomb = if v > 0.0 {
                    f.coulomb_positive_nm
                } else {
                    f.coulomb_negative_nm
                };
                let excess = (f.stiction_nm - coulomb).max(0.0) * (-(v / vs).powi(2)).exp();
                // Never more than stops the joint within the step.
                let m = self.model.mass_matrix(self.state.position_rad[1]);
                let most = m[(i, i)] * v.abs() / dt;
                out[i] -= v.signum() * excess.min(most);
            }
        }
        out
    }

    /// A point's horizontal offset from the launch point along the paddle's
    /// radius and its swing direction at the strike angle.
    fn offsets(&self, at: &Vector3<f64>) -> (f64, f64) {
        let a = self.p.strike.pan_strike_angle_rad;
        let r = self.p.paddle.radius_from_pan_axis_m;
        let (radial, swing) = (
            Vector3::new(a.cos(), a.sin(), 0.0),
            Vector3::new(-a.sin(), a.cos(), 0.0),
        );
        let d = at - radial * r;
        (d.dot(&radial), d.dot(&swing))
    }

    /// Advance the ball one step; report what happened to it.
    pub(super) fn step_ball(&mut self, t_s: f64, dt: f64) -> Option<TruthEvent> {
        let mut b = self.ball?;
        // In the tube until it leaves: it is at the launch point, unseen.
        if t_s + dt <= b.exit_s {
            self.flights.record(t_s + dt, Some(b.s.position_m));
            return None;
        }
        let (t0, h) = if t_s < b.exit_s {
            (b.exit_s, t_s + dt - b.exit_s)
        } else {
            (t_s, dt)
        };
        let p0 = b.s.position_m;
        self.ball_physics
            .step(t0 + self.wind_clock_offset_s, h, &mut b.s);
        let mut event = None;
        let zone = self.p.strike.zone_height_m;
        if !b.crossed_zone
            && !b.struck
            && b.s.velocity_mps.z < 0.0
            && p0.z > zone
            && b.s.position_m.z <= zone
        {
            b.crossed_zone = true;
            let (radial_offset_m, swing_offset_m) = self.offsets(&b.s.position_m);
            event = Some(TruthEvent::CrossedZone {
                t_s,
                speed_mps: b.s.velocity_mps.norm(),
                radial_offset_m,
                swing_offset_m,
            });
        }
        // Paddle contact: the face centre sits on the paddle circle at the
        // strike-zone height; its normal leans up from the swing direction by the tilt.
        if !b.struck {
            let (th1, th2) = (self.state.position_rad[0], self.face_tilt_rad());
            let (w1, w2) = (self.state.velocity_rad_s[0], self.state.velocity_rad_s[1]);
            let r = self.p.paddle.radius_from_pan_axis_m;
            let centre = Vector3::new(r * th1.cos(), r * th1.sin(), zone);
            let tangent = Vector3::new(-th1.sin(), th1.cos(), 0.0);
            let normal = tangent * th2.cos() + Vector3::z() * th2.sin();
            let rel = b.s.position_m - centre;
            let d = rel.dot(&normal);
            let radius = self.p.ball.diameter_m / 2.0;
            let in_face = (rel - normal * d).norm() <= self.p.paddle.face_radius_m;
            // A contact is the ball's surface reaching the face from either
            // side while over it: the previous period it was over the face
            // and further than its radius away. A ball that rises into the
            // face's disc edge-on (from beyond its rim) passes: the rim is
            // not modelled, and a paddle at rest beside the launch column
            // must not catch the ball on its way up.
            let last = b.last_face_distance_m;
            if in_face && d.abs() <= radius && last.is_finite() && last.abs() > radius {
                // The face's normal on the ball's side.
                let normal = normal * last.signum();
                // The contact point: the ball's centre projected onto the face.
                // Its velocity: the swing about the pan axis (ω1·ẑ × c) plus
                // the face turning about the tilt axis, which runs radially
                // through the face centre (ω2·r̂ × (c − centre)).
                let contact = b.s.position_m - normal * (d * last.signum());
                let radial = Vector3::new(th1.cos(), th1.sin(), 0.0);
                let paddle_v =
                    Vector3::z().cross(&contact) * w1 + radial.cross(&(contact - centre)) * w2;
                if let Some(v_out) =
                    self.impact
                        .outgoing_velocity(b.s.velocity_mps, paddle_v, normal)
                {
                    // Spin from the tangential impulse at the contact point,
                    // −R·n̂ from the centre, on a thin shell (I = ⅔·m·R²):
                    // Δω = −(3 / 2R)·n̂ × Δv_t.
                    let dv = v_out - b.s.velocity_mps;
                    let dv_t = dv - normal * dv.dot(&normal);
                    b.s.spin_rad_s += -normal.cross(&dv_t) * (1.5 / radius);
                    // The ball pushes back on the face: its impulse −m·Δv
                    // at the contact point, as generalised impulses on the
                    // pan (the point moves ẑ × c per unit pan speed) and the
                    // tilt (r̂ × (c − centre) per unit tilt speed), changes
                    // the joints' speeds by M⁻¹·[τ₁, τ₂] (what the pan
                    // encoder can feel of a contact).
                    let impulse = -dv * self.p.ball.mass_kg;
                    let tau = nalgebra::Vector2::new(
                        Vector3::z().cross(&contact).dot(&impulse),
                        radial.cross(&(contact - centre)).dot(&impulse),
                    );
                    if let Some(m_inv) = self
                        .model
                        .mass_matrix(self.state.position_rad[1])
                        .try_inverse()
                    {
                        let dq = m_inv * tau;
                        self.state.velocity_rad_s[0] += dq[0];
                        self.state.velocity_rad_s[1] += dq[1];
                    }
                    b.s.velocity_mps = v_out;
                    b.struck = true;
                    let on_face = contact - centre;
                    let (radial_offset_m, swing_offset_m) = self.offsets(&b.s.position_m);
                    event = Some(TruthEvent::Struck {
                        t_s,
                        height_m: b.s.position_m.z,
                        paddle_speed_mps: paddle_v.norm(),
                        ball_speed_mps: v_out.norm(),
                        face_offset_m: (on_face - normal * on_face.dot(&normal)).norm(),
                        radial_offset_m,
                        swing_offset_m,
                        pan_velocity_rad_s: w1,
                        tilt_velocity_rad_s: w2,
                    });
                }
            }
            b.last_face_distance_m = if in_face { d } else { f64::INFINITY };
        }
        let floor = -self.p.launcher.height_above_floor_m;
        if b.s.position_m.z <= floor {
            let a = self.p.strike.pan_strike_angle_rad;
            let r = self.p.paddle.radius_from_pan_axis_m;
            let launch = Vector3::new(r * a.cos(), r * a.sin(), 0.0);
            let dxy = (b.s.position_m - launch).xy();
            let (lateral_m, range_m) = self.offsets(&b.s.position_m);
            self.ball = None;
            self.flights.record(t_s + dt, None);
            return Some(TruthEvent::Landed {
                t_s,
                distance_m: dxy.norm(),
                range_m,
                lateral_m,
            });
        }
        self.flights.record(t_s + dt, Some(b.s.position_m));
        self.ball = Some(b);
        event
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::flight::FlightLog;
    use crate::sim::rig::SimOptions;

    /// The ball pushes back on the face: what the paddle loses of its
    /// angular momentum about the pan axis the ball gains, so the swing
    /// slows by a little (about a tenth of a rad/s on the report's arm).
    #[test]
    fn the_ball_pushes_back_on_the_face() {
        let loaded = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t").unwrap();
        let world = crate::sim::world::World::exact(&loaded.profile);
        let (tx, _rx) = crossbeam_channel::unbounded();
        let mut s = super::super::state::LoopState::new(
            &loaded.profile,
            &world,
            &SimOptions::simulated(1),
            tx,
            FlightLog::shared(),
        );
        let plant = &mut s.plant;
        let tilt = 1.0_f64;
        plant.state.position_rad = [0.0, tilt];
        plant.state.velocity_rad_s = [3.0, 0.0];
        let zone = plant.p.strike.zone_height_m;
        let radius = plant.p.ball.diameter_m / 2.0;
        let centre = Vector3::new(plant.p.paddle.radius_from_pan_axis_m, 0.0, zone);
        let normal = Vector3::new(0.0, tilt.cos(), tilt.sin());
        let v_in = Vector3::new(0.0, 0.0, -4.7);
        plant.ball = Some(BallSim {
            s: BallState {
                position_m: centre + normal * (radius + 0.002),
                velocity_mps: v_in,
                spin_rad_s: Vector3::zeros(),
                drag_scale: 1.0,
            },
            exit_s: 0.0,
            struck: false,
            crossed_zone: true,
            last_face_distance_m: radius + 0.006,
        });
        let before = plant.state.velocity_rad_s;
        let m = plant.model.mass_matrix(tilt);
        let ev = plant.step_ball(1.0, 1e-3);
        assert!(matches!(ev, Some(TruthEvent::Struck { .. })), "{ev:?}");
        let b = plant.ball.unwrap();
        let dv = b.s.velocity_mps - v_in;
        let dq = nalgebra::Vector2::new(
            plant.state.velocity_rad_s[0] - before[0],
            plant.state.velocity_rad_s[1] - before[1],
        );
        // The pan slowed, by a little.
        assert!(dq[0] < -0.02 && dq[0] > -0.5, "{dq}");
        // Angular momentum about the pan axis: the paddle's change and the
        // ball's (at the contact point, its centre less R·n̂) cancel.
        let contact = b.s.position_m - normal * radius;
        let ball_l = contact.cross(&(dv * plant.p.ball.mass_kg)).z;
        let paddle_l = (m * dq)[0];
        assert!(
            (ball_l + paddle_l).abs() < 0.02 * ball_l.abs() + 1e-12,
            "ball {ball_l}, paddle {paddle_l}"
        );
    }
}
