//! Every key of a scenario file: its type, unit, range and default, as
//! `drcbf scenarios --schema` lists them. Keys of a tagged table carry the kind they
//! belong to (`true_noise.dof` of `student-t`); `[]` marks an array of tables
//! (`obstacles[].centre`). A test flattens every built-in and shipped scenario,
//! serialised with all its defaults, and checks each key is listed here.

/// One key of a scenario file.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct SchemaKey {
    /// Dotted key (`filter.alpha`, `obstacles[].radius`).
    pub key: &'static str,
    /// TOML type and the values it takes (`float`, `"a" | "b"`, `[float, float]`).
    pub ty: &'static str,
    /// Unit (`-` for none).
    pub unit: &'static str,
    /// Range or condition.
    pub range: &'static str,
    /// Default (`required` when it has none).
    pub default: &'static str,
    /// What it means.
    pub doc: &'static str,
}

const fn k(
    key: &'static str,
    ty: &'static str,
    unit: &'static str,
    range: &'static str,
    default: &'static str,
    doc: &'static str,
) -> SchemaKey {
    SchemaKey {
        key,
        ty,
        unit,
        range,
        default,
        doc,
    }
}

/// The noise law keys of the table `t` (`controller_noise`, `true_noise`).
macro_rules! law_keys {
    ($t:literal) => {
        [
            k(concat!($t, ".kind"), "\"gaussian\" | \"laplace\" | \"student-t\" | \"uniform\" | \"mixture\" | \"cvar-worst\" | \"chance-worst\"", "-", "-", "required", "the law; its other keys follow (a change of kind by --set drops the keys the new kind lacks)"),
            k(concat!($t, ".mean"), "float", "as h", "finite", "required", "location (gaussian, laplace, student-t)"),
            k(concat!($t, ".std"), "float", "as h", "> 0", "required", "standard deviation (gaussian; not the variance)"),
            k(concat!($t, ".scale"), "float", "as h", "> 0", "required", "scale b (laplace, std = √2·b) or scale (student-t)"),
            k(concat!($t, ".dof"), "float", "-", "> 0", "required", "degrees of freedom ν (student-t)"),
            k(concat!($t, ".lo"), "float", "as h", "< hi", "required", "lower end (uniform)"),
            k(concat!($t, ".hi"), "float", "as h", "> lo", "required (uniform); none (cvar-worst)", "upper end (uniform); support bound nothing is moved above (cvar-worst)"),
            k(concat!($t, ".mean1"), "float", "as h", "finite", "required", "first component's mean (mixture)"),
            k(concat!($t, ".std1"), "float", "as h", "> 0", "required", "first component's standard deviation (mixture)"),
            k(concat!($t, ".mean2"), "float", "as h", "finite", "required", "second component's mean (mixture)"),
            k(concat!($t, ".std2"), "float", "as h", "> 0", "required", "second component's standard deviation (mixture)"),
            k(concat!($t, ".weight"), "float", "-", "[0, 1]", "required", "probability of the second component (mixture)"),
            k(concat!($t, ".base"), "law table", "-", "a continuous law", "required", "the nominal law the adversarial law pushes forward (cvar-worst, chance-worst)"),
            k(concat!($t, ".alpha"), "float", "-", "(0, 1)", "required", "CVaR level whose upper tail moves (cvar-worst)"),
            k(concat!($t, ".radius"), "float", "as h", "≥ 0", "required", "W1 radius spent exactly (cvar-worst, chance-worst)"),
            k(concat!($t, ".threshold"), "float", "as h", "finite", "required", "threshold t of P(w > t) (chance-worst)"),
        ]
    };
}

