//! The key table held to the code: every serialised key declared and every declared
//! key serialised, every default as serde fills it, every rule as validation
//! enforces it, every listed kind spelling read, and docs/scenario-keys.md equal to
//! the generated page (`DRCBF_UPDATE_DOCS=1` rewrites it).

use super::*;
use crate::error::Rule;
use crate::scenario::keys::{self as k, Key, KeyDefault};
use crate::scenario::BUILTINS;

fn manifest() -> &'static std::path::Path {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Every key of the table as a row name.
fn listed() -> std::collections::HashSet<String> {
    schema()
        .expect("schema")
        .into_iter()
        .map(|e| e.key)
        .collect()
}

/// The built-in and shipped scenarios, and the optional tables and kinds none uses.
fn every_kind_of_scenario() -> Vec<Scenario> {
    let mut scenarios: Vec<Scenario> = BUILTINS
        .iter()
        .map(|(n, _)| Scenario::builtin(n, &[]).expect("builtin"))
        .collect();
    for f in std::fs::read_dir(manifest().join("scenarios"))
        .expect("scenarios/")
        .flatten()
    {
        scenarios.push(Scenario::from_file(&f.path(), &[]).expect("file"));
    }
    let extra: &[&[&str]] = &[
        &["true_noise={kind='student-t', mean=0.0, scale=0.1, dof=3.0}"],
        &["controller_noise={kind='mixture', mean1=0.0, std1=0.1, mean2=0.1, std2=0.1, weight=0.1}"],
        &["true_noise={kind='uniform', lo=-0.1, hi=0.1}"],
        &["true_noise={kind='laplace', mean=0.0, scale=0.1}"],
        &["true_noise={kind='cvar-worst', base={kind='gaussian', mean=0.0, std=0.1}, alpha=0.9, radius=0.01, hi=0.5}"],
        &["true_noise={kind='chance-worst', base={kind='gaussian', mean=0.0, std=0.1}, threshold=0.0, radius=0.01}"],
        &["obstacles=[{kind='noisy-rim', name='o', centre=[1.6, 1.4], radius=0.4, sigma0=0.05, sigma1=0.1, band=0.1}]"],
        &["obstacles=[{kind='half-plane', name='wall', normal=[0.0, 1.0], offset=3.5}, {kind='state-bound', name='speed', index=2, min=-3.0, max=3.0}]"],
        &["world.realise='per-step'"],
        &["world.adversary={kind='sample-worst', radius=0.05}"],
        &["filter.support=[-0.5, 0.5]", "filter.epsilon={confidence=0.95}"],
        &["filter.measure='sample-var'", "filter.delta=0.1", "filter.n_samples=100"],
        &["gusts=[{start_secs=0.0, duration_secs=1.0, force=[0.0, 0.0]}]"],
        &["mismatch.state_noise_std=[0.0, 0.0, 0.0]"],
    ];
    for e in extra {
        let o: Vec<String> = e.iter().map(|s| s.to_string()).collect();
        scenarios.push(Scenario::builtin("dubins", &o).unwrap_or_else(|e| panic!("{o:?}: {e}")));
    }
    let more = [
        ("diffdrive", "mismatch.wheel_friction=0.5"),
        ("quadcopter", "mismatch.rotor_time_constant_secs=0.1"),
    ];
    for (b, o) in more {
        scenarios.push(Scenario::builtin(b, &[o.to_owned()]).expect(o));
    }
    let arm = [
        "mjcf.nominal='joint-pd'",
        "mjcf.q_target=[0.0, 0.0]",
        "mjcf.point_radius_m=0.05",
        "mjcf.controller_model='../models/two_link_arm.xml'",
    ];
    let o: Vec<String> = arm.iter().map(|s| s.to_string()).collect();
    scenarios.push(Scenario::from_file(&manifest().join("scenarios/arm.toml"), &o).expect("arm"));
    // The geometry barrier's other shapes and an obstacle the MJCF has.
    let link = manifest().join("scenarios/arm-link.toml");
    for o in [
        "obstacles=[{kind='geometry', name='c', shape='capsule', from=[0.9, 0.5, -0.1], to=[1.0, 0.6, 0.1], radius=0.05, robot_geoms=['forearm', 'hand']}]",
        "obstacles=[{kind='geometry', name='b', shape='box', centre=[1.0, 0.5, 0.0], half_sizes=[0.05, 0.05, 0.1], yaw=0.3, robot_geoms='all', margin=0.01}]",
        "obstacles=[{kind='geometry', name='q', shape='box', centre=[1.0, 0.5, 0.0], half_sizes=[0.05, 0.05, 0.1], quat=[1.0, 0.0, 0.0, 0.2], robot_geoms='all'}]",
        "obstacles=[{kind='geometry', name='g', obstacle_geom='base', robot_geoms='all'}]",
    ] {
        scenarios.push(Scenario::from_file(&link, &[o.to_owned()]).unwrap_or_else(|e| panic!("{o}: {e}")));
    }
    // The guarded point as a body and as a geom instead of the site.
    let text = std::fs::read_to_string(manifest().join("scenarios/arm.toml")).expect("arm");
    for point in ["body = \"link2\"", "geom = \"hand\""] {
        let t = text.replace("site = \"ee\"", point);
        scenarios.push(Scenario::from_toml_str(&t, "arm.toml", &[]).expect(point));
    }
    scenarios
}

