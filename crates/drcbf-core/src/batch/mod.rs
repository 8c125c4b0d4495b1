//! Monte-Carlo batches: a grid of scenarios × filters × risk parameters × true-noise
//! shifts × seeds, run in parallel, one JSON line per episode, resumable, shardable.
//!
//! * **Deterministic.** The job list is the grid in a fixed order; every episode is
//!   seeded by its own seed, so results never depend on `--jobs` or on order.
//! * **Checked before work.** The grid size is computed before anything is
//!   allocated and refused past [`DEFAULT_MAX_JOBS`] (`max_jobs` raises it);
//!   duplicate grid entries and names that are not one plain path component are
//!   refused; every cell's scenario is resolved (and, in the runner, its filter
//!   built) before the first episode, so one bad cell stops the batch at planning.
//! * **Crash-safe.** Each finished episode is appended as one line and flushed; a
//!   killed batch keeps them, and the same command resumes. A torn last line is
//!   cut off (its episode re-run); an unreadable line elsewhere is an error for
//!   `report` and `merge` and a warning for a resume, never skipped silently.
//! * **Identified.** Every record carries an [`Identity`]: hashes of the batch
//!   definition (name, `set`, `base_seed`, record format), of the scenario as
//!   resolved with `set`, and of the full resolved job. A resume skips only
//!   records of identical jobs; an edited batch or scenario file re-runs.
//! * **One writer.** The results file is locked exclusively while a batch
//!   appends to it; a second batch (or a merge onto it) is refused.
//! * **Shards.** `--shard k/n` keeps job `i` iff `i mod n = k − 1`; `merge` combines
//!   shard outputs of one batch (same name and identity; duplicates dropped and
//!   counted, conflicting ones refused), sorted by key.

use std::collections::{BTreeMap, HashSet};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::filter::{FilterKind, SampleSource};
use crate::noise::Noise;
use crate::outcome::Outcome;
use crate::scenario::{MeasureName, Mismatch, Scenario, ScenarioError};