const TOP: [SchemaKey; 12] = [
    k("name", "string", "-", "-", "required", "scenario name (in tables, records and recordings)"),
    k("robot", "\"unicycle\" | \"planar-quadcopter\" | \"diff-drive\" | \"mjcf\"", "-", "-", "required", "the controller's model (mjcf: derived from the model's MJCF)"),
    k("model", "string", "-", "\"builtin:NAME\" or an MJCF path", "required", "the MJCF MuJoCo simulates (a relative path is also looked up beside the scenario file)"),
    k("initial_state", "[float, …]", "m, rad, m/s, rad/s", "the robot's state length, finite", "required", "start state"),
    k("duration_secs", "float", "s", "> 0; steps ≤ limits.max_steps", "required", "episode length"),
    k("control_dt_secs", "float", "s", "(0, duration_secs]", "required", "control period"),
    k("seed", "integer", "-", "0 ..= 2⁶³ − 1", "required", "seed of every draw (noise, samples, jitter); `drcbf run --seed` and a batch's seeds set it"),
    k("obstacles", "array of tables", "-", "-", "[]", "the barriers, one table per obstacle"),
    k("shift_start_secs", "float", "s", "≥ 0", "0", "time from which the world's noise is `true_noise` (before: `controller_noise`)"),
    k("gusts", "array of tables", "-", "-", "[]", "external force/torque pulses (quadcopter)"),
    k("initial_jitter", "[float, …]", "as initial_state", "[0, 1e6] each", "[]", "half-widths of a seeded uniform jitter of the start state"),
    k("mismatch", "table", "-", "-", "none", "physics that departs from the controller's model"),
];

const GOAL_AND_PATH: [SchemaKey; 21] = [
    k(
        "goal.state",
        "[float, …]",
        "m, rad",
        "≥ 2 entries, finite",
        "no goal",
        "goal state (the position first)",
    ),
    k(
        "goal.tolerance_m",
        "float",
        "m",
        "> 0",
        "required",
        "distance counted as reached",
    ),
    k(
        "reference.centre",
        "[float, float]",
        "m",
        "finite",
        "no reference",
        "centre of the reference circle (tracking scenarios)",
    ),
    k(
        "reference.radius",
        "float",
        "m",
        "> 0",
        "required",
        "its radius",
    ),
    k(
        "reference.omega",
        "float",
        "rad/s",
        "finite",
        "required",
        "angular speed along it",
    ),
    k(
        "reference.phase",
        "float",
        "rad",
        "finite",
        "required",
        "phase at t = 0",
    ),
    k(
        "tracker.kp",
        "float",
        "1/s²",
        "≥ 0",
        "required",
        "position gain of the tracking nominal",
    ),
    k(
        "tracker.kd",
        "float",
        "1/s",
        "≥ 0",
        "required",
        "velocity gain",
    ),
    k(
        "tracker.k_theta",
        "float",
        "1/s²",
        "≥ 0",
        "required",
        "attitude gain",
    ),
    k(
        "tracker.k_omega",
        "float",
        "1/s",
        "≥ 0",
        "required",
        "attitude-rate gain",
    ),
    k(
        "path_following.max_lead_rad",
        "float",
        "rad",
        "> 0",
        "see docs/results.md",
        "how far the reference may lead the robot along the circle",
    ),
    k(
        "path_following.max_error_m",
        "float",
        "m",
        "> 0",
        "see docs/results.md",
        "cross-track error beyond which the reference waits",
    ),
    k(
        "path_following.stuck_speed_mps",
        "float",
        "m/s",
        "> 0",
        "see docs/results.md",
        "speed under which the robot counts as stopped",
    ),
    k(
        "path_following.stuck_secs",
        "float",
        "s",
        "> 0",
        "see docs/results.md",
        "how long stopped counts as stuck",
    ),
    k(
        "path_following.stuck_window_secs",
        "float",
        "s",
        "> 0",
        "see docs/results.md",
        "window of the progress test",
    ),
    k(
        "path_following.stuck_progress_m",
        "float",
        "m",
        "> 0",
        "see docs/results.md",
        "progress along the path under which the window counts as stuck",
    ),
    k(
        "world.realise",
        "\"off\" | \"per-step\" | \"per-episode\"",
        "-",
        "-",
        "\"off\"",
        "whether MuJoCo realises the world's noise as obstacle geometry (`realize` also read)",
    ),
    k(
        "world.adversary.kind",
        "\"sample-worst\" | \"sample-chance-worst\"",
        "-",
        "-",
        "none",
        "the world plays, each step and obstacle, the worst law in the W1 ball around the controller's own samples: for CVaR_α (the upper 1 − α tail moved up by radius/(1 − α), never above filter.support), or for P(h > 0) (the samples nearest below h = 0 moved just above it); replaces true_noise from shift_start_secs on",
    ),
    k(
        "world.adversary.radius",
        "float",
        "as h",
        "≥ 0",
        "required",
        "the ball's W1 radius around the samples (at filter.epsilon the sample-worst law attains R)",
    ),
    k(
        "limits.max_steps",
        "integer",
        "steps",
        "≥ 1; checked against memory",
        "1000000",
        "most control steps of an episode",
    ),
    k(
        "limits.max_samples",
        "integer",
        "samples",
        "≥ 1; checked against memory",
        "1000000",
        "most samples per step",
    ),
];

