//! `ballstriker design lqr|kalman` on fixture systems: gains and Riccati
//! solutions against references obtained another way (closed forms, or a
//! brute-force iteration of the Riccati difference/differential equation
//! written out here), and bad files rejected with status 2 and the matrix named.
//! The library functions are checked the same way, plus the optimality of K.

use assert_cmd::Command;
use ballstriker::control::{kalman, lqr, riccati::RiccatiError};
use nalgebra::DMatrix;
use serde_json::Value;
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    crate::support::fixture("design").join(name)
}

fn run_json(kind: &str, file: &str) -> Value {
    let out = Command::cargo_bin("ballstriker")
        .expect("binary builds")
        .args(["design", kind, "--system"])
        .arg(fixture(file))
        .arg("--json")
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{kind} {file}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object on stdout")
}

/// Status 2 and a one-line message on stderr containing every `needles`.
fn run_fails(kind: &str, file: PathBuf, needles: &[&str]) {
    let out = Command::cargo_bin("ballstriker")
        .expect("binary builds")
        .args(["design", kind, "--system"])
        .arg(&file)
        .arg("--json")
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2), "{}", file.display());
    assert!(out.stdout.is_empty(), "nothing on stdout on error");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    for n in needles {
        assert!(err.contains(n), "'{n}' not in: {err}");
    }
}

fn json_matrix(v: &Value) -> DMatrix<f64> {
    let rows = v.as_array().expect("array of rows");
    let nc = rows[0].as_array().expect("row").len();
    DMatrix::from_fn(rows.len(), nc, |i, j| rows[i][j].as_f64().expect("number"))
}