#[test]
fn every_serialised_key_is_declared_and_every_declared_key_serialised() {
    let listed = listed();
    assert_eq!(
        listed.len(),
        schema().expect("schema").len(),
        "a key is listed twice"
    );
    let mut seen = std::collections::HashSet::new();
    for s in &every_kind_of_scenario() {
        let v = toml::Value::try_from(s).expect("serialise");
        let mut keys = Vec::new();
        flatten_keys("", &v, &mut keys);
        for key in keys {
            assert!(
                listed.contains(&key),
                "`{key}` of `{}` is not in the schema",
                s.name
            );
            seen.insert(key);
        }
    }
    assert!(seen.len() > 60, "{} keys seen", seen.len());
    // A table's own row ("mismatch", "gusts", "obstacles") is seen through its keys.
    let law_seen = |rel: &str| {
        k::LAW_TABLES
            .iter()
            .any(|t| seen.contains(&format!("{t}.{rel}")))
    };
    for key in &listed {
        let covered = seen.contains(key)
            || seen
                .iter()
                .any(|s| s.starts_with(&format!("{key}.")) || s.starts_with(&format!("{key}[]")))
            || k::LAW_TABLES
                .iter()
                .any(|t| key.strip_prefix(&format!("{t}.")).is_some_and(law_seen));
        assert!(covered, "`{key}` is declared but no scenario serialises it");
    }
}

#[test]
fn the_docs_page_is_the_generated_page() {
    let path = manifest().join("../../docs/scenario-keys.md");
    let page = schema_page().expect("schema page");
    if std::env::var_os("DRCBF_UPDATE_DOCS").is_some() {
        std::fs::write(&path, &page).expect("write docs/scenario-keys.md");
    }
    let on_disk = std::fs::read_to_string(&path).expect("docs/scenario-keys.md");
    assert!(
        on_disk == page,
        "docs/scenario-keys.md differs from the key declarations (first differing line: {:?}); regenerate it with `DRCBF_UPDATE_DOCS=1 cargo test -p drcbf-core schema`",
        first_difference(&on_disk, &page)
    );
}

/// The first line where two pages differ, as `(line number, left, right)`.
fn first_difference(a: &str, b: &str) -> Option<(usize, String, String)> {
    let (mut la, mut lb) = (a.lines(), b.lines());
    for n in 1.. {
        match (la.next(), lb.next()) {
            (None, None) => return None,
            (x, y) if x != y => {
                return Some((n, x.unwrap_or("").to_owned(), y.unwrap_or("").to_owned()))
            }
            _ => {}
        }
    }
    None
}

