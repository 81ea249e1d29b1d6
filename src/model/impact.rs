//! The paddle impact: a rigid-body collision of a hollow ball with the paddle
//! face, with a coefficient of restitution along the face normal and Coulomb
//! friction along the face, the tangential change capped at rolling without
//! slip (a thin spherical shell, I = 2/3·m·r², loses at most 2/5 of its sliding
//! speed). Pure vector maths; the simulated rig decides when contact happens.

use nalgebra::Vector3;

/// Restitution and friction of the ball on the paddle face.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpactModel {
    pub restitution: f64,
    pub tangential_friction: f64,
}

impl ImpactModel {
    pub fn from_profile(p: &crate::profile::Profile) -> Self {
        Self {
            restitution: p.impact.restitution,
            tangential_friction: p.impact.tangential_friction,
        }
    }

    /// The ball's velocity after hitting a face with unit normal `normal`
    /// (pointing out of the face towards the ball) whose contact point moves at
    /// `paddle_velocity_mps`. Returns `None` when the ball is not approaching the face.
    pub fn outgoing_velocity(
        &self,
        ball_velocity_mps: Vector3<f64>,
        paddle_velocity_mps: Vector3<f64>,
        normal: Vector3<f64>,
    ) -> Option<Vector3<f64>> {
        let n = normal.try_normalize(1e-12)?;
        let w = ball_velocity_mps - paddle_velocity_mps;
        let wn = w.dot(&n);
        if wn >= 0.0 {
            return None;
        }
        let wt = w - n * wn;
        let wt_len = wt.norm();
        let dt = (self.tangential_friction * (1.0 + self.restitution) * -wn).min(0.4 * wt_len);
        let wt_after = if wt_len > 0.0 {
            wt * (1.0 - dt / wt_len)
        } else {
            wt
        };
        Some(paddle_velocity_mps + n * (-self.restitution * wn) + wt_after)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn head_on_bounce_scales_by_restitution() {
        let m = ImpactModel {
            restitution: 0.8,
            tangential_friction: 0.3,
        };
        let out = m
            .outgoing_velocity(Vector3::new(0.0, 0.0, -5.0), Vector3::zeros(), Vector3::z())
            .unwrap();
        assert!((out - Vector3::new(0.0, 0.0, 4.0)).norm() < 1e-12);
    }

    #[test]
    fn moving_paddle_adds_speed() {
        let m = ImpactModel {
            restitution: 0.8,
            tangential_friction: 0.0,
        };
        // Paddle moving +x at 3 m/s into a ball at rest, face normal +x.
        let out = m
            .outgoing_velocity(Vector3::zeros(), Vector3::new(3.0, 0.0, 0.0), Vector3::x())
            .unwrap();
        assert!((out.x - 3.0 * 1.8).abs() < 1e-12);
    }

    #[test]
    fn friction_never_reverses_sliding() {
        let m = ImpactModel {
            restitution: 0.9,
            tangential_friction: 5.0,
        };
        let out = m
            .outgoing_velocity(Vector3::new(2.0, 0.0, -5.0), Vector3::zeros(), Vector3::z())
            .unwrap();
        assert!((out.x - 1.2).abs() < 1e-12, "{}", out.x);
    }

    #[test]
    fn separating_ball_is_no_impact() {
        let m = ImpactModel {
            restitution: 0.8,
            tangential_friction: 0.3,
        };
        assert!(m
            .outgoing_velocity(Vector3::new(0.0, 0.0, 1.0), Vector3::zeros(), Vector3::z())
            .is_none());
    }
}