const OBSTACLES_AND_GUSTS: [SchemaKey; 11] = [
    k("obstacles[].kind", "\"circle\" | \"noisy-rim\" | \"uncertain-centre\"", "-", "-", "required", "h = ρ² − ‖r − c‖² + w (circle); + σ(r) ξ with a rim peak (noisy-rim); c + w, w ∈ ℝ² (uncertain-centre)"),
    k("obstacles[].name", "string", "-", "unique", "required", "name in tables and recordings"),
    k("obstacles[].centre", "[float, float]", "m", "finite", "required", "centre c"),
    k("obstacles[].radius", "float", "m", "> 0", "required", "physical radius ρ (the barrier adds the robot's radius)"),
    k("obstacles[].sigma0", "float", "-", "> 0", "required", "base noise scale σ₀ (noisy-rim)"),
    k("obstacles[].sigma1", "float", "-", "> 0", "required", "rim noise scale σ₁ (noisy-rim)"),
    k("obstacles[].band", "float", "m", "> 0", "required", "rim band width (noisy-rim)"),
    k("gusts[].start_secs", "float", "s", "≥ 0", "required", "start of the pulse"),
    k("gusts[].duration_secs", "float", "s", "> 0", "required", "its length"),
    k("gusts[].force", "[float, float]", "N", "finite", "required", "force in the plane of motion"),
    k("gusts[].torque", "float", "N m", "finite", "required", "torque"),
];

