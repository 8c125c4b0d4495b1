//! Shared helpers of the sensitivity tests (`filter_sensitivity*.rs`): robots,
//! obstacles, measures, random states in the way, and the filter at fixed samples.
#![allow(dead_code)]

use drcbf_core::barrier::{Barrier, CircularObstacle, NoisyRimObstacle};
use drcbf_core::dynamics::{PlanarQuadcopter, QuadcopterParams, Unicycle, UnicycleParams};
use drcbf_core::filter::{
    CbfMeasurement, FilterConfig, FilterKind, FilterSensitivity, Gains, Objective, SafetyFilter,
    SampleRefresh,
};
use drcbf_core::noise::Noise;
use drcbf_core::risk::{Measure, Support};

pub const N: usize = 37;

/// A small deterministic generator (xorshift64*) with uniform and normal draws.
pub struct Rng(pub u64);
impl Rng {
    pub fn u(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (v >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.u()
    }
    pub fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.u().max(1e-300), self.u());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

pub fn support() -> Support {
    Support { lo: -0.2, hi: 0.2 }
}

pub fn measures() -> Vec<(&'static str, Measure)> {
    vec![
        ("mean", Measure::Mean),
        ("worst", Measure::Worst),
        ("cvar", Measure::Cvar { alpha: 0.9 }),
        (
            "paper-case2",
            Measure::PaperCase2 {
                alpha: 0.9,
                lambda: 5.0,
                support: support(),
            },
        ),
        (
            "wasserstein-penalty",
            Measure::WassersteinPenalty {
                alpha: 0.9,
                lambda: 5.0,
                support: support(),
            },
        ),
        (
            "wasserstein-ball",
            Measure::WassersteinBall {
                alpha: 0.9,
                epsilon: 0.02,
                support: None,
            },
        ),
        ("gaussian", Measure::Gaussian { alpha: 0.9 }),
        ("moment", Measure::Moment { alpha: 0.9 }),
        ("conformal", Measure::Conformal { alpha: 0.8 }),
        (
            "sample-var",
            Measure::SampleVar {
                alpha: 0.8,
                delta: 0.1,
            },
        ),
    ]
}

#[derive(Clone, Copy, PartialEq, Debug)]
pub enum Robot {
    Unicycle,
    /// The unicycle with a noisy-rim obstacle (state-dependent noise) and a circle.
    UnicycleRim,
    Quad,
}

pub fn obstacles(robot: Robot) -> Vec<Box<dyn Barrier>> {
    match robot {
        Robot::UnicycleRim => vec![
            Box::new(NoisyRimObstacle::new("o", [1.5, 1.4], 0.5, 0.02, 0.1, 0.2)),
            Box::new(CircularObstacle::new("p", [0.4, 2.3], 0.35)),
        ],
        Robot::Unicycle => vec![
            Box::new(CircularObstacle::new("o", [1.5, 1.4], 0.5)),
            Box::new(CircularObstacle::new("p", [0.4, 2.3], 0.35)),
        ],
        Robot::Quad => vec![Box::new(CircularObstacle::new("o", [1.5, 1.5], 0.4))],
    }
}

pub fn filter(
    robot: Robot,
    kind: FilterKind,
    measure: Measure,
    objective: Objective,
    cbf_measurement: CbfMeasurement,
) -> Option<SafetyFilter> {
    let cfg = FilterConfig {
        kind,
        measure,
        cbf_measurement,
        n_samples: N,
        sampling: SampleRefresh::PerEpisode,
        noise: Noise::Gaussian {
            mean: 0.0,
            std: 0.05,
        },
        gains: vec![match robot {
            Robot::Unicycle | Robot::UnicycleRim => Gains { k1: 1.0, k2: 1.0 },
            Robot::Quad => Gains { k1: 2.0, k2: 3.0 },
        }],
        objective,
        // Paper case 2 is infeasible almost everywhere (its docs): every step is
        // relaxed. A moderate penalty keeps that QP well conditioned enough for
        // finite differences of u* to resolve 1e-6.
        slack_penalty: 100.0,
        seed: 5,
        ..FilterConfig::default()
    };
    let model: Box<dyn drcbf_core::dynamics::ControlAffine + Send + Sync> = match robot {
        Robot::Unicycle | Robot::UnicycleRim => {
            Box::new(Unicycle::new(UnicycleParams::symmetric(2.0, 3.0).ok()?))
        }
        Robot::Quad => Box::new(PlanarQuadcopter::new(
            QuadcopterParams::new(0.5, 0.004, 0.15, 9.81, 6.0).ok()?,
        )),
    };
    SafetyFilter::new(cfg, model, obstacles(robot)).ok()
}

pub fn clf(robot: Robot) -> Objective {
    match robot {
        Robot::Unicycle | Robot::UnicycleRim => Objective::Clf {
            goal: vec![3.0, 3.0, 0.3],
            q_u: vec![1.0, 2.0, 0.5],
            q_delta: 10.0,
            rate: 0.7,
        },
        Robot::Quad => Objective::Clf {
            goal: vec![3.0, 3.0, 0.0, 0.0, 0.0, 0.0],
            q_u: vec![1.0, 1.5],
            q_delta: 10.0,
            rate: 0.5,
        },
    }
}

/// A random state near obstacle `o` heading into it, a nominal input into it, and
/// the samples.
pub fn draw(robot: Robot, rng: &mut Rng, n_obs: usize) -> (Vec<f64>, Vec<f64>, Vec<Vec<f64>>) {
    let samples = (0..n_obs)
        .map(|_| (0..N).map(|_| 0.05 * rng.normal()).collect())
        .collect();
    let phi = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
    match robot {
        Robot::Unicycle | Robot::UnicycleRim => {
            let d = rng.range(0.62, 0.95);
            let (c, r) = ([1.5, 1.4], d);
            let p = [c[0] + r * phi.cos(), c[1] + r * phi.sin()];
            let th = rng.range(-3.0, 3.0);
            let x = vec![p[0], p[1], th];
            // World velocity into the obstacle (plus a sideways part), in the body frame.
            let speed = rng.range(0.8, 1.6);
            let side = rng.range(-0.4, 0.4);
            let vw = [
                -speed * phi.cos() - side * phi.sin(),
                -speed * phi.sin() + side * phi.cos(),
            ];
            let (s, co) = th.sin_cos();
            let u = vec![
                co * vw[0] + s * vw[1],
                -s * vw[0] + co * vw[1],
                rng.range(-1.0, 1.0),
            ];
            (x, u, samples)
        }
        Robot::Quad => {
            let d = rng.range(0.55, 0.9);
            let p = [1.5 + d * phi.cos(), 1.5 + d * phi.sin()];
            let speed = rng.range(0.3, 1.0);
            let x = vec![
                p[0],
                p[1],
                rng.range(-0.25, 0.25),
                -speed * phi.cos(),
                -speed * phi.sin(),
                rng.range(-0.5, 0.5),
            ];
            let hover = 0.5 * 9.81 / 2.0;
            let u = vec![hover + rng.range(-0.8, 0.8), hover + rng.range(-0.8, 0.8)];
            (x, u, samples)
        }
    }
}

pub fn u_at(f: &mut SafetyFilter, x: &[f64], un: &[f64], s: &[Vec<f64>]) -> Vec<f64> {
    let refs: Vec<&[f64]> = s.iter().map(|v| v.as_slice()).collect();
    f.step_with_samples(0.0, x, Some(un), &refs)
        .expect("step")
        .u
}

/// A `cbf` / `dr-cbf` filter on the unicycle with one obstacle `o`.
pub fn one_obstacle(kind: FilterKind, measure: Measure) -> SafetyFilter {
    let cfg = FilterConfig {
        kind,
        measure,
        n_samples: N,
        sampling: SampleRefresh::PerEpisode,
        gains: vec![Gains { k1: 1.0, k2: 1.0 }],
        objective: Objective::MinNorm,
        ..FilterConfig::default()
    };
    let model = Unicycle::new(UnicycleParams::symmetric(2.0, 3.0).unwrap());
    let o: Box<dyn Barrier> = Box::new(CircularObstacle::new("o", [1.5, 1.4], 0.5));
    SafetyFilter::new(cfg, Box::new(model), vec![o]).unwrap()
}

pub fn zeros() -> Vec<Vec<f64>> {
    vec![vec![0.0; N]]
}

pub fn sens_at(f: &mut SafetyFilter, x: &[f64], un: &[f64], s: &[Vec<f64>]) -> FilterSensitivity {
    u_at(f, x, un, s);
    f.sensitivity().expect("sensitivity")
}
