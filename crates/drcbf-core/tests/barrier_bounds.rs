//! The half-plane and the state bound (issue 36): value, gradient and Hessian
//! against central finite differences (worst errors printed), a planted error caught,
//! `P_true` against Monte Carlo, the specs' errors named, and the filter's refusals
//! (a state index past the model's state; two relative degrees in one filter).

use drcbf_core::barrier::{outline, Barrier, BarrierSpec, HalfPlane, Outline, StateBound};
use drcbf_core::dynamics::{PlanarQuadcopter, QuadcopterParams, Unicycle, UnicycleParams};
use drcbf_core::filter::{FilterConfig, FilterKind, Gains, SafetyFilter};
use drcbf_core::noise::Noise;
use drcbf_core::premise::violation_probability;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Worst `(gradient, Hessian)` error of `b` at `x` against central differences of
/// its value and of its gradient (step 1e-5).
fn fd_errors(b: &dyn Barrier, x: &[f64], w: &[f64]) -> (f64, f64) {
    let n = x.len();
    let (mut g, mut hm) = (vec![0.0; n], vec![0.0; n * n]);
    b.gradient(x, w, &mut g);
    b.hessian(x, w, &mut hm);
    let eps = 1e-5;
    let (mut eg, mut eh) = (0.0f64, 0.0f64);
    for i in 0..n {
        let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
        xp[i] += eps;
        xm[i] -= eps;
        let fd = (b.value(&xp, w) - b.value(&xm, w)) / (2.0 * eps);
        eg = eg.max((fd - g[i]).abs());
        let (mut gp, mut gm) = (vec![0.0; n], vec![0.0; n]);
        b.gradient(&xp, w, &mut gp);
        b.gradient(&xm, w, &mut gm);
        for j in 0..n {
            eh = eh.max(((gp[j] - gm[j]) / (2.0 * eps) - hm[j * n + i]).abs());
        }
    }
    (eg, eh)
}

fn spec(toml_text: &str) -> BarrierSpec {
    toml::from_str(toml_text).expect("spec")
}

fn barriers() -> Vec<(&'static str, Box<dyn Barrier>)> {
    vec![
        (
            "half-plane 2-D",
            HalfPlane::new("wall", &[0.3, -1.2], 0.4)
                .map(Box::new)
                .unwrap(),
        ),
        (
            "half-plane 3-D",
            HalfPlane::new("ceiling", &[0.2, 0.5, 2.0], 1.5)
                .map(|b| Box::new(b.with_position([1, 3, 4])))
                .unwrap(),
        ),
        (
            "state-bound max",
            Box::new(StateBound::new("hi", 2, None, Some(0.8)).unwrap()),
        ),
        (
            "state-bound min",
            Box::new(StateBound::new("lo", 4, Some(-0.3), None).unwrap()),
        ),
        (
            "state-bound two-sided",
            Box::new(StateBound::new("box", 3, Some(-0.5), Some(1.1)).unwrap()),
        ),
    ]
}

#[test]
fn values_gradients_and_hessians_match_finite_differences() {
    let states = [
        [0.31, -0.72, 0.55, 0.94, -0.12, 0.4],
        [1.7, 0.2, -1.3, -0.45, 0.66, -2.0],
        [-0.9, 1.4, 0.79, 1.05, -0.31, 0.0],
    ];
    for (label, b) in barriers() {
        let (mut eg, mut eh) = (0.0f64, 0.0f64);
        for x in &states {
            for w in [0.0, 0.07, -0.2] {
                let (g, h) = fd_errors(b.as_ref(), x, &[w]);
                eg = eg.max(g);
                eh = eh.max(h);
            }
        }
        eprintln!("{label:<22} worst |∇h − FD| {eg:.2e}   worst |∇²h − FD| {eh:.2e}");
        assert!(eg < 1e-8, "{label}: gradient error {eg:e}");
        assert!(eh < 1e-8, "{label}: Hessian error {eh:e}");
    }
}

