//! What the MJCF-derived model refuses, each refusal naming the element: actuators
//! not affine in their control, unlimited controls, force limits (when asked to) and
//! constraints (unless the options allow them); free and ball joints it accepts. The models it accepts
//! are checked against closed forms and MuJoCo in `mjcf_model/`.

use drcbf_core::dynamics::ControlAffine;
use drcbf_sim::mjcf::{ActuatorIssue, ForceLimits};
use drcbf_sim::{MjcfError, MjcfModel, MjcfOptions};

use drcbf_testkit::model_path;
#[path = "mjcf_common/mod.rs"]
mod mjcf_common;
use mjcf_common::point_mass_variant;

#[test]
fn the_diffdrive_derives_with_its_free_joint() {
    // A free joint (7 qpos, 6 qvel) and two wheel hinges: the state is (qpos, qvel).
    let model = MjcfModel::from_path_with(
        model_path("diffdrive.xml"),
        &MjcfOptions {
            force_limits: drcbf_sim::mjcf::ForceLimits::Ignore,
            ..MjcfOptions::default()
        },
    )
    .expect("free joint accepted");
    assert_eq!((model.qpos_dim(), model.dofs()), (9, 8));
    assert_eq!(model.state_dim(), 17);
    assert_eq!(model.joint_names()[0], "root");
}

fn refused(xml: &str, label: &str) -> MjcfError {
    let err = MjcfModel::from_xml(xml, label).expect_err(label);
    eprintln!("{label}: {err}");
    err
}

#[test]
fn free_and_ball_joints_are_accepted_with_their_quaternions() {
    let free = r#"<mujoco><worldbody><body><freejoint name="root"/>
        <geom type="sphere" size="0.1"/></body></worldbody>
        <actuator><motor joint="root" gear="1 0 0 0 0 0" ctrlrange="-1 1"/></actuator></mujoco>"#;
    let model = MjcfModel::from_xml(free, "free joint").expect("free joint");
    assert_eq!(
        (model.qpos_dim(), model.dofs(), model.state_dim()),
        (7, 6, 13)
    );
    let ball = r#"<mujoco><worldbody><body><joint name="hip" type="ball"/>
        <geom type="sphere" size="0.1" pos="0 0 -0.3"/></body></worldbody>
        <actuator><motor joint="hip" gear="1 0 0" ctrlrange="-1 1"/></actuator></mujoco>"#;
    let model = MjcfModel::from_xml(ball, "ball joint").expect("ball joint");
    assert_eq!(
        (model.qpos_dim(), model.dofs(), model.state_dim()),
        (4, 3, 7)
    );
    assert_eq!(model.free_joint(), None);
    // The quaternion rate at rest orientation: q̇ = ½ (1, 0, 0, 0) ⊗ (0, ω) = ½ (0, ω).
    let x = nalgebra::DVector::from_column_slice(&[1.0, 0.0, 0.0, 0.0, 0.2, -0.4, 0.6]);
    let f = model.f(&x);
    assert_eq!(&f.as_slice()[..4], &[0.0, 0.1, -0.2, 0.3]);
}

#[test]
fn actuators_with_activation_dynamics_are_refused_by_name() {
    let motors = r#"<motor joint="y" ctrlrange="-1 1"/>"#;
    let cases = [
        (
            r#"<general name="lagged" joint="x" dyntype="filter" dynprm="0.1" ctrlrange="-1 1"/>"#,
            "lagged",
            ActuatorIssue::Dynamics("filter"),
        ),
        (
            r#"<general name="summed" joint="x" dyntype="integrator" actrange="-1 1" ctrlrange="-1 1"/>"#,
            "summed",
            ActuatorIssue::Dynamics("integrator"),
        ),
        (
            r#"<intvelocity name="intv" joint="x" kp="10" actrange="-1 1" ctrlrange="-1 1"/>"#,
            "intv",
            ActuatorIssue::Dynamics("integrator"),
        ),
        (
            r#"<cylinder name="piston" joint="x" ctrlrange="0 1"/>"#,
            "piston",
            ActuatorIssue::Dynamics("filter"),
        ),
    ];
    for (actuator, name, issue) in cases {
        let xml = point_mass_variant("", &format!("{actuator}{motors}"));
        let err = refused(&xml, name);
        match &err {
            MjcfError::UnsupportedActuator {
                actuator, issue: i, ..
            } => assert_eq!((actuator.as_str(), i), (name, &issue)),
            other => panic!("{name}: expected UnsupportedActuator, got {other:?}"),
        }
        assert!(err.to_string().contains(&format!("`{name}`")));
    }
}

