//! The fit of a sweep's points: the inertia correction of an energy-balance
//! sweep, then the friction line per direction.

use super::Sweep;
use crate::ident::fit::{fit_both, DirectionFit, FitError, Flag, FrictionFit, FrictionPoint};
use crate::model::dynamics::JointFriction;

impl Sweep {
    /// Fit the points recorded so far.
    ///
    /// An energy-balance sweep charges the other axis's losses with that
    /// axis's identification, whose own error its fit cannot see: with a
    /// relative standard error set, each coefficient's interval is widened
    /// by the shift a one-σ error of the other axis's friction makes in it
    /// (in quadrature, at the interval's own t quantile).
    pub fn fit(&self, drop_flagged: bool) -> Result<FrictionFit, FitError> {
        let mut fit = self.fit_with_other_friction_error(0.0, drop_flagged)?;
        let s = self.other_friction_rel_sigma;
        if s > 0.0 {
            let shifted = self.fit_with_other_friction_error(s, drop_flagged)?;
            widen(&mut fit.positive, &shifted.positive);
            widen(&mut fit.negative, &shifted.negative);
        }
        // A staircase sweep (the pan's) compensates each point's inertial
        // torque with the profile's inertia, uncorrected: its tolerance
        // moves every point that had not settled the same way.
        let si = self.inertia_rel_sigma;
        if !self.cfg.energy_balance && si > 0.0 {
            let shifted = self.fit_with_inertia_error(si, drop_flagged)?;
            widen(&mut fit.positive, &shifted.positive);
            widen(&mut fit.negative, &shifted.negative);
        }
        Ok(fit)
    }

    /// The inertia correction of an energy-balance sweep: the spinning tilt
    /// never reaches a steady speed below its velocity cap, so each window's
    /// kinetic-energy change (from the profile's mass matrix) is large beside
    /// the friction it balances, and a few per cent of inertia error would
    /// move the Coulomb estimate by tens of per cent. The windows along each
    /// spin-up carry the information to correct it: torque = a_dir + b_dir·ω +
    /// ε·kinetic, fitted jointly over both directions; ε is the relative
    /// error of the model's inertia (world / profile − 1). `None` for sweeps
    /// without an energy balance or too few points.
    pub fn inertia_correction(&self) -> Option<f64> {
        self.inertia_correction_for(&self.points_with_other_error(0.0))
    }

    fn points_with_other_error(&self, relative_error: f64) -> Vec<(FrictionPoint, Vec<Flag>, f64)> {
        self.points
            .iter()
            .map(|p| {
                let mut q = p.point;
                q.torque_nm -= relative_error * p.other_loss_nm;
                (q, p.flags.clone(), p.inertial_nm)
            })
            .collect()
    }

    fn inertia_correction_for(&self, pts: &[(FrictionPoint, Vec<Flag>, f64)]) -> Option<f64> {
        // The pan's staircase is close to steady: its inertial terms are
        // small and noisy, and correcting them makes its estimate worse.
        if !self.cfg.energy_balance || pts.len() < 6 {
            return None;
        }
        let mut ata = nalgebra::SMatrix::<f64, 5, 5>::zeros();
        let mut atb = nalgebra::SVector::<f64, 5>::zeros();
        for (q, _, kinetic) in pts {
            let pos = q.velocity_rad_s > 0.0;
            let mut row = nalgebra::SVector::<f64, 5>::zeros();
            if pos {
                row[0] = 1.0;
                row[1] = q.velocity_rad_s;
            } else {
                row[2] = 1.0;
                row[3] = q.velocity_rad_s;
            }
            row[4] = *kinetic;
            ata += row * row.transpose();
            atb += row * q.torque_nm;
        }
        // Steady points carry no inertial term: then there is nothing to correct.
        if ata[(4, 4)] <= 1e-9 * ata.trace() {
            return None;
        }
        let x = ata.svd(true, true).solve(&atb, 1e-12).ok()?;
        (x[4].is_finite() && x[4].abs() < 0.5).then_some(x[4])
    }

    /// The fit again with the other axis's friction losses scaled by
    /// `1 + relative_error` (each point's charge for them is linear in the
    /// coefficients): how much the result leans on the other axis's friction.
    /// Energy-balance sweeps are corrected for the inertia error first.
    pub fn fit_with_other_friction_error(
        &self,
        relative_error: f64,
        drop_flagged: bool,
    ) -> Result<FrictionFit, FitError> {
        let raw = self.points_with_other_error(relative_error);
        let eps = self.inertia_correction_for(&raw).unwrap_or(0.0);
        let pts: Vec<(FrictionPoint, Vec<Flag>)> = raw
            .into_iter()
            .map(|(mut q, f, kinetic)| {
                q.torque_nm -= eps * kinetic;
                (q, f)
            })
            .collect();
        let b = [
            self.breakaway_v[0].unwrap_or(0.0),
            self.breakaway_v[1].unwrap_or(0.0),
        ];
        fit_both(&pts, b, drop_flagged)
    }
}