mod error;
pub use error::*;
mod shift;
pub use shift::*;
mod spec;
pub use spec::*;
mod identity;
pub use identity::*;
mod record;
pub use record::*;
mod store;
pub use store::*;
mod merge;
pub use merge::*;
pub mod nonfinite;

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    const SPEC: &str = r#"
name = "t"
scenarios = ["dubins"]
filters = ["cbf", "dr-cbf"]
measures = ["worst", "wasserstein-ball"]
epsilons = [0.0, 0.01]
shifts = [{ kind = "none" }, { kind = "mean", delta = 0.05 }]
seeds = 3
base_seed = 0
"#;

    const PINNED: [&str; 4] = [
        "dubins|cbf|-|a=0.95|e=0|n=100|none|seed=0=e436a507b2194a85",
        "dubins|dr-cbf|worst|a=0.95|e=0|n=100|none|seed=1=059a81e9010adb77",
        "dubins|dr-cbf|wasserstein-ball|a=0.95|e=0|n=100|mean+0.05|seed=0=6bd7ed30b226c99c",
        "dubins|dr-cbf|wasserstein-ball|a=0.95|e=0.01|n=100|mean+0.05|seed=1=9966ee395e9c7541",
    ];
    #[test]
    fn job_hashes_do_not_depend_on_how_the_job_is_typed() {
        // Pinned from the plan of records written before jobs were typed (the
        // filter and measure as strings, the scenario built from override strings):
        // the same inputs must keep their identities, or every resume re-runs.
        let spec = BatchSpec::from_toml_str(SPEC, "t.toml").unwrap();
        let plan = spec.plan().unwrap();
        let all: HashMap<String, u64> = plan
            .jobs
            .iter()
            .map(|j| (j.job.key(), j.job_hash))
            .collect();
        for pinned in PINNED {
            let (key, hash) = pinned.rsplit_once('=').unwrap();
            let got = all
                .get(key)
                .unwrap_or_else(|| panic!("{key} left the plan"));
            assert_eq!(format!("{got:016x}"), hash, "{key}");
        }
        // `worst` reads no ε: its cells run once (at the first ε), not once per ε.
        assert!(!all.contains_key("dubins|dr-cbf|worst|a=0.95|e=0.01|n=100|none|seed=2"));
    }

    #[test]
    fn grid_collapses_risk_dimensions_for_cbf() {
        let spec = BatchSpec::from_toml_str(SPEC, "t.toml").unwrap();
        let jobs = spec.jobs();
        // cbf: 1 × 1 × 2 shifts × 3 seeds = 6; dr-cbf: worst 1 ε (it reads none)
        // and the ball 2 ε, × 2 shifts × 3 seeds = 18. Before, worst ran once per ε:
        // 30 jobs, 6 of them duplicates.
        assert_eq!(jobs.len(), 24);
        assert_eq!(spec.job_count(), Some(24), "counted without building");
        let keys: HashSet<_> = jobs.iter().map(|j| j.key()).collect();
        assert_eq!(keys.len(), 24, "keys are unique");
    }

    #[test]
    fn a_shift_with_a_key_it_does_not_have_is_rejected() {
        let base = "name = \"s\"\nscenarios = [\"dubins\"]\nfilters = [\"cbf\"]\nseeds = 1\n";
        for shift in [
            "{ kind = \"none\", delta = 0.1 }",
            "{ kind = \"scale\", factor = 2.0, delta = 0.1 }",
        ] {
            let text = format!("{base}shifts = [{shift}]\n");
            let e = BatchSpec::from_toml_str(&text, "t.toml").expect_err(shift);
            assert!(e.to_string().contains("delta"), "{shift}: {e}");
        }
        let ok = format!("{base}shifts = [{{ kind = \"none\" }}]\n");
        assert_eq!(
            BatchSpec::from_toml_str(&ok, "t.toml")
                .expect("none")
                .shifts,
            [Shift::None {}]
        );
    }

    #[test]
    fn shards_partition_the_grid() {
        let spec = BatchSpec::from_toml_str(SPEC, "t.toml").unwrap();
        let all: Vec<String> = spec.jobs().iter().map(|j| j.key()).collect();
        let mut union = Vec::new();
        for k in 1..=3 {
            union.extend(shard(spec.jobs(), k, 3).into_iter().map(|j| j.key()));
        }
        union.sort();
        let mut sorted = all.clone();
        sorted.sort();
        assert_eq!(union, sorted);
        assert!(
            parse_shard("0/3").is_err() && parse_shard("4/3").is_err() && parse_shard("x").is_err()
        );
        assert_eq!(parse_shard("2/3").unwrap(), (2, 3));
    }

    #[test]
    fn bad_batch_names_the_key() {
        let e = BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=1\nsedes=2\n",
            "b.toml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("sedes"), "{e}");
        let e = BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins']\nfilters=['dr-cfb']\nseeds=1\n",
            "b.toml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("dr-cfb"), "{e}");
    }

    #[test]
    fn shifts_have_the_stated_w1() {
        let nom = Noise::Gaussian {
            mean: 0.0,
            std: 0.1,
        };
        let m = Shift::Mean { delta: 0.03 }.apply(&nom).unwrap();
        assert!((nom.w1_distance(&m) - 0.03).abs() < 1e-6);
        let t = Shift::StudentT { dof: 4.0 }.apply(&nom).unwrap();
        assert!((t.std_dev() - 0.1).abs() < 1e-12);
        assert!(Shift::StudentT { dof: 2.0 }.apply(&nom).is_err());
        // A NaN of the shift is named as the shift's key (it blamed `noise.scale`).
        let e = Shift::StudentT { dof: f64::NAN }.apply(&nom).unwrap_err();
        assert!(e.contains("`dof`"), "{e}");
        let e = Shift::Mixture {
            weight: f64::NAN,
            offset: 0.1,
        }
        .apply(&nom)
        .unwrap_err();
        assert!(e.contains("`weight`"), "{e}");
    }

    #[test]
    fn a_sample_worst_shift_sets_the_worlds_adversary_and_keeps_the_nominal() {
        use crate::noise::SampleAdversary;
        let spec = spec_with(
            "shifts=[{kind='sample-worst', radius=0.02}, {kind='sample-chance-worst', radius=0.05}]",
        )
        .expect("sample shifts");
        let jobs = spec.jobs();
        let want = [
            SampleAdversary::SampleWorst { radius: 0.02 },
            SampleAdversary::SampleChanceWorst { radius: 0.05 },
        ];
        for want in want {
            let job = jobs
                .iter()
                .find(|j| j.shift.adversary() == Some(want))
                .expect("a job per shift");
            let scn = job.scenario(&spec).expect("scenario");
            assert_eq!(scn.world.adversary, Some(want));
            assert_eq!(scn.true_noise, scn.controller_noise);
            assert_eq!(scn.shift_w1(), want.radius());
            assert_eq!(job.shift.kind_name(), want.kind_name());
        }
        let e = spec_with("shifts=[{kind='sample-worst', radius=-1.0}]").unwrap_err();
        assert!(e.to_string().contains("radius"), "{e}");
    }

    #[test]
    fn a_shift_can_give_the_world_law_whole_in_the_scenario_schema() {
        // Before, a batch's mixture was `weight`/`offset` relative to the nominal and
        // no shift could give the scenario's `mean1`/`std1`/… table.
        let spec = spec_with(
            "shifts=[{kind='law', law={kind='mixture', mean1=0.0, std1=0.1, mean2=0.3, std2=0.05, weight=0.2}}]",
        )
        .expect("law shift");
        let job = &spec.jobs()[0];
        let scn = job.scenario(&spec).expect("scenario");
        assert_eq!(
            scn.true_noise,
            Noise::Mixture {
                mean1: 0.0,
                std1: 0.1,
                mean2: 0.3,
                std2: 0.05,
                weight: 0.2
            }
        );
        assert!(job.key().contains("law mixture mean1=0"), "{}", job.key());
        let e = spec_with("shifts=[{kind='law', law={kind='gaussian', mean=0.0, std=-1.0}}]")
            .expect_err("bad law");
        assert!(e.to_string().contains("std"), "{e}");
    }

    #[test]
    fn torn_lines_are_ignored_and_resumed() {
        let dir = std::env::temp_dir().join(format!("drcbf-batch-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("r.jsonl");
        let spec = BatchSpec::from_toml_str(SPEC, "t.toml").unwrap();
        let job = spec.jobs()[0].clone();
        let rec = EpisodeRecord {
            key: job.key(),
            cell: job.cell(),
            job,
            identity: Identity::default(),
            shift_w1: 0.0,
            metrics: Metrics::default(),
            timing: Timing::default(),
            trajectory: None,
            scene: None,
            shard: None,
        };
        let (mut w, _) = ResultsWriter::open(&p).unwrap();
        w.append(&rec).unwrap();
        drop(w);
        // A killed writer leaves half a line.
        let mut f = std::fs::OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(b"{\"key\":\"half").unwrap();
        drop(f);
        assert_eq!(done_keys(&p).unwrap().len(), 1);
        let (mut w, read) = ResultsWriter::open(&p).unwrap();
        assert_eq!(read.torn_tail, "{\"key\":\"half".len());
        let mut rec2 = rec.clone();
        rec2.key.push('2');
        w.append(&rec2).unwrap();
        assert_eq!(done_keys(&p).unwrap().len(), 2);
        std::fs::remove_dir_all(&dir).ok();
    }

    fn spec_with(extra: &str) -> Result<BatchSpec, BatchError> {
        BatchSpec::from_toml_str(
            &format!("name='x'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=2\n{extra}\n"),
            "b.toml",
        )
    }

    #[test]
    fn duplicate_grid_entries_are_rejected() {
        for (extra, key) in [
            ("alphas=[0.95, 0.9, 0.95]", "alphas"),
            ("epsilons=[0.01, 0.01]", "epsilons"),
            ("n_samples=[10, 10]", "n_samples"),
            (
                "shifts=[{kind='mean', delta=0.1}, {kind='mean', delta=0.1}]",
                "shifts",
            ),
            ("measures=['worst', 'worst']", "measures"),
            ("samples=['true', 'true']", "samples"),
            // −0.0 is 0.0: before, `e=0` and `e=-0` were two cells of one episode set.
            ("epsilons=[0.0, -0.0]", "epsilons"),
            (
                "shifts=[{kind='mean', delta=0.0}, {kind='mean', delta=-0.0}]",
                "shifts",
            ),
            // Three spellings of the nominal ran the same episodes three times.
            ("shifts=[{kind='none'}, {kind='mean', delta=0.0}]", "shifts"),
            (
                "shifts=[{kind='none'}, {kind='scale', factor=1.0}]",
                "shifts",
            ),
            (
                "shifts=[{kind='mixture', weight=0.0, offset=0.3}, {kind='none'}]",
                "shifts",
            ),
        ] {
            let e = spec_with(extra).expect_err(extra);
            assert!(e.to_string().contains(key), "{extra}: {e}");
        }
        // Two spellings of one filter are one filter.
        let e = BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins', 'dubins']\nfilters=['cbf']\nseeds=1\n",
            "b.toml",
        )
        .expect_err("scenarios");
        assert!(e.to_string().contains("scenarios"), "{e}");
        let e = BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins']\nfilters=['none', 'nominal']\nseeds=1\n",
            "b.toml",
        )
        .expect_err("filters");
        assert!(e.to_string().contains("filters"), "{e}");
    }

    #[test]
    fn one_scenario_under_two_names_is_one_entry() {
        let d = scratch("same-scenario");
        let file = d.join("scn.toml");
        let (_, text) = crate::scenario::BUILTINS
            .iter()
            .find(|(n, _)| *n == "dubins")
            .unwrap();
        std::fs::write(&file, text).unwrap();
        let dotted = d.join(".").join("scn.toml");
        for other in [dotted.display().to_string(), "dubins".to_owned()] {
            let e = BatchSpec::from_toml_str(
                &format!(
                    "name='x'\nscenarios=['{}', '{other}']\nfilters=['cbf']\nseeds=1\n",
                    file.display()
                ),
                "b.toml",
            )
            .expect_err(&other);
            assert!(
                e.to_string().contains("resolve to the same scenario"),
                "{other}: {e}"
            );
        }
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_set_entry_the_grid_overrides_is_refused() {
        for (extra, axis) in [
            (
                "set=['filter.n_samples=300']\nfilters=['dr-cbf']",
                "n_samples",
            ),
            ("set=['filter.alpha = 0.9']\nfilters=['cbf']", "alphas"),
            ("set=['seed=4']\nfilters=['cbf']", "seeds"),
            ("set=['true_noise.std=0.2']\nfilters=['cbf']", "shifts"),
            ("set=['filter={kind=\"cbf\"}']\nfilters=['cbf']", "filters"),
        ] {
            let e = BatchSpec::from_toml_str(
                &format!("name='x'\nscenarios=['dubins']\nseeds=1\n{extra}\n"),
                "b.toml",
            )
            .expect_err(extra);
            let m = e.to_string();
            assert!(m.contains("overridden") && m.contains(axis), "{extra}: {m}");
        }
        // Risk keys are free when no filter reads them; other filter keys always.
        BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=1\nset=['filter.n_samples=300', 'filter.support=[-0.5, 0.5]']\n",
            "b.toml",
        )
        .expect("cbf reads no n_samples");
    }

    #[test]
    fn huge_grids_and_seed_overflows_are_refused_before_planning() {
        // Checked arithmetically: `jobs()` is never called on these.
        let e = BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=100000000\n",
            "b.toml",
        )
        .expect_err("cap");
        assert!(e.to_string().contains("max_jobs"), "{e}");
        let e = BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=9223372036854775807\nalphas=[0.9, 0.95, 0.99]\nmax_jobs=9223372036854775807\n",
            "b.toml",
        )
        .expect_err("overflow");
        assert!(e.to_string().contains("jobs"), "{e}");
        let ok = BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=3\nmax_jobs=3\n",
            "b.toml",
        )
        .expect("3 jobs under a cap of 3");
        assert_eq!(ok.job_count(), Some(3));
        assert_eq!(ok.jobs().len(), 3);
        // A raised cap is still bounded by memory: before, `seeds = 10⁸` with
        // `max_jobs = 10⁹` allocated 6 GB while planning (here 10¹² jobs, past any
        // machine).
        let e = BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=1000000000000\nmax_jobs=10000000000000\n",
            "b.toml",
        )
        .expect_err("memory");
        assert!(e.to_string().contains("memory"), "{e}");
        let e = spec_with("base_seed=9223372036854775807").expect_err("seed range");
        assert!(e.to_string().contains("base_seed"), "{e}");
    }

    #[test]
    fn names_must_be_one_plain_path_component() {
        for name in ["../../escape", "a/b", "", ".", "..", "/abs"] {
            let e = BatchSpec::from_toml_str(
                &format!("name='{name}'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=1\n"),
                "b.toml",
            )
            .expect_err(name);
            assert!(e.to_string().contains("name"), "{name}: {e}");
        }
    }

    fn record(spec: &str, i: usize) -> EpisodeRecord {
        let spec = BatchSpec::from_toml_str(spec, "t.toml").unwrap();
        let job = spec.jobs()[i].clone();
        EpisodeRecord {
            key: job.key(),
            cell: job.cell(),
            job,
            shift_w1: 0.0,
            metrics: Metrics::default(),
            timing: Timing::default(),
            trajectory: None,
            scene: None,
            ..serde_json::from_str::<EpisodeRecord>(RECORD_JSON).unwrap()
        }
    }

    /// A complete record as an older writer produced it.
    const RECORD_JSON: &str = r#"{"key":"k","cell":"c","job":{"scenario":"dubins","filter":"cbf","measure":"-","alpha":0.95,"epsilon":0.01,"n_samples":100,"shift":{"kind":"none"},"seed":0,"keep_trajectory":false},"shift_w1":0.0,"metrics":{"outcome":"goal","reason":"","success":true,"steps":1,"min_clearance_m":1.0,"max_p_violation":0.0,"mean_p_violation":0.0,"frac_steps_above":0.0,"collision_steps":0,"time_to_goal_secs":null,"tracking_rmse_m":null,"path_length_m":0.0,"control_effort":0.0,"relaxed_steps":0,"fallback_steps":0},"timing":{"latency_p50_us":1.0,"latency_p99_us":1.0,"episode_ms":1.0}}"#;

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("drcbf-batch-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn non_finite_numbers_read_back() {
        let d = scratch("nonfinite");
        let p = d.join("r.jsonl");
        let mut r = record(SPEC, 0);
        r.shift_w1 = f64::NAN; // a failed set-up
        r.metrics.min_clearance_m = f64::NAN; // no obstacles
        r.metrics.max_p_violation = f64::INFINITY;
        r.timing.latency_p50_us = f64::NAN; // failure at step 0
        r.trajectory = Some(vec![[0.0, 1.0], [f32::NAN, f32::NEG_INFINITY]]);
        let line = serde_json::to_string(&r).unwrap();
        std::fs::write(&p, format!("{line}\n")).unwrap();
        let back = read_records(&p).unwrap();
        assert_eq!(back.len(), 1, "{line}");
        assert!(back[0].shift_w1.is_nan() && back[0].metrics.min_clearance_m.is_nan());
        assert_eq!(back[0].metrics.max_p_violation, f64::INFINITY);
        let t = back[0].trajectory.as_ref().unwrap();
        assert!(t[1][0].is_nan() && t[1][1] == f32::NEG_INFINITY);
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_torn_tail_inside_a_multibyte_character_is_ignored() {
        let d = scratch("utf8");
        let p = d.join("r.jsonl");
        let spec = "name='t'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=2\nshifts=[{kind='scale', factor=1.5}]\n";
        let a = serde_json::to_string(&record(spec, 0)).unwrap();
        let b = serde_json::to_string(&record(spec, 1)).unwrap();
        let cut = b.find('×').unwrap() + 1; // inside the two-byte character
        let mut bytes = format!("{a}\n").into_bytes();
        bytes.extend_from_slice(&b.as_bytes()[..cut]);
        std::fs::write(&p, bytes).unwrap();
        assert_eq!(read_records(&p).unwrap().len(), 1);
        assert_eq!(done_keys(&p).unwrap().len(), 1);
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_foreign_file_is_not_taken_for_results_and_keeps_its_last_line() {
        // `--out notes.txt`: a text whose last line had no newline lost that line as
        // a "torn tail", then got records appended.
        let d = scratch("foreign");
        let p = d.join("notes.txt");
        std::fs::write(&p, "my notes\nlast line without newline").unwrap();
        let e = ResultsWriter::open(&p)
            .err()
            .expect("a foreign file is refused");
        assert!(matches!(e, BatchError::NotResults { lines: 2, .. }), "{e}");
        assert!(e.to_string().contains("is not a results file"), "{e}");
        assert_eq!(
            std::fs::read_to_string(&p).unwrap(),
            "my notes\nlast line without newline"
        );
        // In a results file, a foreign unterminated last line is an unreadable line
        // (named), not a torn record to cut.
        let a = serde_json::to_string(&record(SPEC, 0)).unwrap();
        std::fs::write(&p, format!("{a}\nnot a record")).unwrap();
        let r = parse_results(&std::fs::read(&p).unwrap());
        assert_eq!(
            (r.records.len(), r.unreadable.clone(), r.torn_tail),
            (1, vec![2], 0)
        );
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_results_file_moved_or_deleted_mid_run_stops_the_writer() {
        let d = scratch("vanish");
        let p = d.join("r.jsonl");
        let (mut w, _) = ResultsWriter::open(&p).unwrap();
        w.append(&record(SPEC, 0)).unwrap();
        std::fs::rename(&p, d.join("moved.jsonl")).unwrap();
        let e = w
            .append(&record(SPEC, 1))
            .expect_err("a moved file is noticed");
        assert!(matches!(e, BatchError::Vanished { .. }), "{e}");
        let (mut w, _) = ResultsWriter::open(&p).unwrap();
        std::fs::remove_file(&p).unwrap();
        let e = w
            .append(&record(SPEC, 1))
            .expect_err("a deleted file is noticed");
        assert!(e.to_string().contains("removed or replaced"), "{e}");
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn corrupt_middle_lines_are_errors_naming_them() {
        let d = scratch("corrupt");
        let p = d.join("r.jsonl");
        let a = serde_json::to_string(&record(SPEC, 0)).unwrap();
        let b = serde_json::to_string(&record(SPEC, 1)).unwrap();
        std::fs::write(&p, format!("{a}\n{{\"key\":\"half\n{b}\nnot json\n{a}\n")).unwrap();
        let e = read_records(&p).expect_err("corrupt");
        assert!(e.to_string().contains("lines 2, 4"), "{e}");
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn identities_follow_the_definition_not_the_grid_size() {
        let plan = |extra: &str| {
            let seeds = if extra.contains("seeds=") {
                ""
            } else {
                "seeds=2\n"
            };
            let spec = BatchSpec::from_toml_str(
                &format!("name='x'\nscenarios=['dubins']\nfilters=['cbf']\n{seeds}{extra}\n"),
                "b.toml",
            )
            .unwrap();
            let p = spec.plan().unwrap();
            let ids: Vec<Identity> = p.jobs.iter().map(|j| p.identity(j)).collect();
            ids
        };
        let a = plan("");
        // More seeds: the first two jobs keep their identities.
        let b = plan("seeds=3");
        assert_eq!(a[..], b[..2]);
        // Edited overrides: every hash but the format changes.
        let c = plan("set=['duration_secs=5.0']");
        assert_ne!(a[0].batch, c[0].batch);
        assert_ne!(a[0].scenario, c[0].scenario);
        assert_ne!(a[0].job, c[0].job);
        // Another base seed: the job of seed 1 is not the same job.
        let d = plan("base_seed=2\nseeds=1");
        assert_ne!(a[1].job, d[0].job);
        assert_eq!(a[0].format, RECORD_FORMAT);
        assert_ne!(a[0].job, a[1].job);
    }
}
