//! Third-party MJCFs as their authors wrote them (`tests/stock_mjcf/`, vendored
//! byte for byte from the Gymnasium and dm_control wheels with their licences): the
//! files are upstream's, they load from any working folder (dm_control's `<include>`s
//! resolve against the model's folder), the derived model is MuJoCo's own dynamics,
//! and the obstacles drcbf places need nothing from the model.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use drcbf_core::dynamics::ControlAffine;
use drcbf_core::scenario::Scenario;
use drcbf_sim::episode::{guarded_point_at, load_model};
use drcbf_sim::MjcfModel;
use mujoco_rs::prelude::MjData;
use nalgebra::DVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sha2::{Digest, Sha256};

fn stock(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/stock_mjcf")
        .join(rel)
}

/// Upstream's sha256 of each vendored file, from the wheels' `RECORD` files
/// (gymnasium 1.4.0, dm_control 1.0.54), hex.
const UPSTREAM: [(&str, &str); 7] = [
    (
        "dm_control/point_mass.xml",
        "2567ced7cf592f28fb4551e9de26074fd11ad0e343d2928b03ce5b21b9d9c8d0",
    ),
    (
        "gymnasium/reacher.xml",
        "3fabc64fc738326485a8231a9a649f784090a0c3d8215f8d2ccd6038b8e60cc4",
    ),
    (
        "gymnasium/inverted_pendulum.xml",
        "80910a9af85cd47072be82d6f92c5e6a115d0eecc3eb464e58542b285c89fb7f",
    ),
    (
        "dm_control/reacher.xml",
        "849e1e3dd8e79b8f5796bd6e32b0d7a51b916355584402d8f803d74ad35ad193",
    ),
    (
        "dm_control/common/skybox.xml",
        "71db77c7c88dd4e1b54eb394deecfba673bbf539d110de68aa229dee00abf107",
    ),
    (
        "dm_control/common/visual.xml",
        "1e338ca511de35b902c4ca944d857c23fe4e7a5aea46a475cdc317dd454245b0",
    ),
    (
        "dm_control/common/materials.xml",
        "83ee4f7d3f0c9b3003ad121c2c35169a32a922c437321278f27db60d577ccfac",
    ),
];

#[test]
fn the_vendored_files_are_upstreams_byte_for_byte() {
    for (rel, want) in UPSTREAM {
        let bytes = std::fs::read(stock(rel)).expect(rel);
        let got: String = Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(got, want, "{rel} differs from upstream");
    }
}

/// Runs `f` with the working folder somewhere else than the model's (the includes
/// must not depend on it).
fn elsewhere<T>(f: impl FnOnce() -> T) -> T {
    let d = std::env::temp_dir();
    std::env::set_current_dir(&d).expect("cd");
    f()
}

fn scenario(name: &str) -> Scenario {
    let path = stock(name);
    Scenario::from_file(&path, &[]).expect(name)
}

/// Worst `|(f + g u)_v − qacc_smooth|` over random states and inputs, the
/// acceleration MuJoCo itself computes on a fresh data of the same model.
fn worst_against_mujoco(model: &MjcfModel, seed: u64) -> f64 {
    let nv = model.dofs();
    let (lo, hi) = model.input_bounds();
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let mut worst: f64 = 0.0;
    for _ in 0..200 {
        let x = DVector::from_fn(2 * nv, |i, _| {
            let half = if i < nv { 1.0 } else { 3.0 };
            r.random_range(-half..half)
        });
        let u = DVector::from_fn(lo.len(), |i, _| r.random_range(lo[i]..hi[i]));
        let xdot = model.xdot(&x, &u);
        let mut d = MjData::new(Arc::clone(model.model()));
        d.qpos_mut().copy_from_slice(&x.as_slice()[..nv]);
        d.qvel_mut().copy_from_slice(&x.as_slice()[nv..]);
        d.ctrl_mut().copy_from_slice(u.as_slice());
        d.forward();
        let scale = d.qacc_smooth().iter().fold(1.0_f64, |a, v| a.max(v.abs()));
        for i in 0..nv {
            worst = worst.max((xdot[nv + i] - d.qacc_smooth()[i]).abs() / scale);
        }
    }
    worst
}