#[test]
fn the_formulas_are_the_documented_ones() {
    let wall = HalfPlane::new("w", &[0.0, 2.0], 0.5).unwrap();
    // n̂ = (0, 1): h = y − 0.5 + w, clearance 0.5 − y.
    assert!((wall.value(&[3.0, 0.2, 0.0], &[0.1]) - (0.2 - 0.5 + 0.1)).abs() < 1e-15);
    assert_eq!(
        outline(&wall),
        Outline::HalfPlane {
            normal: [0.0, 1.0, 0.0],
            offset: 0.5
        }
    );
    assert!((drcbf_core::barrier::clearance(&wall, &[0.0, 0.2, 0.0]) - 0.3).abs() < 1e-15);
    assert_eq!(drcbf_core::barrier::disc(&wall), None);
    // Two-sided: h = ((x − m)² − r²)/(2r), 0 at both limits, −r/2 at the centre,
    // slope ±1 at the limits.
    let b = StateBound::new("b", 0, Some(-1.0), Some(3.0)).unwrap();
    for (x, want) in [(-1.0, 0.0), (3.0, 0.0), (1.0, -1.0), (5.0, 3.0)] {
        let v = b.value(&[x], &[0.0]);
        assert!((v - want).abs() < 1e-15, "x {x}: {v} vs {want}");
    }
    let mut g = [0.0];
    b.gradient(&[3.0], &[0.0], &mut g);
    assert_eq!(g[0], 1.0);
    b.gradient(&[-1.0], &[0.0], &mut g);
    assert_eq!(g[0], -1.0);
    assert!(drcbf_core::barrier::clearance(&b, &[0.0]).is_nan());
    assert_eq!(outline(&b), Outline::None);
}

/// A half-plane whose gradient has the wrong sign: what the check must catch.
#[derive(Debug)]
struct WrongSign(HalfPlane);

impl Barrier for WrongSign {
    fn name(&self) -> &str {
        "wrong-sign"
    }
    fn noise_dim(&self) -> usize {
        1
    }
    fn value(&self, x: &[f64], w: &[f64]) -> f64 {
        self.0.value(x, w)
    }
    fn gradient(&self, x: &[f64], w: &[f64], grad: &mut [f64]) {
        self.0.gradient(x, w, grad);
        grad.iter_mut().for_each(|g| *g = -*g);
    }
    fn hessian(&self, x: &[f64], w: &[f64], hess: &mut [f64]) {
        self.0.hessian(x, w, hess);
    }
    fn noise_entry(&self, x: &[f64]) -> drcbf_core::barrier::NoiseEntry {
        self.0.noise_entry(x)
    }
}

/// A two-sided bound whose curvature is `1/(2r)` instead of `1/r`.
#[derive(Debug)]
struct HalfCurvature(StateBound);

impl Barrier for HalfCurvature {
    fn name(&self) -> &str {
        "half-curvature"
    }
    fn noise_dim(&self) -> usize {
        1
    }
    fn value(&self, x: &[f64], w: &[f64]) -> f64 {
        self.0.value(x, w)
    }
    fn gradient(&self, x: &[f64], w: &[f64], grad: &mut [f64]) {
        self.0.gradient(x, w, grad);
    }
    fn hessian(&self, x: &[f64], w: &[f64], hess: &mut [f64]) {
        self.0.hessian(x, w, hess);
        hess.iter_mut().for_each(|h| *h *= 0.5);
    }
    fn noise_entry(&self, x: &[f64]) -> drcbf_core::barrier::NoiseEntry {
        self.0.noise_entry(x)
    }
}

#[test]
fn planted_derivative_errors_are_caught() {
    let x = [0.3, -0.4, 0.2];
    let wrong = WrongSign(HalfPlane::new("w", &[1.0, 1.0], 0.2).unwrap());
    let (eg, _) = fd_errors(&wrong, &x, &[0.0]);
    assert!(eg > 0.5, "the wrong sign passed: {eg:e}");
    let half = HalfCurvature(StateBound::new("b", 1, Some(-1.0), Some(0.5)).unwrap());
    let (_, eh) = fd_errors(&half, &x, &[0.0]);
    assert!(eh > 0.1, "the halved curvature passed: {eh:e}");
}