#[test]
fn a_drifted_docs_page_is_caught() {
    let page = schema_page().expect("schema page");
    let drifted = page.replace("| (0, 1) | 0.95 |", "| (0, 1] | 0.95 |");
    assert_ne!(drifted, page, "the planted drift must change the page");
    let d = first_difference(&drifted, &page).expect("the drift is found");
    assert!(
        d.1.contains("`filter.alpha`") && d.1.contains("(0, 1]"),
        "{d:?}"
    );
}

/// `t` with the dotted `key` removed (`a.b`, `a[].b` from every element).
fn without(t: &toml::Table, key: &str) -> toml::Table {
    fn remove(t: &mut toml::Table, path: &[&str]) {
        let Some((first, rest)) = path.split_first() else {
            return;
        };
        if rest.is_empty() {
            t.remove(*first);
            return;
        }
        match (
            first.strip_suffix("[]"),
            t.get_mut(first.trim_end_matches("[]")),
        ) {
            (Some(_), Some(toml::Value::Array(a))) => {
                for x in a.iter_mut().filter_map(|x| x.as_table_mut()) {
                    remove(x, rest);
                }
            }
            (None, Some(toml::Value::Table(sub))) => remove(sub, rest),
            _ => {}
        }
    }
    let mut t = t.clone();
    let path: Vec<&str> = key.split('.').collect();
    remove(&mut t, &path);
    t
}

#[test]
fn the_defaults_are_what_serde_fills_in() {
    let [minimal, full] = inputs().expect("inputs");
    round_trip(&full).expect("the optional tables deserialise");
    let mut given = Vec::new();
    flatten_keys("", &toml::Value::Table(full.clone()), &mut given);
    let declared = |name: &str| -> Key {
        let all = k::EPISODE
            .iter()
            .chain(k::GOAL_AND_PATH)
            .chain(k::OBSTACLES_AND_GUSTS)
            .chain(k::FILTER_AND_QP)
            .chain(k::MISMATCH_AND_MJCF);
        let found = all.copied().find(|key| key.key == name);
        found
            .or_else(|| {
                let rel = k::LAW_TABLES
                    .iter()
                    .find_map(|t| name.strip_prefix(&format!("{t}.")))?;
                k::LAW.iter().copied().find(|key| key.key == rel)
            })
            .unwrap_or_else(|| panic!("`{name}` is not declared"))
    };
    // A key the minimal scenarios give has no serde default: without it they fail.
    // The guarded point is one of three keys (`mjcf.site`, `.body`, `.geom`): serde
    // reads any of them alone, so leaving all out is refused by validation instead
    // (`the_guarded_point_is_exactly_one_key`).
    for name in given
        .iter()
        .filter(|n| !matches!(n.as_str(), "mjcf.site" | "mjcf.body" | "mjcf.geom"))
    {
        let key = declared(name);
        assert!(
            !matches!(key.default, KeyDefault::Serde),
            "`{name}` is declared with a serde default but the minimal scenario must give it"
        );
        let from = if minimal.contains_key(name.split('.').next().unwrap_or(""))
            && !name.starts_with("world")
        {
            &minimal
        } else {
            &full
        };
        assert!(
            round_trip(&without(from, name)).is_err(),
            "`{name}` is declared required, but a scenario without it reads"
        );
    }
    // A key declared required (outside the tagged laws and obstacles) is one they give.
    for key in k::EPISODE
        .iter()
        .chain(k::GOAL_AND_PATH)
        .chain(k::OBSTACLES_AND_GUSTS)
        .chain(k::FILTER_AND_QP)
        .chain(k::MISMATCH_AND_MJCF)
    {
        if matches!(key.default, KeyDefault::Required) && !key.key.starts_with("obstacles[]") {
            assert!(
                given.iter().any(|g| g == key.key),
                "`{}` is declared required, but the minimal scenarios do not give it",
                key.key
            );
        }
    }
    // Serde's defaults, through the rows (a missing one is an error of `schema`).
    let rows = schema().expect("schema");
    let default = |key: &str| {
        rows.iter()
            .find(|r| r.key == key)
            .map(|r| r.default.clone())
    };
    assert_eq!(default("filter.alpha").as_deref(), Some("0.95"));
    assert_eq!(default("filter.slack_penalty").as_deref(), Some("10000.0"));
    assert_eq!(default("limits.max_steps").as_deref(), Some("1000000"));
    assert_eq!(default("world.realise").as_deref(), Some("\"off\""));
    assert_eq!(
        default("path_following.max_lead_rad").as_deref(),
        Some("0.8")
    );
    assert_eq!(default("filter.delta").as_deref(), Some("0.05"));
}

