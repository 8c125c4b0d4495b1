//! Risk-layer timings: every measure on both paths (value + sensitivities), and the
//! uncertain-centre SOCP. The program path is skipped at N = 10000 (one solve takes
//! tens to hundreds of milliseconds there; the benchmark would take minutes).
//!
//! Run: `cargo bench --no-default-features --bench risk`. Seeded (seed 42).

use std::time::Duration;

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use drcbf::risk::{
    uncertain_centre_ball, EvalPath, Measure, RiskEngine, RiskEstimate, RiskInput, Support,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SEED: u64 = 42;

fn samples(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let h = -0.3;
    let w: Vec<f64> = (0..n).map(|_| rng.random_range(-0.5..0.5)).collect();
    (w.iter().map(|x| h + x).collect(), w)
}

fn measures() -> Vec<(&'static str, Measure)> {
    let (alpha, support) = (0.95, Support { lo: -0.5, hi: 0.5 });
    vec![
        ("mean", Measure::Mean),
        ("worst", Measure::Worst),
        ("cvar", Measure::Cvar { alpha }),
        (
            "paper_case2",
            Measure::PaperCase2 {
                alpha,
                lambda: 1.0,
                support,
            },
        ),
        (
            "w_penalty",
            Measure::WassersteinPenalty {
                alpha,
                lambda: 0.5,
                support,
            },
        ),
        (
            "w_ball",
            Measure::WassersteinBall {
                alpha,
                epsilon: 0.01,
                support: Some(support),
            },
        ),
        (
            "w_ball_unbounded",
            Measure::WassersteinBall {
                alpha,
                epsilon: 0.01,
                support: None,
            },
        ),
    ]
}

fn bench_measures(c: &mut Criterion) {
    for (name, m) in measures() {
        let mut group = c.benchmark_group(name);
        group
            .sample_size(20)
            .warm_up_time(Duration::from_millis(300))
            .measurement_time(Duration::from_millis(1500));
        for n in [10usize, 100, 1000, 10000] {
            let (vals, w) = samples(n);
            let input = RiskInput::new(&vals).with_noise(&w);
            let mut engine = RiskEngine::new();
            let mut out = RiskEstimate::default();
            group.bench_with_input(BenchmarkId::new("closed_form", n), &n, |b, _| {
                b.iter(|| {
                    engine
                        .evaluate(&m, black_box(&input), EvalPath::ClosedForm, &mut out)
                        .unwrap();
                    black_box(out.value)
                })
            });
            if n <= 1000 {
                group.bench_with_input(BenchmarkId::new("program", n), &n, |b, _| {
                    b.iter(|| {
                        engine
                            .evaluate(&m, black_box(&input), EvalPath::Program, &mut out)
                            .unwrap();
                        black_box(out.value)
                    })
                });
                // The same, with the Clarabel solver kept and updated in place.
                let mut kept = RiskEngine::new();
                kept.reuse_solver = true;
                group.bench_with_input(BenchmarkId::new("program_reuse", n), &n, |b, _| {
                    b.iter(|| {
                        kept.evaluate(&m, black_box(&input), EvalPath::Program, &mut out)
                            .unwrap();
                        black_box(out.value)
                    })
                });
            }
        }
        group.finish();
    }
}

fn bench_centre(c: &mut Criterion) {
    let mut group = c.benchmark_group("uncertain_centre_socp");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_millis(1500));
    for n in [10usize, 100, 1000] {
        let mut rng = ChaCha8Rng::seed_from_u64(SEED);
        let xs: Vec<[f64; 2]> = (0..n)
            .map(|_| [rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2)])
            .collect();
        group.bench_with_input(BenchmarkId::new("program", n), &n, |b, _| {
            b.iter(|| {
                uncertain_centre_ball(0.95, 0.05, 1.0, black_box([1.3, 0.4]), &xs)
                    .unwrap()
                    .value
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_measures, bench_centre);
criterion_main!(benches);
