//! Linear-quadratic regulator gains, continuous and discrete, from the Riccati
//! solvers: the state feedback u = −Kx that minimises ∫(xᵀQx + uᵀRu) (or its
//! sum over samples). The closed-loop eigenvalues come back with the gain so a
//! design can be judged without recomputing them.

use super::riccati::{self, RiccatiError};
use nalgebra::{Complex, DMatrix};

/// An LQR design: gain, Riccati solution (the cost-to-go xᵀPx), and the
/// eigenvalues of A − BK (s-plane for continuous, z-plane for discrete).
#[derive(Debug, Clone, PartialEq)]
pub struct LqrDesign {
    pub k: DMatrix<f64>,
    pub p: DMatrix<f64>,
    pub closed_loop_eigenvalues: Vec<Complex<f64>>,
}

fn finish(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    k: DMatrix<f64>,
    p: DMatrix<f64>,
) -> Result<LqrDesign, RiccatiError> {
    let closed_loop_eigenvalues = riccati::eigenvalues(&(a - b * &k))?;
    Ok(LqrDesign {
        k,
        p,
        closed_loop_eigenvalues,
    })
}

/// Continuous LQR: K = R⁻¹BᵀP with P from the CARE.
pub fn lqr_continuous(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<LqrDesign, RiccatiError> {
    let p = riccati::care(a, b, q, r)?;
    // R was checked symmetric positive definite by the solver: Cholesky applies.
    let k = r
        .clone()
        .cholesky()
        .map(|c| c.solve(&(b.transpose() * &p)))
        .ok_or(RiccatiError::Singular { matrix: "r" })?;
    finish(a, b, k, p)
}

/// Discrete LQR: K = (BᵀPB + R)⁻¹BᵀPA with P from the DARE.
pub fn lqr_discrete(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<LqrDesign, RiccatiError> {
    let p = riccati::dare(a, b, q, r)?;
    let btp = b.transpose() * &p;
    let k = (&btp * b + r)
        .lu()
        .solve(&(btp * a))
        .ok_or(RiccatiError::Singular {
            matrix: "BᵀPB + R"
        })?;
    finish(a, b, k, p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn double_integrator_gain_is_closed_form() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let d = lqr_continuous(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1)).unwrap();
        assert!((d.k[(0, 0)] - 1.0).abs() < 1e-12);
        assert!((d.k[(0, 1)] - 3f64.sqrt()).abs() < 1e-12);
        // s² + √3 s + 1: s = (−√3 ± i)/2.
        for l in &d.closed_loop_eigenvalues {
            assert!((l.re + 3f64.sqrt() / 2.0).abs() < 1e-12);
            assert!((l.im.abs() - 0.5).abs() < 1e-12);
        }
    }
}
