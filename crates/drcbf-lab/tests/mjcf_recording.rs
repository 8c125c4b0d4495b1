//! An MJCF robot with a mesh geom, run in MuJoCo and recorded to .rrd: the mesh
//! is drawn as MuJoCo's own triangles, posed each step where MuJoCo puts them,
//! and every step carries the guarded point, which is the site's position.

use drcbf_core::filter::FilterKind;
use drcbf_core::scenario::Scenario;
use drcbf_lab::recording;
use drcbf_record::paths;
use drcbf_record::readback::{read_rrd_file, Contents, VectorRow};
use drcbf_record::RecordSink;
use drcbf_sim::episode::{load_model, run_episode, Observer, StepView};

/// The mesh, off its own origin on purpose (MuJoCo re-centres it when it
/// compiles the model): a wedge of five vertices and six faces.
const VERTICES: [[f64; 3]; 5] = [
    [0.10, 0.00, 0.00],
    [0.30, 0.00, 0.00],
    [0.10, 0.20, 0.00],
    [0.10, 0.00, 0.15],
    [0.30, 0.00, 0.15],
];
const FACES: [[u32; 3]; 6] = [
    [0, 2, 1],
    [0, 3, 2],
    [0, 1, 4],
    [0, 4, 3],
    [1, 2, 4],
    [2, 3, 4],
];
/// Where the geom sits in its body: offset and a turn about z.
const GEOM_POS: [f64; 3] = [0.05, 0.0, 0.02];
const GEOM_YAW: f64 = 0.5;

/// `models/point_mass.xml` with the mesh geom `hull` on its body.
fn model_xml() -> String {
    let flat = |rows: &[[f64; 3]]| {
        rows.iter()
            .flat_map(|r| r.iter().map(|v| v.to_string()))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let faces: Vec<String> = FACES.iter().flatten().map(|i| i.to_string()).collect();
    format!(
        r#"<mujoco model="point_mass_hull">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>
  <default>
    <default class="obstacle">
      <geom type="cylinder" size="0.5 0.25" contype="2" conaffinity="1" condim="3" rgba="0.85 0.25 0.2 0.6"/>
    </default>
  </default>
  <asset>
    <mesh name="wedge" vertex="{}" face="{}"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1" contype="0" conaffinity="0"/>
    <body name="mass" pos="0 0 0.1">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <geom name="ball" type="sphere" size="0.1" contype="1" conaffinity="1"/>
      <geom name="hull" type="mesh" mesh="wedge" pos="{} {} {}" euler="0 0 {GEOM_YAW}" contype="0" conaffinity="0"/>
      <site name="centre" size="0.1"/>
    </body>
    <frame name="obstacle_plane" pos="0 0 0.25">
      <geom name="obstacle_0" class="obstacle" pos="1.5 0 0" size="0.4"/>
    </frame>
  </worldbody>
  <actuator>
    <motor name="fx" joint="x" gear="1" ctrlrange="-2 2"/>
    <motor name="fy" joint="y" gear="1" ctrlrange="-2 2"/>
  </actuator>
</mujoco>
"#,
        flat(&VERTICES),
        faces.join(" "),
        GEOM_POS[0],
        GEOM_POS[1],
        GEOM_POS[2],
    )
}

/// Each step's state and guarded point, and where the plant's own data puts
/// the site (the body's origin) when the step is drawn.
struct Steps {
    site: usize,
    seen: Vec<(Vec<f64>, [f64; 3], [f64; 3])>,
}

impl Observer for Steps {
    fn on_step(&mut self, v: &StepView<'_>) {
        let drawn_at = v.plant.data().site_xpos()[self.site];
        self.seen
            .push((v.state.to_vec(), v.guarded_point, drawn_at));
    }
}

/// Both observers in turn.
struct Both<'a>(&'a mut dyn Observer, &'a mut dyn Observer);

impl Observer for Both<'_> {
    fn on_start(&mut self, c: &str, p: &drcbf_sim::Plant) {
        self.0.on_start(c, p);
        self.1.on_start(c, p);
    }
    fn on_step(&mut self, v: &StepView<'_>) {
        self.0.on_step(v);
        self.1.on_step(v);
    }
    fn on_end(&mut self, c: &str, s: &drcbf_sim::episode::EpisodeSummary) {
        self.0.on_end(c, s);
        self.1.on_end(c, s);
    }
}

fn rows<'a>(c: &'a Contents, entity: &str, component: &str) -> &'a [VectorRow] {
    c.vectors
        .get(&(entity.to_owned(), component.to_owned()))
        .map_or(&[], Vec::as_slice)
}

/// `m · v + t`, `m` column-major 3×3 as Rerun stores it.
fn apply(m: &[f64], t: &[f64], v: &[f64]) -> [f64; 3] {
    [0, 1, 2].map(|r| t[r] + m[r] * v[0] + m[3 + r] * v[1] + m[6 + r] * v[2])
}