#[test]
fn p_true_matches_monte_carlo_for_each_kind() {
    let laws = [
        Noise::Gaussian {
            mean: 0.02,
            std: 0.1,
        },
        Noise::Laplace {
            mean: 0.0,
            scale: 0.08,
        },
        Noise::Uniform { lo: -0.15, hi: 0.2 },
    ];
    // States near each boundary, so P_true is neither 0 nor 1.
    let cases: Vec<(Box<dyn Barrier>, [f64; 6])> = vec![
        (
            Box::new(HalfPlane::new("wall", &[0.0, 1.0], 0.5).unwrap()),
            [1.0, 0.45, 0.0, 0.0, 0.0, 0.0],
        ),
        (
            Box::new(HalfPlane::new("3d", &[1.0, 1.0, 1.0], 1.0).unwrap()),
            [0.55, 0.55, 0.55, 0.0, 0.0, 0.0],
        ),
        (
            Box::new(StateBound::new("max", 3, None, Some(1.0)).unwrap()),
            [0.0, 0.0, 0.0, 0.96, 0.0, 0.0],
        ),
        (
            Box::new(StateBound::new("min", 4, Some(-0.5), None).unwrap()),
            [0.0, 0.0, 0.0, 0.0, -0.44, 0.0],
        ),
        (
            Box::new(StateBound::new("two", 5, Some(-0.4), Some(0.6)).unwrap()),
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.55],
        ),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(36);
    let n = 200_000;
    for (b, x) in &cases {
        for law in &laws {
            let p = violation_probability(b.as_ref(), x, law, &[]);
            let hits = (0..n)
                .filter(|_| b.value(x, &[law.sample(&mut rng)]) > 0.0)
                .count();
            let mc = hits as f64 / n as f64;
            let se = (p * (1.0 - p) / n as f64).sqrt().max(1.0 / n as f64);
            eprintln!(
                "{:<5} {law:?}: P_true {p:.5}  Monte Carlo {mc:.5}  ({:.2} se)",
                b.name(),
                (mc - p).abs() / se
            );
            assert!(p > 0.01 && p < 0.99, "{}: p = {p}", b.name());
            assert!((mc - p).abs() <= 4.0 * se, "{}: {p} vs {mc}", b.name());
        }
    }
}

#[test]
fn spec_errors_name_the_bad_value() {
    let err = |t: &str| spec(t).build().expect_err(t).to_string();
    let e = err("kind = 'half-plane'\nname = 'w'\nnormal = [0.0, 0.0]\noffset = 1.0");
    assert!(e.contains("obstacle.normal") && e.contains("zero"), "{e}");
    let e = err("kind = 'half-plane'\nname = 'w'\nnormal = [1.0, nan]\noffset = 1.0");
    assert!(e.contains("obstacle.normal") && e.contains("finite"), "{e}");
    let e = err("kind = 'half-plane'\nname = 'w'\nnormal = [1.0]\noffset = 1.0");
    assert!(
        e.contains("obstacle.normal") && e.contains("2 entries"),
        "{e}"
    );
    let e = err("kind = 'half-plane'\nname = 'w'\nnormal = [1.0, 0.0]\noffset = inf");
    assert!(e.contains("obstacle.offset"), "{e}");
    let e = err("kind = 'state-bound'\nname = 'b'\nindex = 0");
    assert!(e.contains("min, max or both"), "{e}");
    let e = err("kind = 'state-bound'\nname = 'b'\nindex = 0\nmin = 1.0\nmax = 1.0");
    assert!(e.contains("obstacle.min") && e.contains("< max"), "{e}");
    let e = err("kind = 'joint-limit'\nname = 'j'\njoint = 'slider'");
    assert!(e.contains("slider") && e.contains("MJCF"), "{e}");
    // A negative index is no usize: serde refuses it.
    assert!(toml::from_str::<BarrierSpec>(
        "kind = 'state-bound'\nname = 'b'\nindex = -1\nmax = 1.0"
    )
    .is_err());
}

#[test]
fn inflation_moves_a_wall_inward_and_leaves_bounds_alone() {
    let wall = spec("kind = 'half-plane'\nname = 'w'\nnormal = [0.0, -3.0]\noffset = 0.5");
    let b = wall.inflated(0.1).build().unwrap();
    // n̂ = (0, −1), b = 0.4: unsafe below y = −0.4.
    assert!(b.value(&[0.0, -0.4, 0.0], &[0.0]).abs() < 1e-15);
    let bound = spec("kind = 'state-bound'\nname = 'b'\nindex = 2\nmax = 1.0");
    assert_eq!(bound.inflated(0.1), bound);
}

fn cfg(kind: FilterKind) -> FilterConfig {
    FilterConfig {
        kind,
        n_samples: 10,
        gains: vec![Gains { k1: 1.0, k2: 1.0 }],
        ..FilterConfig::default()
    }
}

