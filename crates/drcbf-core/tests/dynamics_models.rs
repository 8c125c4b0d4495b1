//! Analytic models: Jacobians against central finite differences, parameter validation,
//! and the RK4 integrator against closed-form solutions.

use drcbf_core::dynamics::{
    rk4_step, ControlAffine, DynamicsError, PlanarQuadcopter, QuadcopterParams, RobotModel,
    Unicycle, UnicycleParams,
};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

fn unicycle() -> Unicycle {
    Unicycle::new(UnicycleParams::symmetric(2.0, 3.0).expect("valid"))
}

fn quad() -> PlanarQuadcopter {
    PlanarQuadcopter::new(QuadcopterParams::new(0.5, 0.005, 0.2, 9.81, 10.0).expect("valid"))
}

/// Central finite difference of `x ↦ F(x)` (a vector function), column by column.
fn fd_jacobian(x: &DVector<f64>, f: impl Fn(&DVector<f64>) -> DVector<f64>) -> DMatrix<f64> {
    let h = 1e-6;
    let n = x.len();
    let m = f(x).len();
    let mut j = DMatrix::zeros(m, n);
    for i in 0..n {
        let mut xp = x.clone();
        let mut xm = x.clone();
        xp[i] += h;
        xm[i] -= h;
        j.set_column(i, &((f(&xp) - f(&xm)) / (2.0 * h)));
    }
    j
}

/// Analytic `∂f/∂x` matches central differences to 1e-7 (the FD truncation error is
/// O(h²) ≈ 1e-12 times the third derivative, rounding O(ε/h) ≈ 1e-10), and the
/// in-place `eval_into` gives exactly `f`, `g` and `∂f/∂x`.
fn check_jacobians(model: &dyn ControlAffine, x: &DVector<f64>) {
    let jf = model.jac_f(x);
    let jf_fd = fd_jacobian(x, |x| model.f(x));
    assert!((&jf - &jf_fd).amax() < 1e-7, "jac_f\n{jf}\nvs FD\n{jf_fd}");
    let (n, m) = (model.state_dim(), model.input_dim());
    // Start from garbage: eval_into must overwrite every entry.
    let mut f = DVector::from_element(n, 7.0);
    let mut g = nalgebra::DMatrix::from_element(n, m, 7.0);
    let mut j = nalgebra::DMatrix::from_element(n, n, 7.0);
    model.eval_into(x, &mut f, &mut g, &mut j);
    assert_eq!(f, model.f(x));
    assert_eq!(g, model.g(x));
    assert_eq!(j, jf);
}

proptest! {
    #[test]
    fn unicycle_jacobians_match_finite_differences(
        px in -5.0..5.0f64, py in -5.0..5.0f64, th in -7.0..7.0f64,
    ) {
        check_jacobians(&unicycle(), &DVector::from_row_slice(&[px, py, th]));
    }

    #[test]
    fn quadcopter_jacobians_match_finite_differences(
        s in prop::array::uniform6(-4.0..4.0f64),
    ) {
        check_jacobians(&quad(), &DVector::from_row_slice(&s));
    }
}

#[test]
fn unicycle_g_is_the_papers_rotation() {
    let m = unicycle();
    let th = 0.7f64;
    let x = DVector::from_row_slice(&[1.0, 2.0, th]);
    let u = DVector::from_row_slice(&[1.0, 0.5, -0.3]);
    let dx = m.xdot(&x, &u);
    assert!((dx[0] - (th.cos() * 1.0 - th.sin() * 0.5)).abs() < 1e-15);
    assert!((dx[1] - (th.sin() * 1.0 + th.cos() * 0.5)).abs() < 1e-15);
    assert!((dx[2] + 0.3).abs() < 1e-15);
}

#[test]
fn quadcopter_xdot_is_the_papers_equation() {
    let q = quad();
    let th = -0.4f64;
    let x = DVector::from_row_slice(&[0.1, 0.2, th, 0.3, -0.5, 0.7]);
    let (tr, tl) = (3.0, 1.5);
    let dx = q.xdot(&x, &DVector::from_row_slice(&[tr, tl]));
    let expect = [
        0.3,
        -0.5,
        0.7,
        (tr + tl) / 0.5 * th.sin(),
        (tr + tl) / 0.5 * th.cos() - 9.81,
        (tr - tl) * 0.2 / 0.005,
    ];
    for i in 0..6 {
        assert!((dx[i] - expect[i]).abs() < 1e-12, "component {i}");
    }
    let (lo, hi) = q.input_bounds();
    assert_eq!(lo.as_slice(), &[0.0, 0.0]);
    assert_eq!(hi.as_slice(), &[10.0, 10.0]);
}

