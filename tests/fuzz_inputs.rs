//! Seeded fuzzing of everything a user types: scenario TOML (with `--set`
//! overrides), batch TOML and the risk estimator's inputs. 10⁵ cases each run in
//! CI in seconds; `DRCBF_FUZZ_CASES=10000000 cargo test --release --test
//! fuzz_inputs` is the documented longer run. Each case must not panic, must end in
//! `Ok` or a typed error, and an `Ok` must be well formed (a scenario that
//! re-validates and round-trips through TOML; a risk value that is finite with
//! weights that are a probability vector). A few hundred cases also go through the
//! `drcbf` binary, which must exit 0 or 2, with one stderr line on 2.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use drcbf::risk::{self, EvalPath, Measure, RiskInput, Support};
use drcbf::scenario::Scenario;

fn cases() -> usize {
    std::env::var("DRCBF_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000)
}

/// Values that have broken parsers and range checks before.
const NUMBERS: &[&str] = &[
    "0",
    "1",
    "-1",
    "0.5",
    "2",
    "1e20",
    "1e9",
    "-1e9",
    "1e-300",
    "nan",
    "inf",
    "-inf",
    "3",
    "1000000000000000000",
    "9223372036854775807",
    "-0.0",
    "0.95",
    "1.0",
    "100",
    "0.001",
];
const WORDS: &[&str] = &[
    "\"\"",
    "\"x\"",
    "true",
    "[]",
    "[1]",
    "[1, 2]",
    "[0, 0, 0]",
    "[nan, 0, 0]",
    "[[1, 1]]",
    "[[0, 1]]",
    "{}",
    "{kind = \"gaussian\", mean = 0, std = 1}",
    "{kind = \"student-t\", mean = 0, scale = 1, dof = 1}",
    "{confidence = 0.9}",
    "\"wasserstein-ball\"",
    "\"cvar\"",
    "\"dr-cbf\"",
    "\"clf\"",
    "\"min-norm\"",
    "\"×\"",
];
const KEYS: &[&str] = &[
    "duration_secs",
    "control_dt_secs",
    "seed",
    "initial_state",
    "initial_jitter",
    "shift_start_secs",
    "goal.state",
    "goal.tolerance_m",
    "reference.radius",
    "reference.omega",
    "tracker.kp",
    "tracker.kd",
    "filter.kind",
    "filter.measure",
    "filter.alpha",
    "filter.lambda",
    "filter.epsilon",
    "filter.support",
    "filter.n_samples",
    "filter.gains",
    "filter.samples",
    "filter.slack_penalty",
    "qp.objective",
    "qp.q_u",
    "qp.q_delta",
    "qp.clf_rate",
    "controller_noise",
    "true_noise",
    "true_noise.std",
    "true_noise.dof",
    "controller_noise.mean",
    "obstacles",
    "gusts",
    "world.realise",
    "limits.max_steps",
    "limits.max_samples",
    "filter.stdd",
    "x.y.z",
    "filter",
];

fn value(rng: &mut ChaCha8Rng) -> String {
    if rng.random_bool(0.5) {
        NUMBERS[rng.random_range(0..NUMBERS.len())].to_owned()
    } else {
        WORDS[rng.random_range(0..WORDS.len())].to_owned()
    }
}

fn overrides(rng: &mut ChaCha8Rng) -> Vec<String> {
    let k = rng.random_range(0..4);
    (0..k)
        .map(|_| {
            let key = KEYS[rng.random_range(0..KEYS.len())];
            format!("{key}={}", value(rng))
        })
        .collect()
}

#[test]
fn scenario_toml_and_overrides_never_panic_and_ok_is_well_formed() {
    let mut rng = ChaCha8Rng::seed_from_u64(0xF022);
    let base: Vec<&str> = drcbf::scenario::BUILTINS.iter().map(|(_, t)| *t).collect();
    let (mut ok, mut err) = (0usize, 0usize);
    for case in 0..cases() {
        let text = base[case % base.len()];
        // Every tenth case also mangles the text itself: a dropped or doubled line.
        let mangled;
        let text = if case % 10 == 0 {
            let lines: Vec<&str> = text.lines().collect();
            let i = rng.random_range(0..lines.len());
            let mut v = lines.clone();
            if rng.random_bool(0.5) {
                v.remove(i);
            } else {
                v.insert(i, lines[i]);
            }
            mangled = v.join("\n");
            mangled.as_str()
        } else {
            text
        };
        let o = overrides(&mut rng);
        match Scenario::from_toml_str(text, "fuzz", &o) {
            Ok(s) => {
                ok += 1;
                s.validate()
                    .unwrap_or_else(|e| panic!("case {case} {o:?}: Ok but invalid: {e}"));
                assert!(
                    s.n_steps() as u64 <= s.limits.max_steps,
                    "case {case} {o:?}"
                );
                let back = toml::to_string(&s)
                    .unwrap_or_else(|e| panic!("case {case} {o:?}: no TOML: {e}"));
                let again = Scenario::from_toml_str(&back, "round-trip", &[])
                    .unwrap_or_else(|e| panic!("case {case} {o:?}: round trip: {e}"));
                assert_eq!(again.name, s.name, "case {case}");
            }
            Err(e) => {
                err += 1;
                let msg = e.to_string();
                assert!(
                    !msg.is_empty() && !msg.contains('\n'),
                    "case {case}: {msg:?}"
                );
            }
        }
    }
    println!("scenario fuzz: {ok} accepted, {err} rejected");
    assert!(ok > 0 && err > 0, "the generator must reach both sides");
}

#[cfg(feature = "mujoco")]
#[test]
fn batch_toml_never_panics_and_plans_within_its_cap() {
    use drcbf::batch::BatchSpec;
    let mut rng = ChaCha8Rng::seed_from_u64(0xBA7C);
    let keys: &[(&str, &[&str])] = &[
        (
            "scenarios",
            &[
                "[\"dubins\"]",
                "[\"quadcopter\"]",
                "[]",
                "[\"nope\"]",
                "[\"dubins\", \"dubins\"]",
                "[\"dubins\", \"scenarios/../dubins\"]",
            ],
        ),
        (
            "filters",
            &["[\"cbf\", \"dr-cbf\"]", "[\"dr-cbf\"]", "[]", "[\"x\"]"],
        ),
        (
            "measures",
            &["[\"cvar\"]", "[\"wasserstein-ball\"]", "[\"nope\"]", "[]"],
        ),
        ("alphas", &["[0.9]", "[0.95, 0.95]", "[1.5]", "[nan]", "[]"]),
        (
            "epsilons",
            &[
                "[0.0]",
                "[-1]",
                "[0.05, 0.1]",
                "[inf]",
                "[0.0, -0.0]",
                "[-0.0]",
            ],
        ),
        (
            "n_samples",
            &["[10]", "[0]", "[100, 1000]", "[1000000000000]"],
        ),
        (
            "shifts",
            &[
                "[{ kind = \"none\" }]",
                "[{ kind = \"mean\", delta = 0.1 }]",
                "[{ kind = \"scale\", factor = 2.0 }]",
                "[{ kind = \"student-t\", dof = 1.0 }]",
                "[{ kind = \"bogus\" }]",
                "[{ kind = \"student-t\", dof = nan }]",
                "[{ kind = \"mean\", delta = 0.0 }, { kind = \"mean\", delta = -0.0 }]",
            ],
        ),
        (
            "seeds",
            &["1", "3", "0", "100000000", "18446744073709551615", "-1"],
        ),
        ("base_seed", &["0", "7", "-3"]),
        (
            "set",
            &[
                "[]",
                "[\"duration_secs=0.1\"]",
                "[\"duration_secs=1e20\"]",
                "[\"goal.tolerance_m=nan\"]",
                "[\"nope=1\"]",
                "[\"filter.n_samples=300\"]",
                "[\"seed=3\"]",
                "[\"limits.max_steps=9000000000000000000\", \"duration_secs=1e15\"]",
            ],
        ),
        ("trajectories_per_cell", &["0", "1", "5"]),
        // A raised cap is still bounded by memory.
        ("max_jobs", &["1000000", "10", "100000000000000"]),
        ("name", &["\"fuzz\"", "\"\"", "\"../../escape\"", "\"a/b\""]),
    ];
    let n = cases();
    let (mut ok, mut err, mut planned) = (0usize, 0usize, 0usize);
    for case in 0..n {
        let mut text = String::new();
        for (k, vals) in keys {
            // Required keys are dropped now and then; unknown ones added.
            if rng.random_bool(0.98) {
                // The first value of each key is valid and taken most of the time,
                // so both acceptance and each single rejection are reached.
                let v = if rng.random_bool(0.8) {
                    vals[0]
                } else {
                    vals[rng.random_range(0..vals.len())]
                };
                text.push_str(&format!("{k} = {v}\n"));
            }
        }
        if rng.random_bool(0.05) {
            text.push_str("bogus_key = 1\n");
        }
        match BatchSpec::from_toml_str(&text, "fuzz.toml") {
            Ok(spec) => {
                ok += 1;
                // Planning resolves every cell's scenario; a sample of the accepted
                // specs is planned (the rest would dominate the test's time).
                if ok % 50 == 1 {
                    let count = spec.job_count().expect("accepted specs have a count");
                    assert!(count <= 1_000_000, "case {case}: {count} jobs accepted");
                    match spec.plan() {
                        Ok(plan) => {
                            assert_eq!(plan.jobs.len() as u64, count, "case {case}");
                            // One episode, one key: no grid entry counted twice.
                            let keys: std::collections::HashSet<String> =
                                plan.jobs.iter().map(|j| j.job.key()).collect();
                            assert_eq!(keys.len(), plan.jobs.len(), "case {case}: {text}");
                            planned += 1;
                        }
                        Err(e) => assert!(!e.to_string().is_empty(), "case {case}"),
                    }
                }
            }
            Err(e) => {
                err += 1;
                assert!(!e.to_string().is_empty(), "case {case}");
            }
        }
    }
    println!("batch fuzz: {ok} accepted ({planned} planned), {err} rejected");
    assert!(err > 0, "the generator must reach the error side");
}

fn sample(rng: &mut ChaCha8Rng) -> f64 {
    match rng.random_range(0..10) {
        0 => 0.0,
        1 => 1e9 * (rng.random::<f64>() - 0.5),
        2 => 1e-9 * (rng.random::<f64>() - 0.5),
        3 => [
            f64::NAN,
            f64::INFINITY,
            -f64::INFINITY,
            f64::MAX,
            f64::MIN_POSITIVE,
        ][rng.random_range(0..5)],
        _ => rng.random::<f64>() * 2.0 - 1.0,
    }
}

fn param(rng: &mut ChaCha8Rng) -> f64 {
    match rng.random_range(0..8) {
        0 => -1.0,
        1 => f64::NAN,
        2 => 0.0,
        3 => 1.0,
        4 => f64::INFINITY,
        _ => rng.random::<f64>(),
    }
}

#[test]
fn risk_estimates_never_panic_and_ok_is_well_formed() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x2157);
    let mut engine = risk::RiskEngine::new();
    let (mut ok, mut err, mut on_bound) = (0usize, 0usize, 0usize);
    for case in 0..cases() {
        let n = match rng.random_range(0..10) {
            0 => 0,
            1 => 1,
            _ => rng.random_range(2..40),
        };
        let clean = rng.random_bool(0.7);
        let w: Vec<f64> = (0..n)
            .map(|_| {
                if clean {
                    rng.random::<f64>() * 2.0 - 1.0
                } else {
                    sample(&mut rng)
                }
            })
            .collect();
        let h = if rng.random_bool(0.8) {
            rng.random::<f64>() - 0.5
        } else {
            sample(&mut rng)
        };
        let c: Vec<f64> = w.iter().map(|x| h + x).collect();
        let support = Support {
            lo: -1.0 - rng.random::<f64>(),
            hi: if rng.random_bool(0.9) {
                1.0 + rng.random::<f64>()
            } else {
                param(&mut rng)
            },
        };
        let alpha = if rng.random_bool(0.8) {
            0.5 + 0.49 * rng.random::<f64>()
        } else {
            param(&mut rng)
        };
        let measure = match rng.random_range(0..6) {
            0 => Measure::Mean,
            1 => Measure::Worst,
            2 => Measure::Cvar { alpha },
            3 => Measure::PaperCase2 {
                alpha,
                lambda: param(&mut rng),
                support,
            },
            4 => Measure::WassersteinPenalty {
                alpha,
                lambda: param(&mut rng),
                support,
            },
            _ => Measure::WassersteinBall {
                alpha,
                epsilon: param(&mut rng) * 0.2,
                support: rng.random_bool(0.5).then_some(support),
            },
        };
        // The program path (Clarabel) on a tenth of the cases keeps the run short.
        let path = if case % 10 == 0 {
            EvalPath::Program
        } else {
            EvalPath::ClosedForm
        };
        let input = RiskInput::new(&c).with_noise(&w);
        match engine.estimate(&measure, &input, path) {
            Ok(est) => {
                ok += 1;
                assert!(
                    est.value.is_finite(),
                    "case {case}: {measure:?} value {}",
                    est.value
                );
                assert_eq!(est.pi.len(), n, "case {case}");
                let total: f64 = est.pi.iter().sum();
                // The paper's case-2 LP is degenerate (its optimum sits on a face),
                // so Clarabel's duals there are one of many and may be signed.
                let degenerate =
                    path == EvalPath::Program && matches!(measure, Measure::PaperCase2 { .. });
                assert!(
                    est.pi
                        .iter()
                        .all(|p| p.is_finite() && (degenerate || *p >= -1e-7)),
                    "case {case}: {measure:?} π {:?}",
                    est.pi
                );
                // Translation equivariance: Σπ + d_support_hi + d_support_lo = 1 (the
                // support terms carry the mass that sits on a support bound; 0 without).
                // It holds for every optimal dual, so for the degenerate LP's too.
                let rest = est.d_support_hi + est.d_support_lo;
                assert!(
                    (total + rest - 1.0).abs() < 1e-5,
                    "case {case}: {measure:?} Σπ = {total}, d_support {rest}"
                );
                on_bound += usize::from(rest.abs() > 1e-5);
            }
            Err(e) => {
                err += 1;
                assert!(!e.to_string().is_empty(), "case {case}");
            }
        }
    }
    println!("risk fuzz: {ok} estimates ({on_bound} with mass on a support bound), {err} rejected");
    // The support terms are exercised, not always 0.
    assert!(on_bound > 0, "no estimate put mass on a support bound");
    assert!(ok > 0 && err > 0, "the generator must reach both sides");
}

