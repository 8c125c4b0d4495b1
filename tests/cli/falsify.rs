//! `drcbf falsify`: the worst case it finds, and the command it prints for it.

use super::*;

/// The words of a printed shell command (single quotes as `falsify` writes them).
fn shell_words(s: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted, mut any) = (Vec::new(), String::new(), false, false);
    for ch in s.chars() {
        match ch {
            '\'' => {
                quoted = !quoted;
                any = true;
            }
            ' ' if !quoted => {
                if any {
                    out.push(std::mem::take(&mut cur));
                    any = false;
                }
            }
            c => {
                cur.push(c);
                any = true;
            }
        }
    }
    if any {
        out.push(cur);
    }
    out
}

/// The number after `after` on the `worst of` line of a falsify output.
fn worst_value(out: &str, after: &str) -> f64 {
    let worst = out
        .lines()
        .find(|l| l.starts_with("worst of"))
        .unwrap_or_else(|| panic!("{out}"));
    worst
        .split(after)
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{worst}"))
}

/// Runs the `reproduce:` command of a falsify output in `d`, and returns its
/// first controller's summary.
fn reproduce(d: &Path, out: &str) -> serde_json::Value {
    let line = out
        .lines()
        .find_map(|l| l.strip_prefix("reproduce: drcbf "))
        .unwrap_or_else(|| panic!("{out}"));
    let mut args = shell_words(line);
    args.extend(["--summary".into(), "reproduced.json".into()]);
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let (code, _, err) = run(d, &refs, None);
    assert_eq!(code, 0, "{refs:?}: {err}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("reproduced.json")).unwrap()).unwrap();
    s["controllers"][0].clone()
}

/// `falsify`: against the vanilla CBF it finds P_true > 1 − α within a small
/// budget, and the command it prints reproduces the value bit for bit; against
/// the DR-CBF with its premise checked it finds no theorem or CVaR-check
/// violation; bad input is one line and exit 2.
#[cfg(feature = "mujoco")]
#[test]
fn falsify_finds_the_cbf_failing_and_prints_a_command_that_reproduces_it() {
    let d = scratch("falsify");
    let (code, out, err) = run(
        &d,
        &[
            "falsify", "dubins", "--filter", "cbf", "--budget", "8", "--rounds", "2", "--radius",
            "0.05", "--seed", "3",
        ],
        None,
    );
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("worst of 8 episodes"), "{out}");
    let p = worst_value(&out, "max P_true = ");
    assert!(p > 0.05, "{out}");
    assert_eq!(
        reproduce(&d, &out)["max_p_violation"].as_f64(),
        Some(p),
        "the printed command reproduces the worst case"
    );

    // The DR-CBF with the uncapped ball, as both searches below run it.
    let dr_ball = |rest: &[&'static str]| -> Vec<&'static str> {
        let mut a = vec![
            "falsify",
            "dubins",
            "--filter",
            "dr-cbf",
            "--set",
            "filter.measure=wasserstein-ball",
            "--set",
            "filter.epsilon=0.05",
        ];
        a.extend_from_slice(rest);
        a
    };
    let (code, out, err) = run(
        &d,
        &dr_ball(&[
            "--set",
            "filter.samples=world",
            "--objective",
            "violations",
            "--radius",
            "0.05",
            "--budget",
            "8",
            "--rounds",
            "2",
        ]),
        None,
    );
    assert_eq!(code, 0, "{err}");
    let worst = out.lines().find(|l| l.starts_with("worst of")).unwrap();
    assert!(
        worst.contains(
            "theorem violations 0 · CVaR-check violations 0 · support-bound violations 0"
        ),
        "{worst}"
    );
    assert!(!worst.contains("premise held on 0 "), "{worst}");

    // From inside the premise: against the chance-worst world around each step's
    // samples, the closest approach to 1 − α, never past it, reproduced exactly.
    let (code, out, err) = run(
        &d,
        &dr_ball(&[
            "--set",
            "world.adversary={kind=\"sample-chance-worst\", radius=0.05}",
            "--objective",
            "max-p-held",
            "--budget",
            "4",
            "--rounds",
            "2",
        ]),
        None,
    );
    assert_eq!(code, 0, "{err}");
    let p = worst_value(&out, "premise held = ");
    assert!(p > 0.04 && p <= 0.05, "{out}");
    assert_eq!(reproduce(&d, &out)["max_p_premise_held"].as_f64(), Some(p));

    fails_with(
        &d,
        &["falsify", "dubins", "--filter", "cbf", "--radius", "-1"],
        None,
        "--radius = -1 must be finite and ≥ 0",
    );
    fails_with(
        &d,
        &["falsify", "dubins", "--filter", "cbf", "--budget", "1"],
        None,
        "--budget = 1",
    );
}