#[test]
fn stock_models_derive_mujocos_own_dynamics_from_any_folder() {
    for (file, expect_nv) in [
        ("gymnasium/reacher.xml", 4),
        ("dm_control/reacher.xml", 2),
        ("dm_control/point_mass.xml", 2),
    ] {
        let path = stock(file);
        let model = elsewhere(|| MjcfModel::from_path(&path)).expect(file);
        assert_eq!(model.dofs(), expect_nv, "{file}");
        let worst = worst_against_mujoco(&model, 7);
        println!("{file}: worst relative |f + g u − qacc_smooth| = {worst:.1e}");
        assert!(worst < 1e-9, "{file}: {worst}");
    }
}

#[test]
fn obstacles_are_placed_without_a_frame_or_class_and_collide_or_are_measured() {
    // Gymnasium's reacher: contacts on; the fingertip geom has contype 0 but
    // conaffinity 1, which the placed obstacle's contact bits meet.
    let g = elsewhere(|| load_model(&scenario("gymnasium-reacher.toml"))).expect("gymnasium");
    assert_eq!(g.obstacles().len(), 1);
    assert_eq!(g.obstacles()[0].name, "post");
    assert_eq!(g.contact_blind(), None);
    // dm_control's point mass disables contacts: the model says so, and collisions
    // are measured by distance.
    let d = elsewhere(|| load_model(&scenario("dm-control-point-mass.toml"))).expect("dm_control");
    assert_eq!(d.obstacles()[0].name, "pillar");
    let why = d
        .contact_blind()
        .expect("contacts are disabled in dm_control's reacher");
    assert!(why.contains("disables contacts"), "{why}");
}

#[test]
fn the_guarded_point_is_a_body_and_bad_names_list_what_exists() {
    let scn = scenario("gymnasium-reacher.toml");
    let shared = elsewhere(|| load_model(&scn)).expect("model");
    // At q = 0 the fingertip body is 0.1 + 0.11 m out along x, 0.01 m up.
    let mut x = vec![0.0; 8];
    x[..2].copy_from_slice(&[0.0, 0.0]);
    let p = guarded_point_at(&scn, &shared, &x).expect("point");
    assert!((p[0] - 0.21).abs() < 1e-12 && p[1].abs() < 1e-12, "{p:?}");
    let model = MjcfModel::from_path(stock("gymnasium/reacher.xml")).expect("model");
    let err = drcbf_sim::SiteDisc::on_point(
        &model,
        "post",
        drcbf_sim::mjcf::PointKind::Body,
        "fingertp",
        [0.0, 0.0],
        0.1,
    )
    .expect_err("no such body");
    let text = err.to_string();
    assert!(
        text.contains("no body `fingertp` (its bodies: world, body0, body1, fingertip, target)"),
        "{text}"
    );
}

fn run(scn: &Scenario, kind: drcbf_core::filter::FilterKind) -> drcbf_sim::episode::EpisodeSummary {
    use drcbf_sim::episode::{run_episode, NoObserver};
    let shared = elsewhere(|| load_model(scn)).expect("model");
    run_episode(scn, kind, kind.as_str(), &shared, &mut NoObserver).expect("episode")
}

/// The stock models in the closed loop, unmodified: the unfiltered robot hits the
/// placed obstacle (seen by MuJoCo's contacts in Gymnasium's reacher, by distance in
/// dm_control's point mass, whose contacts are off); the high-order DR-CBF reaches the
/// goal with no collision and no step above 1 − α on seeds 1–5.
#[test]
fn stock_models_run_unmodified_and_the_dr_filter_keeps_them_clear() {
    use drcbf_core::filter::FilterKind;
    use drcbf_sim::episode::Outcome;
    for (file, by_distance) in [
        ("gymnasium-reacher.toml", false),
        ("dm-control-point-mass.toml", true),
    ] {
        let scn = scenario(file);
        let none = run(&scn, FilterKind::None);
        assert_eq!(none.outcome, Outcome::Collision, "{file}: {none:?}");
        assert_eq!(none.collisions_by_distance.is_some(), by_distance, "{file}");
        for seed in 1..=5 {
            let mut scn = scn.clone();
            scn.seed = seed;
            let dr = run(&scn, FilterKind::HoDrCbfExact);
            assert_eq!(dr.outcome, Outcome::Goal, "{file} seed {seed}: {dr:?}");
            assert_eq!(dr.collision_steps, 0, "{file} seed {seed}");
            assert_eq!(dr.steps_violating, 0, "{file} seed {seed}");
        }
    }
}