#[test]
fn every_listed_spelling_of_a_kind_is_read() {
    let [_, full] = inputs().expect("inputs");
    let plain = k::EPISODE
        .iter()
        .chain(k::GOAL_AND_PATH)
        .chain(k::FILTER_AND_QP)
        .chain(k::MISMATCH_AND_MJCF);
    let mut checked = 0;
    for key in plain.filter(|key| key.ty.starts_with('"') && !key.key.ends_with(".kind")) {
        for spelling in key.ty.split(" | ").map(|s| s.trim_matches('"')) {
            let mut t = full.clone();
            crate::scenario::apply_override(&mut t, &format!("{}='{spelling}'", key.key))
                .expect("override");
            assert!(
                round_trip(&t).is_ok(),
                "`{}` = {spelling:?} is listed but does not read",
                key.key
            );
            checked += 1;
        }
        let mut t = full.clone();
        crate::scenario::apply_override(&mut t, &format!("{}='no-such-kind'", key.key))
            .expect("override");
        let Err(e) = round_trip(&t) else {
            panic!("`{}` reads a spelling it does not list", key.key)
        };
        // Serde's refusal names what it reads: each is listed (or, an alias, told).
        let msg = e.to_string();
        for name in msg.split('`').skip(1).step_by(2) {
            assert!(
                name == "no-such-kind"
                    || key.key.ends_with(name)
                    || key.ty.contains(&format!("\"{name}\""))
                    || key.doc.contains(&format!("`{name}`")),
                "`{}` reads `{name}`, which its type does not list: {msg}",
                key.key
            );
        }
    }
    assert!(checked > 30, "{checked} spellings");
}