#[test]
fn unlimited_controls_constraints_and_limits_are_refused_unless_allowed() {
    let unlimited = point_mass_variant(
        "",
        r#"<motor name="free_ux" joint="x"/><motor joint="y" ctrlrange="-1 1"/>"#,
    );
    let err = refused(&unlimited, "unlimited control");
    assert!(matches!(&err, MjcfError::UnlimitedControl { actuator, .. } if actuator == "free_ux"));
    let allowed = MjcfModel::from_xml_with(
        &unlimited,
        "unlimited control, bound 50",
        &MjcfOptions {
            unlimited_ctrl: Some(50.0),
            ..MjcfOptions::default()
        },
    )
    .expect("bounded by the option");
    let (lo, hi) = allowed.input_bounds();
    assert_eq!((lo[0], hi[0], lo[1], hi[1]), (-50.0, 50.0, -1.0, 1.0));
    let bad_bound = MjcfModel::from_xml_with(
        &unlimited,
        "bad bound",
        &MjcfOptions {
            unlimited_ctrl: Some(f64::INFINITY),
            ..MjcfOptions::default()
        },
    );
    assert!(matches!(bad_bound, Err(MjcfError::InvalidParameter { .. })));

    let friction = point_mass_variant(
        r#"frictionloss="0.1""#,
        r#"<motor joint="x" ctrlrange="-1 1"/><motor joint="y" ctrlrange="-1 1"/>"#,
    );
    let err = refused(&friction, "friction loss");
    assert!(matches!(&err, MjcfError::Constraint { element: "joint", name, .. } if name == "x"));
    let ignored = MjcfModel::from_xml_with(
        &friction,
        "friction loss ignored",
        &MjcfOptions {
            ignore_constraints: true,
            ..MjcfOptions::default()
        },
    );
    assert!(ignored.is_ok());

    let equality = r#"<mujoco><worldbody><body><joint name="a" type="hinge"/><geom type="sphere" size="0.1"/>
        <body pos="0 0 1"><joint name="b" type="hinge"/><geom type="sphere" size="0.1"/></body></body></worldbody>
        <equality><joint name="coupled" joint1="a" joint2="b"/></equality>
        <actuator><motor joint="a" ctrlrange="-1 1"/></actuator></mujoco>"#;
    let err = refused(equality, "equality");
    assert!(
        matches!(&err, MjcfError::Constraint { element: "equality", name, .. } if name == "coupled")
    );

    let joint_limit = point_mass_variant(
        r#"actuatorfrcrange="-0.5 0.5""#,
        r#"<motor joint="x" ctrlrange="-1 1"/><motor joint="y" ctrlrange="-1 1"/>"#,
    );
    // Exact input bounds by default (`mjcf_force_limits.rs`); refused when asked.
    let err = MjcfModel::from_xml_with(
        &joint_limit,
        "joint actuator force range",
        &MjcfOptions {
            force_limits: ForceLimits::Refuse,
            ..MjcfOptions::default()
        },
    )
    .expect_err("refused when asked");
    eprintln!("joint actuator force range, refused: {err}");
    assert!(matches!(&err, MjcfError::ForceLimited { element: "joint", name, .. } if name == "x"));
    assert!(MjcfModel::from_xml(&joint_limit, "joint actuator force range").is_ok());

    let no_actuators = point_mass_variant("", "");
    assert!(matches!(
        refused(&no_actuators, "no actuators"),
        MjcfError::Empty {
            what: "actuators",
            ..
        }
    ));
    assert!(matches!(
        refused(
            "<mujoco><worldbody><geom size=\"1\"/></worldbody></mujoco>",
            "no dofs"
        ),
        MjcfError::Empty {
            what: "degrees of freedom",
            ..
        }
    ));
    assert!(matches!(
        refused("<mujoco><bogus/></mujoco>", "malformed"),
        MjcfError::Load { .. }
    ));
}
