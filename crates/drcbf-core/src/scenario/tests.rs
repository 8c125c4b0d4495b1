//! Unit tests of scenario loading, overrides and validation.

use super::*;
use crate::filter::FilterKind;

#[test]
fn builtins_parse_and_validate() {
    for (name, _) in BUILTINS {
        let s = Scenario::builtin(name, &[]).unwrap();
        assert_eq!(&s.name, name);
    }
}

#[test]
fn overrides_apply_and_unknown_keys_fail() {
    let s = Scenario::builtin(
        "dubins",
        &["filter.alpha=0.9".into(), "filter.kind=cbf".into()],
    )
    .unwrap();
    assert_eq!(s.filter.alpha, 0.9);
    assert_eq!(s.filter.kind, FilterKind::Cbf);
    let e = Scenario::builtin("dubins", &["filter.alpah=0.9".into()]).unwrap_err();
    assert!(e.to_string().contains("alpah"), "{e}");
    let e = Scenario::builtin("dubins", &["filter.alpha=1.5".into()]).unwrap_err();
    assert!(e.to_string().contains("filter.alpha"), "{e}");
    let e = Scenario::builtin("dubins", &["nonsense".into()]).unwrap_err();
    assert!(matches!(e, ScenarioError::Override(..)), "{e}");
}

#[test]
fn bad_toml_reports_the_line() {
    let e = Scenario::from_toml_str("name = \"x\"\nrobot = = 3\n", "bad.toml", &[]).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("bad.toml") && msg.contains("line 2"), "{msg}");
}

/// Each of these was accepted (or panicked, or aborted on an allocation) before
/// the nested tables denied unknown keys and every number was range-checked.
#[test]
fn hostile_overrides_fail_naming_the_key() {
    let cases: &[(&str, &[&str], &str)] = &[
        ("dubins", &["controller_noise.stdd=1"], "stdd"),
        ("dubins", &["true_noise.sigma=1"], "sigma"),
        (
            "dubins",
            &["obstacles=[{kind='circle', name='o', centre=[1,1], radiuss=0.2}]"],
            "radiuss",
        ),
        ("quadcopter", &["tracker.kq=1"], "kq"),
        ("quadcopter", &["reference.radiuss=1"], "radiuss"),
        (
            "dubins",
            &[
                "filter.epsilon={confidence=0.9, extra=1}",
                "filter.support=[-1,1]",
            ],
            "epsilon",
        ),
        ("dubins", &["goal.state=[nan, 0, 0]"], "goal.state"),
        // These two panicked in the episode before validation refused them.
        ("diffdrive", &["goal.state=[]"], "goal.state"),
        (
            "dubins",
            &["initial_jitter=[1e308, 1e308, 1e308]"],
            "initial_jitter",
        ),
        // A second assignment after a line break was dropped silently.
        ("dubins", &["filter.alpha=0.5\nfilter.epsilon=0.3"], "one key=value"),
        // δ was checked only when the first episode's filter was built.
        ("dubins", &["filter.measure='sample-var'", "filter.delta=nan"], "filter.delta"),
        ("dubins", &["filter.measure='sample-var'", "filter.delta=0"], "filter.delta"),
        ("dubins", &["filter.measure='sample-var'", "filter.delta=1"], "filter.delta"),
        ("dubins", &["filter.delta=-0.5"], "filter.delta"),
        ("dubins", &["goal.tolerance_m=0"], "goal.tolerance_m"),
        ("dubins", &["goal.tolerance_m=-1"], "goal.tolerance_m"),
        ("dubins", &["goal.tolerance_m=nan"], "goal.tolerance_m"),
        ("quadcopter", &["reference.radius=0"], "reference.radius"),
        ("quadcopter", &["reference.radius=-1.5"], "reference.radius"),
        ("quadcopter", &["tracker.kp=nan"], "tracker.kp"),
        ("quadcopter", &["tracker.kd=-3"], "tracker.kd"),
        (
            "quadcopter",
            &["gusts=[{start_secs=1, duration_secs=1, force=[0,0], torque=nan}]"],
            "gusts",
        ),
        (
            "quadcopter",
            &["gusts=[{start_secs=1, duration_secs=1, force=[0,0], torque=inf}]"],
            "gusts",
        ),
        (
            "dubins",
            &["true_noise={kind='student-t', mean=0, scale=0.1, dof=1}"],
            "dof",
        ),
        (
            "dubins",
            &["true_noise={kind='student-t', mean=0, scale=0.1, dof=0.5}"],
            "dof",
        ),
        ("dubins", &["duration_secs=1e20"], "limits.max_steps"),
        ("dubins", &["duration_secs=1e9"], "limits.max_steps"),
        (
            "dubins",
            &["filter.n_samples=1000000000000000000"],
            "limits.max_samples",
        ),
        // A raised cap is still checked against the machine's memory: before, the
        // episode allocated 8·10¹⁷ bytes and aborted, or panicked on "capacity overflow".
        (
            "dubins",
            &["limits.max_steps=9000000000000000000", "duration_secs=1e15"],
            "memory",
        ),
        (
            "dubins",
            &[
                "limits.max_samples=9000000000000000000",
                "filter.n_samples=1000000000000000000",
            ],
            "memory",
        ),
        // DKW is a bound for scalar noise only.
        (
            "dubins",
            &[
                "obstacles=[{kind='uncertain-centre', name='u', centre=[1.6, 1.4], radius=0.4}]",
                "filter.support=[-0.5, 0.5]",
                "filter.epsilon={confidence=0.95}",
            ],
            "uncertain centre",
        ),
        // A weight per input, whether the objective reads it or not.
        ("dubins", &["qp.q_u=[1.0]"], "qp.q_u"),
        ("diffdrive", &["qp.q_u=[1.0, 2.0, 3.0]"], "qp.q_u"),
        ("dubins", &["filter.gains=[[nan, 1]]"], "filter.gains"),
        (
            "dubins",
            &["filter.slack_penalty=-1"],
            "filter.slack_penalty",
        ),
        ("dubins", &["qp.clf_rate=nan"], "qp.clf_rate"),
        (
            "dubins",
            &["obstacles=[{kind='circle', name='o', centre=[nan,1], radius=0.2}]"],
            "centre",
        ),
        ("dubins", &["limits.max_stepz=1"], "max_stepz"),
        ("dubins", &["mismatch.masss_scale=2"], "masss_scale"),
        ("dubins", &["mismatch.mass_scale=0"], "mismatch.mass_scale"),
        (
            "dubins",
            &["mismatch.inertia_scale=nan"],
            "mismatch.inertia_scale",
        ),
        ("dubins", &["mismatch.linear_drag_nspm=-1"], "linear_drag"),
        (
            "dubins",
            &["mismatch.state_noise_std=[0.1]"],
            "state_noise_std",
        ),
        ("dubins", &["mismatch.wheel_friction=0.1"], "wheel_friction"),
        (
            "dubins",
            &["mismatch.rotor_time_constant_secs=0.1"],
            "rotor_time_constant",
        ),
        ("quadcopter", &["mismatch.servo_gain_scale=2"], "servo_gain"),
        ("diffdrive", &["world.realise='per-step'"], "world.realise"),
        (
            "dubins",
            &["world.adversary={kind='sample-worst', radius=-0.1}"],
            "world.adversary.radius",
        ),
        (
            "dubins",
            &[
                "world.adversary={kind='sample-chance-worst', radius=0.05}",
                "world.realise='per-episode'",
            ],
            "once per episode",
        ),
        (
            "dubins",
            &[
                "world.adversary={kind='sample-worst', radius=0.05}",
                "obstacles=[{kind='uncertain-centre', name='obstacle', centre=[1.5, 1.5], radius=0.5}]",
            ],
            "uncertain centre",
        ),
        (
            "dubins",
            &["world.adversary={kind='sample-worst', r=0.05}"],
            "world.adversary",
        ),
        (
            "quadcopter-path",
            &["path_following.max_lead_rad=-1"],
            "max_lead_rad",
        ),
        ("quadcopter-path", &["path_following.leed=1"], "leed"),
    ];
    for (name, overrides, needle) in cases {
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        let e = Scenario::builtin(name, &o).expect_err(&format!("{overrides:?} accepted"));
        let msg = e.to_string();
        assert!(
            msg.contains(needle),
            "{overrides:?}: `{msg}` does not name {needle}"
        );
    }
    // A raised cap lets a long episode through.
    let o = [
        "duration_secs=20000".to_owned(),
        "limits.max_steps=3000000".to_owned(),
    ];
    let long = Scenario::builtin("dubins", &o).expect("a raised cap lets it through");
    assert_eq!(long.n_steps(), 2_000_000);
}