/// Where a rule is probed: the scenario (a built-in, or `file:NAME` of scenarios/),
/// the overrides that set the value (`V` is replaced by the probe), and any others.
const PROBES: &[(&Key, &str, &[&str])] = &[
    (&k::INITIAL_STATE, "dubins", &["initial_state=[V, 0.0, 0.0]"]),
    (&k::DURATION_SECS, "dubins", &["duration_secs=V"]),
    (&k::CONTROL_DT_SECS, "dubins", &["control_dt_secs=V"]),
    (&k::SHIFT_START_SECS, "dubins", &["shift_start_secs=V"]),
    (&k::INITIAL_JITTER, "dubins", &["initial_jitter=[V, 0.0, 0.0]"]),
    (&k::GOAL_STATE, "dubins", &["goal.state=[V, 3.0, 0.0]"]),
    (&k::GOAL_TOLERANCE_M, "dubins", &["goal.tolerance_m=V"]),
    (&k::REFERENCE_CENTRE, "quadcopter-path", &["reference.centre=[V, 2.0]"]),
    (&k::REFERENCE_RADIUS, "quadcopter-path", &["reference.radius=V"]),
    (&k::REFERENCE_OMEGA, "quadcopter-path", &["reference.omega=V"]),
    (&k::REFERENCE_PHASE, "quadcopter-path", &["reference.phase=V"]),
    (&k::TRACKER_KP, "quadcopter-path", &["tracker.kp=V"]),
    (&k::TRACKER_KD, "quadcopter-path", &["tracker.kd=V"]),
    (&k::TRACKER_K_THETA, "quadcopter-path", &["tracker.k_theta=V"]),
    (&k::TRACKER_K_OMEGA, "quadcopter-path", &["tracker.k_omega=V"]),
    (&k::PF_MAX_LEAD_RAD, "quadcopter-path", &["path_following.max_lead_rad=V"]),
    (&k::PF_MAX_ERROR_M, "quadcopter-path", &["path_following.max_error_m=V"]),
    (&k::PF_STUCK_SPEED_MPS, "quadcopter-path", &["path_following.stuck_speed_mps=V"]),
    (&k::PF_STUCK_SECS, "quadcopter-path", &["path_following.stuck_secs=V"]),
    (&k::PF_STUCK_WINDOW_SECS, "quadcopter-path", &["path_following.stuck_window_secs=V"]),
    (&k::PF_STUCK_PROGRESS_M, "quadcopter-path", &["path_following.stuck_progress_m=V"]),
    (&k::WORLD_ADVERSARY_RADIUS, "dubins", &["world.adversary={kind='sample-worst', radius=V}"]),
    (&k::LAW_MEAN, "dubins", &["true_noise={kind='gaussian', mean=V, std=0.1}"]),
    (&k::LAW_STD, "dubins", &["true_noise={kind='gaussian', mean=0.0, std=V}"]),
    (&k::LAW_SCALE, "dubins", &["true_noise={kind='laplace', mean=0.0, scale=V}"]),
    (&k::LAW_DOF, "dubins", &["true_noise={kind='student-t', mean=0.0, scale=0.1, dof=V}"]),
    (&k::LAW_LO, "dubins", &["true_noise={kind='uniform', lo=V, hi=1e7}"]),
    (&k::LAW_HI, "dubins", &["true_noise={kind='uniform', lo=-1e7, hi=V}"]),
    (&k::LAW_MEAN1, "dubins", &["true_noise={kind='mixture', mean1=V, std1=0.1, mean2=0.0, std2=0.1, weight=0.5}"]),
    (&k::LAW_STD1, "dubins", &["true_noise={kind='mixture', mean1=0.0, std1=V, mean2=0.0, std2=0.1, weight=0.5}"]),
    (&k::LAW_MEAN2, "dubins", &["true_noise={kind='mixture', mean1=0.0, std1=0.1, mean2=V, std2=0.1, weight=0.5}"]),
    (&k::LAW_STD2, "dubins", &["true_noise={kind='mixture', mean1=0.0, std1=0.1, mean2=0.0, std2=V, weight=0.5}"]),
    (&k::LAW_WEIGHT, "dubins", &["true_noise={kind='mixture', mean1=0.0, std1=0.1, mean2=0.0, std2=0.1, weight=V}"]),
    (&k::LAW_ALPHA, "dubins", &["true_noise={kind='cvar-worst', base={kind='gaussian', mean=0.0, std=0.1}, alpha=V, radius=0.01}"]),
    (&k::LAW_RADIUS, "dubins", &["true_noise={kind='cvar-worst', base={kind='gaussian', mean=0.0, std=0.1}, alpha=0.9, radius=V}"]),
    (&k::LAW_THRESHOLD, "dubins", &["true_noise={kind='chance-worst', base={kind='gaussian', mean=0.0, std=0.1}, threshold=V, radius=0.01}"]),
    (&k::OBSTACLE_CENTRE, "dubins", &["obstacles=[{kind='circle', name='o', centre=[V, 1.4], radius=0.4}]"]),
    (&k::OBSTACLE_RADIUS, "dubins", &["obstacles=[{kind='circle', name='o', centre=[1.6, 1.4], radius=V}]"]),
    (&k::OBSTACLE_SIGMA0, "dubins", &["obstacles=[{kind='noisy-rim', name='o', centre=[1.6, 1.4], radius=0.4, sigma0=V, sigma1=0.1, band=0.1}]"]),
    (&k::OBSTACLE_SIGMA1, "dubins", &["obstacles=[{kind='noisy-rim', name='o', centre=[1.6, 1.4], radius=0.4, sigma0=0.1, sigma1=V, band=0.1}]"]),
    (&k::OBSTACLE_BAND, "dubins", &["obstacles=[{kind='noisy-rim', name='o', centre=[1.6, 1.4], radius=0.4, sigma0=0.1, sigma1=0.1, band=V}]"]),
    (&k::OBSTACLE_MARGIN, "file:arm-link", &["obstacles=[{kind='geometry', name='p', shape='sphere', centre=[1.0, 0.5, 0.0], radius=0.05, robot_geoms='all', margin=V}]"]),
    (&k::OBSTACLE_FROM, "file:arm-link", &["obstacles=[{kind='geometry', name='p', shape='capsule', from=[V, 0.5, 0.0], to=[1.0, 0.6, 1e300], radius=0.05, robot_geoms='all'}]"]),
    (&k::OBSTACLE_TO, "file:arm-link", &["obstacles=[{kind='geometry', name='p', shape='capsule', from=[1.0, 0.5, 1e300], to=[V, 0.6, 0.0], radius=0.05, robot_geoms='all'}]"]),
    (&k::OBSTACLE_HALF_SIZES, "file:arm-link", &["obstacles=[{kind='geometry', name='p', shape='box', centre=[1.0, 0.5, 0.0], half_sizes=[V, 0.1, 0.1], robot_geoms='all'}]"]),
    (&k::OBSTACLE_YAW, "file:arm-link", &["obstacles=[{kind='geometry', name='p', shape='box', centre=[1.0, 0.5, 0.0], half_sizes=[0.1, 0.1, 0.1], yaw=V, robot_geoms='all'}]"]),
    (&k::OBSTACLE_NORMAL, "dubins", &["obstacles=[{kind='half-plane', name='o', normal=[V, 1.0], offset=4.0}]"]),
    (&k::OBSTACLE_OFFSET, "dubins", &["obstacles=[{kind='half-plane', name='o', normal=[0.0, 1.0], offset=V}]"]),
    (&k::OBSTACLE_MIN, "dubins", &["obstacles=[{kind='state-bound', name='o', index=2, min=V}]"]),
    (&k::OBSTACLE_MAX, "dubins", &["obstacles=[{kind='state-bound', name='o', index=2, max=V}]"]),
    (&k::GUST_START_SECS, "dubins", &["gusts=[{start_secs=V, duration_secs=1.0, force=[0.0, 0.0]}]"]),
    (&k::GUST_DURATION_SECS, "dubins", &["gusts=[{start_secs=0.0, duration_secs=V, force=[0.0, 0.0]}]"]),
    (&k::GUST_FORCE, "dubins", &["gusts=[{start_secs=0.0, duration_secs=1.0, force=[V, 0.0]}]"]),
    (&k::GUST_TORQUE, "dubins", &["gusts=[{start_secs=0.0, duration_secs=1.0, force=[0.0, 0.0], torque=V}]"]),
    (&k::FILTER_ALPHA, "dubins", &["filter.alpha=V"]),
    (&k::FILTER_LAMBDA, "dubins", &["filter.lambda=V"]),
    (&k::FILTER_EPSILON, "dubins", &["filter.epsilon=V"]),
    (&k::FILTER_EPSILON_CONFIDENCE, "dubins", &["filter.support=[-0.5, 0.5]", "filter.epsilon={confidence=V}"]),
    (&k::FILTER_SUPPORT, "dubins", &["filter.support=[V, 1e7]"]),
    (&k::FILTER_N_SAMPLES, "dubins", &["filter.n_samples=V"]),
    (&k::FILTER_GAINS, "dubins", &["filter.gains=[[V, 1.0]]"]),
    (&k::FILTER_SLACK_PENALTY, "dubins", &["filter.slack_penalty=V"]),
    (&k::FILTER_DELTA, "dubins", &["filter.measure='sample-var'", "filter.delta=V"]),
    (&k::QP_Q_U, "dubins", &["qp.q_u=[V, 1.0, 1.0]"]),
    (&k::QP_Q_DELTA, "dubins", &["qp.q_delta=V"]),
    (&k::QP_CLF_RATE, "dubins", &["qp.clf_rate=V"]),
    (&k::MISMATCH_MASS_SCALE, "dubins", &["mismatch.mass_scale=V"]),
    (&k::MISMATCH_INERTIA_SCALE, "dubins", &["mismatch.inertia_scale=V"]),
    (&k::MISMATCH_SERVO_GAIN_SCALE, "dubins", &["mismatch.servo_gain_scale=V"]),
    (&k::MISMATCH_ROTOR_TIME_CONSTANT_SECS, "quadcopter", &["mismatch.rotor_time_constant_secs=V"]),
    (&k::MISMATCH_WHEEL_FRICTION, "diffdrive", &["mismatch.wheel_friction=V"]),
    (&k::MISMATCH_LINEAR_DRAG_NSPM, "dubins", &["mismatch.linear_drag_nspm=V"]),
    (&k::MISMATCH_CONTROL_DELAY_STEPS, "dubins", &["mismatch.control_delay_steps=V"]),
    (&k::MISMATCH_STATE_NOISE_STD, "dubins", &["mismatch.state_noise_std=[V, 0.0, 0.0]"]),
    (&k::MJCF_KP, "file:point-mass", &["mjcf.kp=V"]),
    (&k::MJCF_KD, "file:point-mass", &["mjcf.kd=V"]),
    (&k::MJCF_POINT_RADIUS_M, "file:point-mass", &["mjcf.point_radius_m=V"]),
    (&k::MJCF_ATTITUDE_KP, "file:point-mass", &["mjcf.attitude_kp=V"]),
    (&k::MJCF_ATTITUDE_KD, "file:point-mass", &["mjcf.attitude_kd=V"]),
    (&k::MJCF_Q_TARGET, "file:point-mass", &["mjcf.nominal='joint-pd'", "mjcf.q_target=[V, 0.0]"]),
];