const FILTER_AND_QP: [SchemaKey; 20] = [
    k("filter.kind", "\"none\" | \"cbf\" | \"dr-cbf\" | \"cvar-cbc\" | \"ho-dr-cbf\" | \"ho-dr-cbf-approx\"", "-", "-", "required", "the filter (`nominal` = `none`; `ho-dr-cbf-exact` = `ho-dr-cbf`)"),
    k("filter.cbf_measurement", "\"noise-free\" | \"one-sample\"", "-", "-", "\"noise-free\"", "what the vanilla CBF sees: h(x, 0) or h(x, w) of one sample"),
    k("filter.measure", "\"mean\" | \"worst\" | \"cvar\" | \"paper-case2\" | \"wasserstein-penalty\" | \"wasserstein-ball\" | \"gaussian\" | \"moment\" | \"conformal\" | \"sample-var\"", "-", "-", "required", "the risk R of the samples (worst: their maximum; wasserstein-ball: the worst CVaR within ε; the baselines: mean + Φ⁻¹(α)·std, Cantelli's mean + sqrt(α/(1−α))·std, the ⌈(N+1)α⌉-th sample, the binomial 1 − δ order statistic)"),
    k("filter.alpha", "float", "-", "(0, 1)", "0.95", "CVaR level α: R ≤ 0 promises P(h > 0) ≤ 1 − α under the premise"),
    k("filter.lambda", "float", "-", "[0, 1e150]", "1.0", "penalty λ of the penalised Wasserstein forms"),
    k("filter.epsilon", "float | { confidence = float }", "as h", "[0, 1e150]; confidence in (0, 1)", "0.0", "ball radius ε (wasserstein-ball only), or the DKW radius of the support's width and N at a confidence"),
    k("filter.support", "[float, float]", "as h", "lo ≤ hi, finite", "none", "declared noise support [lo, hi] (required by the penalised forms, optional for the ball)"),
    k("filter.delta", "float", "-", "(0, 1)", "0.05", "sample-var only: its order statistic bounds the world's VaR_α with probability ≥ 1 − δ over the samples"),
    k("filter.path", "\"closed-form\" | \"program\"", "-", "-", "\"closed-form\"", "how R is evaluated (program: Clarabel, checked against the closed form)"),
    k("filter.n_samples", "integer", "samples", "1 ..= limits.max_samples", "required", "samples N per step"),
    k("filter.sampling", "\"per-step\" | \"per-episode\"", "-", "-", "\"per-step\"", "fresh samples every step, or one set per episode"),
    k("filter.samples", "\"nominal\" | \"world\" | \"window\"", "-", "-", "\"nominal\"", "where the samples come from: the controller's law, the world's, or the last N realised values (`true` = `world`, still read)"),
    k("filter.gains", "[[float, float], …]", "1/s, 1/s", "> 0, finite", "required", "(κ₁, κ₂) per obstacle (one pair broadcasts)"),
    k("filter.slack_penalty", "float", "-", "> 0", "1e4", "penalty M of the relaxed QP's slack"),
    k("filter.reuse_solver", "bool", "-", "-", "true", "update Clarabel in place between steps"),
    k("filter.qp_solver", "\"active-set\" | \"clarabel\"", "-", "-", "\"active-set\"", "the QP solver tried first"),
    k("qp.objective", "\"clf\" | \"min-norm\"", "-", "-", "required", "the paper's CLF-CBF QP, or the minimally invasive ‖u − u_nom‖²"),
    k("qp.q_u", "[float, …]", "-", "> 0, one per input", "[] (ones)", "diagonal of Q (CLF)"),
    k("qp.q_delta", "float", "-", "> 0", "10.0", "weight of δ² (CLF)"),
    k("qp.clf_rate", "float", "1/s", "> 0", "1.0", "CLF rate γ"),
];

const MISMATCH_AND_MJCF: [SchemaKey; 15] = [
    k(
        "mismatch.mass_scale",
        "float",
        "-",
        "> 0",
        "1.0",
        "robot masses × this",
    ),
    k(
        "mismatch.inertia_scale",
        "float",
        "-",
        "> 0",
        "1.0",
        "robot inertias × this",
    ),
    k(
        "mismatch.servo_gain_scale",
        "float",
        "-",
        "> 0",
        "1.0",
        "velocity-servo gains × this",
    ),
    k(
        "mismatch.rotor_time_constant_secs",
        "float",
        "s",
        "≥ 0",
        "0",
        "quadcopter rotor spin-up lag",
    ),
    k(
        "mismatch.wheel_friction",
        "float",
        "-",
        "> 0",
        "the model's",
        "diff-drive wheel friction",
    ),
    k(
        "mismatch.linear_drag_nspm",
        "float",
        "N s/m",
        "≥ 0",
        "0",
        "linear drag on the robot's translation",
    ),
    k(
        "mismatch.control_delay_steps",
        "integer",
        "steps",
        "≥ 0",
        "0",
        "control delay",
    ),
    k(
        "mismatch.state_noise_std",
        "[float, …]",
        "as the state",
        "≥ 0, one per state entry",
        "[]",
        "Gaussian noise on the state the controller reads",
    ),
    k(
        "mjcf.site",
        "string",
        "-",
        "a site of the model",
        "required (robot = mjcf)",
        "the site the barriers and the goal refer to",
    ),
    k(
        "mjcf.controller_model",
        "string",
        "-",
        "an MJCF path",
        "the simulated model",
        "the controller's own MJCF (same joints and actuators)",
    ),
    k(
        "mjcf.nominal",
        "\"site-pd\" | \"joint-pd\"",
        "-",
        "-",
        "\"site-pd\"",
        "nominal controller",
    ),
    k(
        "mjcf.kp",
        "float",
        "1/s²",
        "> 0",
        "4.0",
        "its proportional gain",
    ),
    k(
        "mjcf.kd",
        "float",
        "1/s",
        "≥ 0",
        "4.0",
        "its derivative gain",
    ),
    k(
        "mjcf.q_target",
        "[float, …]",
        "m, rad",
        "one per joint",
        "required (joint-pd)",
        "joint targets",
    ),
    k(
        "mjcf.site_radius_m",
        "float",
        "m",
        "> 0",
        "the site's size",
        "the robot's radius about the site",
    ),
];