impl Sweep {
    /// The fit with each point's inertial compensation `1 + relative_error`
    /// times the profile's (the inertia that far off).
    fn fit_with_inertia_error(
        &self,
        relative_error: f64,
        drop_flagged: bool,
    ) -> Result<FrictionFit, FitError> {
        let pts: Vec<(FrictionPoint, Vec<Flag>)> = self
            .points
            .iter()
            .map(|p| {
                let mut q = p.point;
                q.torque_nm -= relative_error * p.inertial_nm;
                (q, p.flags.clone())
            })
            .collect();
        let b = [
            self.breakaway_v[0].unwrap_or(0.0),
            self.breakaway_v[1].unwrap_or(0.0),
        ];
        fit_both(&pts, b, drop_flagged)
    }
}

/// Where the profile does not say how well its mass properties are known:
/// CAD estimates, ~5 % (uniform).
const DEFAULT_MASS_PROPERTIES_REL: f64 = 0.05;

/// The relative standard deviation of the profile's mass properties: the
/// largest declared in its `[uncertainty]` for a link's mass or inertia or
/// a motor's inertia (uniform spreads), or the default.
pub(super) fn mass_properties_rel_sigma(p: &crate::profile::Profile) -> f64 {
    let is_mass = |k: &str| {
        (k.starts_with("link_") && (k.ends_with("_kg_m2") || k.ends_with("mass_kg")))
            || k.ends_with("motor_inertia_kg_m2")
    };
    let rel = p
        .uncertainty
        .iter()
        .filter(|(k, _)| is_mass(k))
        .filter_map(|(_, spec)| spec.relative)
        .map(f64::abs)
        .fold(f64::NAN, f64::max);
    let rel = if rel.is_finite() {
        rel
    } else {
        DEFAULT_MASS_PROPERTIES_REL
    };
    rel / 3f64.sqrt()
}

/// An axis's friction from its identification (Coulomb and viscous per
/// direction) and break-away voltages, at `torque_per_volt_nm_per_v`.
pub fn friction_from_fit(
    fit: &FrictionFit,
    breakaway_v: [Option<f64>; 2],
    torque_per_volt_nm_per_v: f64,
) -> JointFriction {
    let b = breakaway_v[0]
        .unwrap_or(0.0)
        .max(breakaway_v[1].unwrap_or(0.0));
    JointFriction {
        coulomb_positive_nm: fit.positive.coulomb_nm,
        viscous_positive_nm_s_per_rad: fit.positive.viscous_nm_s_per_rad,
        coulomb_negative_nm: fit.negative.coulomb_nm,
        viscous_negative_nm_s_per_rad: fit.negative.viscous_nm_s_per_rad,
        stiction_nm: (b * torque_per_volt_nm_per_v)
            .max(fit.positive.coulomb_nm)
            .max(fit.negative.coulomb_nm),
    }
}

/// Widen `fit`'s intervals by the shift of `shifted` (the fit with the other
/// axis's friction one σ off), added in quadrature to each half-width.
fn widen(fit: &mut DirectionFit, shifted: &DirectionFit) {
    let grow = |ci: &mut [f64; 2], centre: f64, se: &mut f64, shift: f64| {
        let h = 0.5 * (ci[1] - ci[0]);
        let t = if *se > 0.0 { h / *se } else { 1.96 };
        let se_new = (se.powi(2) + shift.powi(2)).sqrt();
        let h_new = t * se_new;
        *se = se_new;
        *ci = [centre - h_new, centre + h_new];
    };
    let dc = shifted.coulomb_nm - fit.coulomb_nm;
    let dv = shifted.viscous_nm_s_per_rad - fit.viscous_nm_s_per_rad;
    grow(
        &mut fit.coulomb_ci95_nm,
        fit.coulomb_nm,
        &mut fit.coulomb_se_nm,
        dc,
    );
    grow(
        &mut fit.viscous_ci95,
        fit.viscous_nm_s_per_rad,
        &mut fit.viscous_se,
        dv,
    );
}

/// An identification's relative standard error as one figure: the largest
/// of its four coefficients' (each from its 95 % interval at 1.96).
pub fn relative_sigma(fit: &FrictionFit) -> f64 {
    let rel = |ci: [f64; 2], v: f64| {
        if v.abs() > 0.0 {
            0.5 * (ci[1] - ci[0]).abs() / 1.96 / v.abs()
        } else {
            0.0
        }
    };
    [
        rel(fit.positive.coulomb_ci95_nm, fit.positive.coulomb_nm),
        rel(fit.positive.viscous_ci95, fit.positive.viscous_nm_s_per_rad),
        rel(fit.negative.coulomb_ci95_nm, fit.negative.coulomb_nm),
        rel(fit.negative.viscous_ci95, fit.negative.viscous_nm_s_per_rad),
    ]
    .into_iter()
    .filter(|x| x.is_finite())
    .fold(0.0, f64::max)
}