#[test]
fn a_mesh_geom_is_drawn_as_mujocos_triangles_and_steps_carry_the_site() {
    let dir = drcbf_testkit::scratch!("mjcf-recording");
    let model = dir.join("point_mass_hull.xml");
    std::fs::write(&model, model_xml()).unwrap();
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../drcbf-core/scenarios/point-mass.toml");
    let set = [
        format!("model={:?}", model.display().to_string()),
        "duration_secs=0.3".to_owned(),
    ];
    let scn = Scenario::from_file(&file, &set).unwrap();
    let shared = load_model(&scn).unwrap();
    let out = dir.join("hull.rrd");
    let mut rec = recording::open(&scn, &shared, RecordSink::Save(out.clone())).unwrap();
    let site = shared.site_id("centre").unwrap();
    let mut steps = Steps {
        site,
        seen: Vec::new(),
    };
    let label = FilterKind::Cbf.as_str();
    run_episode(
        &scn,
        FilterKind::Cbf,
        label,
        &shared,
        &mut Both(&mut rec, &mut steps),
    )
    .unwrap();
    rec.finish().unwrap();
    let steps = steps.seen;
    assert_eq!(steps.len(), 30, "0.3 s at 100 Hz");

    // The guarded point is MuJoCo's site position at the step's state.
    let mut plant = shared.spawn().unwrap();
    let mut moved = 0.0_f64;
    for (state, point, _) in &steps {
        plant.reset(state).unwrap();
        let want = plant.data().site_xpos()[site];
        for i in 0..3 {
            assert!((point[i] - want[i]).abs() < 1e-12, "{point:?} vs {want:?}");
        }
        moved = moved.max((point[0] - steps[0].1[0]).abs());
    }
    assert!(moved > 1e-4, "the robot moves: {moved}");

    let c = read_rrd_file(&out).unwrap();
    // The guarded point's series, one value a step.
    for (axis, i) in [("x", 0), ("y", 1), ("z", 2)] {
        let series = &c.scalars[&paths::guarded_point(label, axis).to_string()];
        let got: Vec<f64> = series.iter().map(|&(_, v)| v).collect();
        let want: Vec<f64> = steps.iter().map(|(_, p, _)| p[i]).collect();
        assert_eq!(got, want, "guarded point {axis}");
    }

    // The mesh: MuJoCo's own vertices and triangles, once.
    let hull = paths::robot_geom(label, "hull").to_string();
    let vertices = rows(&c, &hull, "Mesh3D:vertex_positions");
    let triangles = rows(&c, &hull, "Mesh3D:triangle_indices");
    assert_eq!(vertices.len(), 1, "one static mesh, not a box");
    assert_eq!(triangles.len(), 1);
    assert_eq!(vertices[0].step, None);
    let mesh = shared
        .geom_mesh(
            shared
                .geoms()
                .iter()
                .position(|g| g.name.as_deref() == Some("hull"))
                .unwrap(),
        )
        .unwrap();
    // MuJoCo moved the mesh to its own frame: drawing the MJCF's vertices with
    // the geom's pose would put them elsewhere.
    let shift = mesh
        .vertices
        .iter()
        .zip(&VERTICES)
        .map(|(a, b)| (0..3).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    assert!(shift > 0.05, "the mesh was re-centred: {shift}");
    assert_eq!(vertices[0].elements.len(), VERTICES.len());
    assert_eq!(triangles[0].elements.len(), FACES.len());
    for (got, want) in vertices[0].elements.iter().zip(&mesh.vertices) {
        for k in 0..3 {
            assert!((got[k] - want[k]).abs() < 1e-6, "{got:?} vs {want:?}");
        }
    }
    let drawn: Vec<Vec<f64>> = mesh
        .triangles
        .iter()
        .map(|t| t.iter().map(|&i| f64::from(i)).collect())
        .collect();
    assert_eq!(triangles[0].elements, drawn);

    // Posed each step: the drawn vertices are the MJCF's, placed by the geom's
    // offset in its body and by the body (which only slides: it sits at the
    // site), where the plant's data has them when the step is drawn.
    let translations = rows(&c, &hull, "Transform3D:translation");
    let mats = rows(&c, &hull, "Transform3D:mat3x3");
    assert_eq!(translations.len(), steps.len());
    assert_eq!(mats.len(), steps.len());
    let (s, co) = GEOM_YAW.sin_cos();
    for k in 0..steps.len() {
        let (t, m) = (&translations[k], &mats[k]);
        assert_eq!((t.step, m.step), (Some(k as i64), Some(k as i64)));
        let body = steps[k].2;
        // The vertices in the order MuJoCo keeps them, matched to the MJCF's.
        for (local, user) in vertices[0].elements.iter().zip(&VERTICES) {
            let got = apply(&m.elements[0], &t.elements[0], local);
            let in_body = [
                co * user[0] - s * user[1] + GEOM_POS[0],
                s * user[0] + co * user[1] + GEOM_POS[1],
                user[2] + GEOM_POS[2],
            ];
            let want = [0, 1, 2].map(|i| body[i] + in_body[i]);
            for i in 0..3 {
                assert!(
                    (got[i] - want[i]).abs() < 1e-5,
                    "step {k}: vertex {user:?} drawn at {got:?}, MuJoCo's at {want:?}"
                );
            }
        }
    }
}