#[test]
fn bad_parameters_are_rejected_by_name() {
    let cases: [(&str, Result<QuadcopterParams, DynamicsError>); 6] = [
        (
            "mass_kg",
            QuadcopterParams::new(0.0, 0.005, 0.2, 9.81, 10.0),
        ),
        (
            "mass_kg",
            QuadcopterParams::new(f64::NAN, 0.005, 0.2, 9.81, 10.0),
        ),
        (
            "inertia_kgm2",
            QuadcopterParams::new(0.5, -1.0, 0.2, 9.81, 10.0),
        ),
        (
            "arm_length_m",
            QuadcopterParams::new(0.5, 0.005, 0.0, 9.81, 10.0),
        ),
        (
            "gravity_mps2",
            QuadcopterParams::new(0.5, 0.005, 0.2, -1.0, 10.0),
        ),
        (
            "thrust_max_n",
            QuadcopterParams::new(0.5, 0.005, 0.2, 9.81, f64::INFINITY),
        ),
    ];
    for (name, r) in cases {
        match r {
            Err(DynamicsError::InvalidParameter { name: n, .. }) => assert_eq!(n, name),
            other => panic!("expected error naming {name}, got {other:?}"),
        }
    }
    let e = QuadcopterParams::new(-2.0, 0.005, 0.2, 9.81, 10.0).expect_err("negative mass");
    assert!(
        e.to_string().contains("mass_kg") && e.to_string().contains("-2"),
        "{e}"
    );
    assert!(matches!(
        UnicycleParams::new([-1.0, -1.0, 2.0], [1.0, 1.0, 1.0]),
        Err(DynamicsError::InvalidParameter {
            name: "omega_max_radps",
            ..
        })
    ));
    assert!(matches!(
        UnicycleParams::symmetric(f64::NAN, 1.0),
        Err(DynamicsError::InvalidParameter {
            name: "v_x_min_mps",
            ..
        })
    ));
    // The conversion into the facade's crate-wide error is tested in `src/error.rs`.
}

/// Constant (v, ω) traces a circle of radius v/ω: RK4 over 2 s with dt = 0.01 is within
/// 1e-8 of the closed form (RK4 local error O(dt⁵ ω⁴ v) ≈ 1e-12 per step).
#[test]
fn rk4_unicycle_follows_the_exact_arc() {
    let m = unicycle();
    let (v, w) = (1.2, 0.8);
    let u = DVector::from_row_slice(&[v, 0.0, w]);
    let mut x = DVector::from_row_slice(&[0.0, 0.0, 0.3]);
    let dt = 0.01;
    for _ in 0..200 {
        x = rk4_step(&m, &x, &u, dt);
    }
    let t = 2.0;
    let th0 = 0.3f64;
    let th = th0 + w * t;
    let ex = v / w * (th.sin() - th0.sin());
    let ey = -v / w * (th.cos() - th0.cos());
    assert!((x[0] - ex).abs() < 1e-8 && (x[1] - ey).abs() < 1e-8 && (x[2] - th).abs() < 1e-12);
}

/// Hover thrust keeps the quadcopter still; equal extra thrust at θ = 0 gives constant
/// upward acceleration, matched by RK4 exactly (polynomial of degree 2).
#[test]
fn rk4_quadcopter_hover_and_climb() {
    let q = RobotModel::PlanarQuadcopter(quad());
    let hover = 0.5 * 0.5 * 9.81;
    let x0 = DVector::from_row_slice(&[1.0, 2.0, 0.0, 0.0, 0.0, 0.0]);
    let mut x = x0.clone();
    for _ in 0..100 {
        x = rk4_step(&q, &x, &DVector::from_row_slice(&[hover, hover]), 0.01);
    }
    assert!((&x - &x0).amax() < 1e-12);
    let mut x = x0.clone();
    for _ in 0..100 {
        x = rk4_step(
            &q,
            &x,
            &DVector::from_row_slice(&[hover + 0.5, hover + 0.5]),
            0.01,
        );
    }
    let a = 1.0 / 0.5; // (2·0.5 N) / 0.5 kg
    assert!((x[1] - (2.0 + 0.5 * a)).abs() < 1e-10 && (x[4] - a).abs() < 1e-10);
    assert_eq!(q.state_dim(), 6);
    assert_eq!(q.input_dim(), 2);
}
