//! Per-phase time budget of a control step inside whole MuJoCo episodes: the
//! `scripts/bench-speed` workload (10 s Dubins episodes at 100 Hz, DR-CBF with the
//! Wasserstein ball, N_s = 100, 5 MuJoCo substeps per step), run with
//! [`run_episode_budgeted`]. Writes `target/drcbf-bench/episode-budget.json` (µs
//! per step by phase) for `scripts/bench-speed`, which puts it in `docs/results.md`.
//!
//! Arguments: `[episodes]` (default 200).

use std::time::Instant;

use drcbf::episode::{load_model, run_episode_budgeted, NoObserver, StepBudget};
use drcbf::filter::FilterKind;
use drcbf::scenario::Scenario;

fn main() {
    let episodes: u64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(200);
    // The same grid point as scripts/batches/speed.toml.
    let sets: Vec<String> = [
        "goal.tolerance_m=1e-9",
        "initial_jitter=[0.2, 0.2, 0.2]",
        "filter.support=[-0.5, 0.5]",
        "filter.measure=\"wasserstein-ball\"",
        "filter.epsilon=0.01",
        "filter.n_samples=100",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let base = Scenario::builtin("dubins", &sets).expect("scenario");
    let shared = load_model(&base).expect("model");
    let mut budget = StepBudget::default();
    let t0 = Instant::now();
    for seed in 0..episodes {
        let mut scn = base.clone();
        scn.seed = seed;
        // Shift `none`, as in the batch.
        scn.true_noise = scn.controller_noise.clone();
        run_episode_budgeted(
            &scn,
            FilterKind::DrCbf,
            "dr-cbf",
            &shared,
            &mut NoObserver,
            &mut budget,
        )
        .expect("episode");
    }
    let wall = t0.elapsed().as_secs_f64();
    let per = |d: std::time::Duration| d.as_secs_f64() * 1e6 / budget.steps as f64;
    let json = serde_json::json!({
        "episodes": episodes,
        "steps": budget.steps,
        "wall_s": wall,
        "us_per_step": {
            "physics": per(budget.physics),
            "sampling": per(budget.sampling),
            "risk": per(budget.risk),
            "gradient": per(budget.gradient),
            "qp": per(budget.qp),
            "filter_other": per(budget.filter_other),
            "metrics": per(budget.metrics),
            "observers": per(budget.observers),
            "other": per(budget.other),
            "filter": per(budget.filter()),
            "total": per(budget.total()),
        }
    });
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/drcbf-bench");
    let _ = std::fs::create_dir_all(&dir);
    let text = serde_json::to_string_pretty(&json).expect("json");
    let _ = std::fs::write(dir.join("episode-budget.json"), &text);
    println!("{text}");
}