#[cfg(feature = "cli")]
#[test]
fn the_risk_cli_exits_0_or_2_with_one_line() {
    use std::io::Write;
    use std::process::{Command, Stdio};
    let mut rng = ChaCha8Rng::seed_from_u64(0xC11);
    let measures = [
        "mean",
        "worst",
        "cvar",
        "paper-case2",
        "wasserstein-penalty",
        "wasserstein-ball",
        "bogus",
    ];
    let n = (cases() / 500).clamp(50, 2000);
    for case in 0..n {
        let mut args: Vec<String> = vec!["risk".into(), "--measure".into()];
        args.push(measures[rng.random_range(0..measures.len())].into());
        for flag in ["--alpha", "--lambda", "--epsilon", "--h"] {
            // Negative numbers and out-of-range values of options the measure
            // does not read are in NUMBERS too: each must be an error naming it.
            if rng.random_bool(0.4) {
                args.push(flag.into());
                args.push(NUMBERS[rng.random_range(0..NUMBERS.len())].into());
            }
        }
        if rng.random_bool(0.4) {
            args.push("--support".into());
            args.push(
                ["-1,1", "1,-1", "x", "-0.5,0.5", "nan,1", ","][rng.random_range(0..6)].into(),
            );
        }
        if rng.random_bool(0.3) {
            args.push("--path".into());
            args.push(["program", "closed-form", "bogus"][rng.random_range(0..3)].into());
        }
        if rng.random_bool(0.5) {
            args.push("--format".into());
            args.push("json".into());
        }
        args.push("--samples".into());
        args.push("-".into());
        let body: String = (0..rng.random_range(0..20))
            .map(|_| {
                if rng.random_bool(0.9) {
                    format!("{}\n", rng.random::<f64>() - 0.5)
                } else {
                    format!(
                        "{}\n",
                        ["x", "nan", "", "# c", "1e400", "×", "1\r2", "\u{1b}[2J"]
                            [rng.random_range(0..8)]
                    )
                }
            })
            .collect();
        let mut child = Command::new(env!("CARGO_BIN_EXE_drcbf"))
            .args(&args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn");
        let _ = child
            .stdin
            .take()
            .expect("stdin")
            .write_all(body.as_bytes());
        let out = child.wait_with_output().expect("wait");
        let err = String::from_utf8_lossy(&out.stderr);
        let code = out.status.code();
        assert!(
            matches!(code, Some(0) | Some(2)),
            "case {case} {args:?}: {code:?} {err}"
        );
        if code == Some(2) {
            assert_eq!(err.trim().lines().count(), 1, "case {case} {args:?}: {err}");
            assert!(
                !err.trim_end().chars().any(char::is_control),
                "case {case}: a control character in {err:?}"
            );
            assert!(
                !err.contains("unexpected argument"),
                "case {case} {args:?}: {err}"
            );
        } else {
            let text = String::from_utf8_lossy(&out.stdout);
            if args.iter().any(|a| a == "json") {
                let j: serde_json::Value = serde_json::from_str(text.trim())
                    .unwrap_or_else(|e| panic!("case {case} {args:?}: {e}: {text}"));
                assert!(
                    j["value"].as_f64().is_some_and(f64::is_finite),
                    "case {case}: {text}"
                );
            } else {
                assert!(text.contains("value"), "case {case}: {text}");
            }
        }
    }
}