#[test]
fn the_filter_refuses_a_state_index_past_the_state() {
    let model = Unicycle::new(UnicycleParams::symmetric(2.0, 3.0).unwrap());
    let b: Vec<Box<dyn Barrier>> = vec![Box::new(
        StateBound::new("far", 7, None, Some(1.0)).unwrap(),
    )];
    let e = SafetyFilter::new(cfg(FilterKind::Cbf), Box::new(model), b)
        .expect_err("index 7 of a 3-state")
        .to_string();
    assert!(
        e.contains("far") && e.contains("index 7") && e.contains("3 entries"),
        "{e}"
    );
}

#[test]
fn position_and_velocity_bounds_cannot_share_a_filter() {
    // The planar quadcopter: x (index 0) has relative degree 2, ẋ (index 3) 1.
    let model =
        PlanarQuadcopter::new(QuadcopterParams::new(0.5, 0.005, 0.2, 9.81, 10.0).expect("params"));
    let b: Vec<Box<dyn Barrier>> = vec![
        Box::new(StateBound::new("x", 0, Some(-1.0), Some(1.0)).unwrap()),
        Box::new(StateBound::new("vx", 3, None, Some(0.5)).unwrap()),
    ];
    let e = SafetyFilter::new(cfg(FilterKind::HoDrCbfExact), Box::new(model), b)
        .expect_err("two degrees")
        .to_string();
    eprintln!("{e}");
    assert!(
        e.contains("vx")
            && e.contains("relative degree 1")
            && e.contains("one filter needs one degree"),
        "{e}"
    );
}

#[test]
fn extreme_numbers_stay_finite_or_are_refused() {
    // A normal of huge or tiny entries normalises (no overflow, no underflow).
    for scale in [1e300, 1e-300] {
        let b = HalfPlane::new("w", &[3.0 * scale, 4.0 * scale], 1.0).unwrap();
        assert_eq!(b.normal(), [0.6, 0.8, 0.0], "scale {scale:e}");
    }
    // Bounds near f64's range: h stays finite ((d − r)/(2r) · (d + r)).
    let b = StateBound::new("b", 0, Some(-1e300), Some(1e300)).unwrap();
    let v = b.value(&[1e299], &[0.0]);
    assert!(v.is_finite() && v < 0.0, "{v}");
    let e = StateBound::new("b", 0, Some(-1e308), Some(1e308)).unwrap_err();
    assert!(e.to_string().contains("max − min"), "{e}");
    // An index at usize::MAX is refused by the filter, not wrapped.
    let far: Vec<Box<dyn Barrier>> = vec![Box::new(
        StateBound::new("far", usize::MAX, None, Some(1.0)).unwrap(),
    )];
    let model = Unicycle::new(UnicycleParams::symmetric(2.0, 3.0).unwrap());
    let e = SafetyFilter::new(cfg(FilterKind::Cbf), Box::new(model), far).expect_err("far");
    assert!(e.to_string().contains("3 entries"), "{e}");
}

#[test]
fn a_boxs_p_true_is_the_closed_form_and_matches_monte_carlo() {
    // Additive noise: P(h₀ + w > 0) = sf(−h₀), against 200 000 draws of w, at states
    // beyond a face, beyond a corner and near the boundary.
    let b = drcbf_core::barrier::BoxObstacle::new("b", [0.0, 0.0], [0.5, 0.2], 0.3, 0.3).unwrap();
    let law = drcbf_core::noise::Noise::Laplace {
        mean: 0.01,
        scale: 0.05,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let n = 200_000;
    for x in [[0.0, 0.45], [0.75, 0.1], [-0.6, -0.5]] {
        let p = violation_probability(&b, &x, &law, &[]);
        let hits = (0..n)
            .filter(|_| b.value(&x, &[law.sample(&mut rng)]) > 0.0)
            .count();
        let mc = hits as f64 / n as f64;
        let se = (p * (1.0 - p) / n as f64).sqrt().max(1e-12);
        eprintln!(
            "box at {x:?}: P_true {p:.5}  Monte Carlo {mc:.5}  ({:.2} se)",
            (mc - p).abs() / se
        );
        assert!(
            (mc - p).abs() < 4.0 * se,
            "at {x:?}: P_true {p}, Monte Carlo {mc}"
        );
        assert!(
            p > 0.01 && p < 0.99,
            "{p}: the states should straddle the boundary"
        );
    }
}