fn m(rows: &[&[f64]]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

/// ‖got − want‖ ≤ tol·‖want‖ (Frobenius).
fn assert_close(what: &str, got: &DMatrix<f64>, want: &DMatrix<f64>, tol: f64) {
    assert_eq!(got.shape(), want.shape(), "{what} shape");
    let err = (got - want).norm();
    assert!(
        err <= tol * want.norm(),
        "{what}: relative error {:.3e}\n got {got}\nwant {want}",
        err / want.norm()
    );
}

/// The DARE by value iteration: P ← Q + AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA from 0.
fn dare_by_iteration(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> DMatrix<f64> {
    let mut p = DMatrix::zeros(a.nrows(), a.nrows());
    for _ in 0..200_000 {
        let s = r + b.transpose() * &p * b;
        let k = s.try_inverse().expect("R + BᵀPB invertible") * b.transpose() * &p * a;
        let next = q + a.transpose() * &p * a - a.transpose() * &p * b * k;
        let next = (&next + next.transpose()) * 0.5;
        let done = (&next - &p).norm() <= 1e-15 * next.norm();
        p = next;
        if done {
            break;
        }
    }
    p
}

/// The CARE by integrating the Riccati differential equation
/// Ṗ = AᵀP + PA − PBR⁻¹BᵀP + Q from P = 0 to its steady state (RK4; its fixed
/// point is exactly where the right-hand side vanishes).
fn care_by_integration(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> DMatrix<f64> {
    let g = b * r.clone().try_inverse().expect("R invertible") * b.transpose();
    let f = |p: &DMatrix<f64>| a.transpose() * p + p * a - p * &g * p + q;
    let h = 0.01;
    let mut p = DMatrix::zeros(a.nrows(), a.nrows());
    for _ in 0..1_000_000 {
        let k1 = f(&p);
        let k2 = f(&(&p + &k1 * (h / 2.0)));
        let k3 = f(&(&p + &k2 * (h / 2.0)));
        let k4 = f(&(&p + &k3 * h));
        let next = &p + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        let next = (&next + next.transpose()) * 0.5;
        let done = (&next - &p).norm() <= 1e-15 * next.norm();
        p = next;
        if done {
            break;
        }
    }
    p
}

/// Cost xᵀSx of u = −Kx from x, S solving the Lyapunov (continuous) or Stein
/// (discrete) equation of the closed loop; ∞ when K does not stabilise.
fn closed_loop_cost(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k: &DMatrix<f64>,
    discrete: bool,
) -> DMatrix<f64> {
    let n = a.nrows();
    let ac = a - b * k;
    let rhs = q + k.transpose() * r * k;
    let id = DMatrix::<f64>::identity(n, n);
    let act = ac.transpose();
    let op = if discrete {
        DMatrix::<f64>::identity(n * n, n * n) - act.kronecker(&act)
    } else {
        id.kronecker(&act) + act.kronecker(&id)
    };
    let sign = if discrete { 1.0 } else { -1.0 };
    let vec = DMatrix::from_column_slice(n * n, 1, (rhs * sign).as_slice());
    let s = op
        .lu()
        .solve(&vec)
        .expect("closed loop has no eigenvalue pair summing to 0");
    DMatrix::from_column_slice(n, n, s.as_slice())
}

/// K is optimal: every perturbation of it costs more, from every start.
fn assert_optimal(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k: &DMatrix<f64>,
    p: &DMatrix<f64>,
    discrete: bool,
) {
    let s = closed_loop_cost(a, b, q, r, k, discrete);
    assert_close("cost of K equals P", &s, p, 1e-9);
    for (i, j) in (0..k.nrows()).flat_map(|i| (0..k.ncols()).map(move |j| (i, j))) {
        for delta in [1e-3, -1e-3] {
            let mut kp = k.clone();
            kp[(i, j)] += delta;
            let sp = closed_loop_cost(a, b, q, r, &kp, discrete);
            let extra = &sp - p;
            let min_eig = extra.symmetric_eigen().eigenvalues.min();
            assert!(
                min_eig > -1e-12 * p.norm(),
                "K({i},{j}){delta:+} lowers the cost: {min_eig:e}"
            );
        }
    }
}

#[test]
fn lqr_double_integrator_matches_the_closed_form() {
    let v = run_json("lqr", "lqr_double_integrator.toml");
    let s3 = 3f64.sqrt();
    assert_eq!(v["discrete"], Value::Bool(false));
    assert_close("K", &json_matrix(&v["k"]), &m(&[&[1.0, s3]]), 1e-9);
    assert_close(
        "P",
        &json_matrix(&v["p"]),
        &m(&[&[s3, 1.0], &[1.0, s3]]),
        1e-9,
    );
    let eigs = v["closed_loop_eigenvalues"]
        .as_array()
        .expect("eigenvalues");
    assert_eq!(eigs.len(), 2);
    for e in eigs {
        let (re, im) = (e["re"].as_f64().unwrap(), e["im"].as_f64().unwrap());
        assert!(
            (re + s3 / 2.0).abs() < 1e-9 && (im.abs() - 0.5).abs() < 1e-9,
            "{e}"
        );
    }
}

#[test]
fn lqr_scalar_discrete_matches_the_closed_form() {
    let v = run_json("lqr", "lqr_scalar_discrete.toml");
    assert_eq!(v["discrete"], Value::Bool(true));
    let (a, b, q, r): (f64, f64, f64, f64) = (1.5, 0.7, 2.0, 0.3);
    // b²x² + (r(1 − a²) − qb²)x − qr = 0, positive root; K = bxa/(r + b²x).
    let c1 = r * (1.0 - a * a) - q * b * b;
    let x = (-c1 + (c1 * c1 + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b);
    let k = b * x * a / (r + b * b * x);
    assert_close("P", &json_matrix(&v["p"]), &m(&[&[x]]), 1e-9);
    assert_close("K", &json_matrix(&v["k"]), &m(&[&[k]]), 1e-9);
    let pole = v["closed_loop_eigenvalues"][0]["re"].as_f64().unwrap();
    assert!((pole - (a - b * k)).abs() < 1e-9);
}

#[test]
fn lqr_discrete_double_integrator_matches_value_iteration() {
    let v = run_json("lqr", "lqr_discrete_double_integrator.toml");
    let a = m(&[&[1.0, 0.1], &[0.0, 1.0]]);
    let b = m(&[&[0.005], &[0.1]]);
    let q = m(&[&[1.0, 0.0], &[0.0, 0.1]]);
    let r = m(&[&[0.01]]);
    let p_ref = dare_by_iteration(&a, &b, &q, &r);
    let k_ref =
        (&r + b.transpose() * &p_ref * &b).try_inverse().unwrap() * b.transpose() * &p_ref * &a;
    assert_close("P", &json_matrix(&v["p"]), &p_ref, 1e-9);
    assert_close("K", &json_matrix(&v["k"]), &k_ref, 1e-9);
    let d = lqr::lqr_discrete(&a, &b, &q, &r).unwrap();
    assert_optimal(&a, &b, &q, &r, &d.k, &d.p, true);
    assert!(d.closed_loop_eigenvalues.iter().all(|l| l.norm() < 1.0));
}

#[test]
fn lqr_three_state_matches_the_riccati_differential_equation() {
    let v = run_json("lqr", "lqr_three_state.toml");
    let a = m(&[&[0.1, 1.0, -0.3], &[-2.0, -0.2, 0.5], &[0.0, 0.3, 0.7]]);
    let b = m(&[&[0.0, 1.0], &[1.0, 0.0], &[0.3, 0.2]]);
    let q = m(&[&[2.0, 0.0, 0.0], &[0.0, 1.0, 0.0], &[0.0, 0.0, 0.5]]);
    let r = m(&[&[1.0, 0.2], &[0.2, 0.5]]);
    let p_ref = care_by_integration(&a, &b, &q, &r);
    let k_ref = r.clone().try_inverse().unwrap() * b.transpose() * &p_ref;
    assert_close("P", &json_matrix(&v["p"]), &p_ref, 1e-9);
    assert_close("K", &json_matrix(&v["k"]), &k_ref, 1e-9);
    assert!(v["riccati_residual"].as_f64().unwrap() < 1e-9);
    let d = lqr::lqr_continuous(&a, &b, &q, &r).unwrap();
    assert_optimal(&a, &b, &q, &r, &d.k, &d.p, false);
    assert!(d.closed_loop_eigenvalues.iter().all(|l| l.re < 0.0));
}

#[test]
fn kalman_continuous_matches_the_closed_form() {
    let v = run_json("kalman", "kalman_double_integrator.toml");
    let s3 = 3f64.sqrt();
    assert_eq!(v["discrete"], Value::Bool(false));
    assert!(
        v.get("m").is_none(),
        "no update gain for a continuous filter"
    );
    assert_close("L", &json_matrix(&v["l"]), &m(&[&[s3], &[1.0]]), 1e-9);
    assert_close(
        "P",
        &json_matrix(&v["p"]),
        &m(&[&[s3, 1.0], &[1.0, s3]]),
        1e-9,
    );
}

#[test]
fn kalman_discrete_matches_the_covariance_recursion() {
    let v = run_json("kalman", "kalman_discrete.toml");
    let a = m(&[&[1.0, 0.1], &[0.0, 1.0]]);
    let c = m(&[&[1.0, 0.0]]);
    let w = m(&[&[1e-4, 0.0], &[0.0, 1e-2]]);
    let vv = m(&[&[0.01]]);
    // The a-priori covariance recursion, run to its fixed point:
    // P ← APAᵀ − APCᵀ(CPCᵀ + V)⁻¹CPAᵀ + W.
    let mut p = DMatrix::<f64>::identity(2, 2);
    for _ in 0..100_000 {
        let s = &c * &p * c.transpose() + &vv;
        let gain = &a * &p * c.transpose() * s.try_inverse().unwrap();
        let next = &a * &p * a.transpose() - &gain * &c * &p * a.transpose() + &w;
        let next = (&next + next.transpose()) * 0.5;
        let done = (&next - &p).norm() <= 1e-16 * next.norm();
        p = next;
        if done {
            break;
        }
    }
    let s_inv = (&c * &p * c.transpose() + &vv).try_inverse().unwrap();
    let m_ref = &p * c.transpose() * &s_inv;
    let l_ref = &a * &m_ref;
    assert_eq!(v["discrete"], Value::Bool(true));
    assert_close("P", &json_matrix(&v["p"]), &p, 1e-9);
    assert_close("M", &json_matrix(&v["m"]), &m_ref, 1e-9);
    assert_close("L", &json_matrix(&v["l"]), &l_ref, 1e-9);
    let d = kalman::kalman_discrete(&a, &c, &w, &vv).unwrap();
    assert!(d.observer_eigenvalues.iter().all(|l| l.norm() < 1.0));
}

#[test]
fn text_summary_shows_the_gain() {
    let out = Command::cargo_bin("ballstriker")
        .unwrap()
        .args(["design", "lqr", "--system"])
        .arg(fixture("lqr_double_integrator.toml"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("K =") && text.contains("1.732051e0"),
        "{text}"
    );
    assert!(text.contains("continuous"), "{text}");
}

#[test]
fn bad_files_give_status_2_naming_the_matrix() {
    run_fails("lqr", fixture("singular_r.toml"), &["matrix r", "singular"]);
    run_fails(
        "lqr",
        fixture("mismatched_b.toml"),
        &["matrix b", "expected 2x1, got 3x1"],
    );
    run_fails("lqr", fixture("non_square_a.toml"), &["matrix a", "2x3"]);
    run_fails("lqr", fixture("ragged_q.toml"), &["matrix q", "ragged"]);
    run_fails("lqr", fixture("unstabilisable.toml"), &["not stabilisable"]);
    run_fails(
        "kalman",
        fixture("kalman_singular_v.toml"),
        &["matrix v", "singular"],
    );
    run_fails(
        "kalman",
        fixture("kalman_mismatched_c.toml"),
        &["matrix c", "expected 1x2, got 1x3"],
    );
    // An LQR file is not a Kalman file: its b is an unknown key there.
    run_fails(
        "kalman",
        fixture("lqr_double_integrator.toml"),
        &["unknown key 'b'"],
    );
    run_fails("lqr", fixture("bad_syntax.toml"), &["TOML"]);
    run_fails("lqr", fixture("no_such_file.toml"), &["cannot read"]);
}

#[test]
fn library_errors_are_typed() {
    let a = m(&[&[1.0, 0.0], &[0.0, -1.0]]);
    let b = m(&[&[0.0], &[1.0]]);
    let q = DMatrix::identity(2, 2);
    let r = m(&[&[1.0]]);
    assert!(matches!(
        lqr::lqr_continuous(&a, &b, &q, &r),
        Err(RiccatiError::NotStabilizable { .. })
    ));
    let ad = m(&[&[1.5, 0.0], &[0.0, 0.5]]);
    assert!(matches!(
        lqr::lqr_discrete(&ad, &b, &q, &r),
        Err(RiccatiError::NotStabilizable { .. })
    ));
    assert_eq!(
        lqr::lqr_discrete(&ad, &m(&[&[0.0], &[1.0], &[0.0]]), &q, &r).unwrap_err(),
        RiccatiError::Dimension {
            matrix: "b",
            expected: (2, 1),
            got: (3, 1)
        }
    );
    assert!(matches!(
        kalman::kalman_continuous(&a, &m(&[&[0.0, 1.0]]), &q, &r),
        Err(RiccatiError::NotDetectable { .. })
    ));
    assert!(matches!(
        kalman::kalman_discrete(&ad, &m(&[&[1.0, 0.0]]), &q, &DMatrix::identity(2, 2)),
        Err(RiccatiError::Dimension { matrix: "v", .. })
    ));
}