/// Every key, in file order.
pub fn schema() -> Vec<SchemaKey> {
    let mut v = Vec::new();
    v.extend(TOP);
    v.extend(GOAL_AND_PATH);
    v.extend(law_keys!("controller_noise"));
    v.extend(law_keys!("true_noise"));
    v.extend(OBSTACLES_AND_GUSTS);
    v.extend(FILTER_AND_QP);
    v.extend(MISMATCH_AND_MJCF);
    v
}

/// The schema as a markdown table.
pub fn schema_markdown() -> String {
    let mut s = String::from(
        "| key | type | unit | range | default | meaning |\n|---|---|---|---|---|---|\n",
    );
    for e in schema() {
        s.push_str(&format!(
            "| `{}` | {} | {} | {} | {} | {} |\n",
            e.key,
            e.ty.replace('|', "\\|"),
            e.unit,
            e.range,
            e.default,
            e.doc
        ));
    }
    s
}

/// Dotted keys of a TOML value: tables recurse, arrays of tables add `[]`.
pub fn flatten_keys(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                // A law table nested in a law (`base`) is listed as one key.
                if k == "base" {
                    out.push(key);
                    continue;
                }
                flatten_keys(&key, x, out);
            }
        }
        toml::Value::Array(a) if a.iter().any(|x| x.is_table()) => {
            for x in a {
                flatten_keys(&format!("{prefix}[]"), x, out);
            }
        }
        _ => out.push(prefix.to_owned()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_key_of_every_shipped_scenario_is_listed() {
        let listed: std::collections::HashSet<&str> = schema().iter().map(|e| e.key).collect();
        assert_eq!(listed.len(), schema().len(), "a key is listed twice");
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
        let mut scenarios: Vec<super::super::Scenario> = super::super::BUILTINS
            .iter()
            .map(|(n, _)| super::super::Scenario::builtin(n, &[]).expect("builtin"))
            .collect();
        for f in std::fs::read_dir(&dir).expect("scenarios/").flatten() {
            scenarios.push(super::super::Scenario::from_file(&f.path(), &[]).expect("file"));
        }
        // The optional tables and kinds no shipped file uses.
        let extra = [
            "true_noise={kind='student-t', mean=0.0, scale=0.1, dof=3.0}",
            "controller_noise={kind='mixture', mean1=0.0, std1=0.1, mean2=0.1, std2=0.1, weight=0.1}",
            "obstacles=[{kind='noisy-rim', name='o', centre=[1.6, 1.4], radius=0.4, sigma0=0.05, sigma1=0.1, band=0.1}]",
            "world.realise='per-step'",
        ];
        for e in extra {
            scenarios.push(super::super::Scenario::builtin("dubins", &[e.to_owned()]).expect(e));
        }
        scenarios.push(
            super::super::Scenario::builtin(
                "diffdrive",
                &["mismatch.wheel_friction=0.5".to_owned()],
            )
            .expect("wheel friction"),
        );
        let mut seen = std::collections::HashSet::new();
        for s in &scenarios {
            let v = toml::Value::try_from(s).expect("serialise");
            let mut keys = Vec::new();
            flatten_keys("", &v, &mut keys);
            for key in keys {
                assert!(
                    listed.contains(key.as_str()),
                    "`{key}` of `{}` is not in the schema",
                    s.name
                );
                seen.insert(key);
            }
        }
        assert!(seen.len() > 60, "{} keys seen", seen.len());
    }
}