/// Keys with a rule the scenario's validation does not enforce, and why.
const NOT_PROBED: &[(&str, &str)] = &[];

/// A probe as TOML: integers for integer keys, `nan`/`inf` spelled TOML's way.
fn toml_number(v: f64, integer: bool) -> Option<String> {
    Some(match v {
        v if v.is_nan() => "nan".to_owned(),
        v if v.is_infinite() => if v > 0.0 { "inf" } else { "-inf" }.to_owned(),
        v if integer => {
            if v.fract() != 0.0 {
                return None;
            }
            format!("{}", v as i64)
        }
        v => format!("{v:?}"),
    })
}

/// A message a rule gives (so a refusal for another reason is not mistaken for it).
fn is_rule_message(reason: &str) -> bool {
    ["must be finite", "must be in ", "must be ≥ "]
        .iter()
        .any(|m| reason.contains(m))
}

/// Where validation disagrees with `rule` as the range of `key`, probed through
/// `overrides` of `base`: a value inside it refused by a range message naming the
/// key, or one outside it accepted.
fn disagreements(key: &Key, rule: Rule, base: &str, overrides: &[&str]) -> Vec<String> {
    let name = key.key.rsplit(['.', ']']).next().unwrap_or(key.key);
    let integer = key.ty == "integer";
    let (inside, outside) = rule.probes();
    let mut out = Vec::new();
    let run = |v: &str| {
        let o: Vec<String> = overrides.iter().map(|s| s.replace('V', v)).collect();
        match base.strip_prefix("file:") {
            Some(f) => Scenario::from_file(&manifest().join(format!("scenarios/{f}.toml")), &o),
            None => Scenario::builtin(base, &o),
        }
    };
    for v in inside {
        let Some(text) = toml_number(v, integer) else {
            continue;
        };
        if let Err(e) = run(&text) {
            let msg = e.to_string();
            if msg.contains(name) && is_rule_message(&msg) {
                out.push(format!(
                    "`{}` = {text} is inside {rule} but refused: {msg}",
                    key.key
                ));
            }
        }
    }
    for v in outside {
        let Some(text) = toml_number(v, integer) else {
            continue;
        };
        match run(&text) {
            Ok(_) => out.push(format!(
                "`{}` = {text} is outside {rule} but accepted",
                key.key
            )),
            Err(e) if !e.to_string().contains(name) => out.push(format!(
                "`{}` = {text} is refused without naming it: {e}",
                key.key
            )),
            Err(_) => {}
        }
    }
    out
}