#[test]
fn unknown_scenario_is_named() {
    let e = Scenario::builtin("dubbins", &[]).unwrap_err();
    assert!(e.to_string().contains("dubbins"));
}

/// The sample source `world` was spelled `true`, which TOML reads as a boolean when
/// unquoted: `--set filter.samples=true` failed with "invalid type: unit variant".
/// Both old spellings still read as `world`; so does the old key `world.realize`.
#[test]
fn old_spellings_of_the_world_sample_source_and_realise_are_read() {
    use crate::filter::SampleSource;
    for set in [
        "filter.samples=world",
        "filter.samples=true",
        "filter.samples=\"true\"",
    ] {
        let s =
            Scenario::builtin("dubins", &[set.to_owned()]).unwrap_or_else(|e| panic!("{set}: {e}"));
        assert_eq!(s.filter.samples, SampleSource::World, "{set}");
    }
    let e = Scenario::builtin("dubins", &["filter.samples=false".to_owned()]).unwrap_err();
    assert!(
        e.to_string().contains("`nominal`, `world` or `window`"),
        "{e}"
    );
    for key in ["world.realise", "world.realize"] {
        let s = Scenario::builtin("dubins", &[format!("{key}=\"per-step\"")])
            .unwrap_or_else(|e| panic!("{key}: {e}"));
        assert_eq!(s.world.realise, Realise::PerStep, "{key}");
    }
    // Written with the new spelling.
    let s = Scenario::builtin("dubins", &["filter.samples=world".to_owned()]).unwrap();
    let json = serde_json::to_string(&s).unwrap();
    assert!(
        json.contains("\"samples\":\"world\"") && json.contains("\"realise\":"),
        "{json}"
    );
}