/// A state of the wrong length is refused before anything runs, with the layout
/// spelled out by joint name.
#[test]
fn a_wrong_state_length_names_the_joints() {
    use drcbf_core::filter::FilterKind;
    use drcbf_sim::episode::{run_episode, NoObserver};
    let mut scn = scenario("gymnasium-reacher.toml");
    scn.initial_state = vec![0.0; 4];
    let shared = elsewhere(|| load_model(&scn)).expect("model");
    let e = run_episode(&scn, FilterKind::Cbf, "cbf", &shared, &mut NoObserver)
        .expect_err("a 4-entry state for an 8-entry model")
        .to_string();
    assert!(
        e.contains("initial_state has 4 entries")
            && e.contains("has 8: qpos of the joints joint0, joint1, target_x, target_y (4 entries), then qvel (4)"),
        "{e}"
    );
}

/// What dm_control's reacher shows, pinned: at the model's own 20 ms step neither
/// filter keeps the finger out of the pillar (the wrist's velocity time constant,
/// about 0.03 s, is shorter than the control period: the continuous-time condition
/// held for 20 ms is not the motion MuJoCo integrates); with the timestep and the
/// control period at 2 ms (a copy of the model, edited for this diagnosis only) both
/// keep it clear. If the filters learn to handle the long period, the first half
/// fails and the docs' finding must change with it.
#[test]
fn dm_controls_reacher_needs_a_control_period_short_against_its_wrist() {
    use drcbf_core::filter::FilterKind;
    use drcbf_sim::episode::Outcome;
    let scn = scenario("dm-control-reacher.toml");
    for kind in [FilterKind::Cbf, FilterKind::HoDrCbfExact] {
        let s = run(&scn, kind);
        assert_eq!(s.outcome, Outcome::Collision, "{kind:?} at 20 ms: {s:?}");
    }
    let dir = drcbf_testkit::scratch!("dm-reacher-2ms");
    std::fs::create_dir_all(dir.join("common")).expect("scratch");
    for f in ["skybox.xml", "visual.xml", "materials.xml"] {
        std::fs::copy(
            stock("dm_control/common").join(f),
            dir.join("common").join(f),
        )
        .expect("copy");
    }
    let xml = std::fs::read_to_string(stock("dm_control/reacher.xml")).expect("reacher");
    let fast = xml.replace("timestep=\"0.02\"", "timestep=\"0.002\"");
    assert_ne!(fast, xml);
    std::fs::write(dir.join("reacher.xml"), fast).expect("write");
    let mut fast_scn = scn.clone();
    fast_scn.model = dir.join("reacher.xml").display().to_string();
    fast_scn.control_dt_secs = 0.002;
    for kind in [FilterKind::Cbf, FilterKind::HoDrCbfExact] {
        let s = run(&fast_scn, kind);
        assert_eq!(s.collision_steps, 0, "{kind:?} at 2 ms: {s:?}");
        assert_eq!(s.steps_violating, 0, "{kind:?} at 2 ms: {s:?}");
    }
}

/// A device as the model (`--set model=/dev/zero`) is refused naming it before MuJoCo
/// would read it whole (it grew without bound).
#[test]
fn a_device_as_the_model_is_refused_naming_it() {
    let mut scn = scenario("gymnasium-reacher.toml");
    scn.model = "/dev/zero".to_string();
    let e = load_model(&scn).expect_err("a device").to_string();
    assert!(
        e.contains("/dev/zero") && e.contains("not a regular file"),
        "{e}"
    );
}