#[test]
fn every_declared_rule_is_what_validation_enforces() {
    let all = k::EPISODE
        .iter()
        .chain(k::GOAL_AND_PATH)
        .chain(k::LAW)
        .chain(k::OBSTACLES_AND_GUSTS)
        .chain(k::FILTER_AND_QP)
        .chain(k::MISMATCH_AND_MJCF);
    for key in all.filter(|key| key.rule != Rule::Any) {
        let probed = PROBES.iter().any(|(p, _, _)| p.key == key.key);
        let skipped = NOT_PROBED.iter().any(|(n, _)| *n == key.key);
        assert!(probed || skipped, "`{}` has a rule but no probe", key.key);
    }
    let mut wrong = Vec::new();
    for (key, base, overrides) in PROBES {
        wrong.extend(disagreements(key, key.rule, base, overrides));
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

#[test]
fn a_declared_rule_that_validation_does_not_enforce_is_caught() {
    // Planted: α declared `≥ 0` (validation refuses 0 and 1), the slack penalty
    // declared in (0, 1) (validation takes 1000).
    let alpha = disagreements(
        &k::FILTER_ALPHA,
        Rule::NonNegative,
        "dubins",
        &["filter.alpha=V"],
    );
    assert!(
        alpha.iter().any(|d| d.contains("= 0.0 is inside")),
        "{alpha:?}"
    );
    let slack = disagreements(
        &k::FILTER_SLACK_PENALTY,
        Rule::OpenUnit,
        "dubins",
        &["filter.slack_penalty=V"],
    );
    assert!(
        slack
            .iter()
            .any(|d| d.contains("outside (0, 1) but accepted")),
        "{slack:?}"
    );
}

#[test]
fn the_guarded_point_is_exactly_one_key() {
    let text = std::fs::read_to_string(manifest().join("scenarios/arm.toml")).expect("arm");
    let load = |from: &str, to: &str| {
        let t = text.replace("site = \"ee\"", to);
        assert!(from.is_empty() || t != text);
        Scenario::from_toml_str(&t, "arm.toml", &[])
    };
    assert!(load("", "site = \"ee\"").is_ok());
    let two = load("site", "site = \"ee\"\nbody = \"link2\"").expect_err("two points");
    assert!(
        two.to_string()
            .contains("only one of mjcf.site, mjcf.body and mjcf.geom"),
        "{two}"
    );
    let none = load("site", "").expect_err("no point");
    assert!(
        none.to_string().contains("name the guarded point"),
        "{none}"
    );
    let body = load("site", "body = \"link2\"").expect("a body alone");
    assert_eq!(
        body.mjcf.as_ref().and_then(|m| m.point()),
        Some((crate::scenario::MjcfPointKind::Body, "link2"))
    );
}
