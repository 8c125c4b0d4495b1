//! A real MuJoCo run recorded to .rrd and read back with Rerun's decoder.

use drcbf_core::filter::FilterKind;
use drcbf_core::scenario::Scenario;
use drcbf_lab::recording;
use drcbf_record::blueprint::view_names;
use drcbf_record::readback::{read_rrd_file, Contents};
use drcbf_record::{controller_colour, paths, RecordSink};
use drcbf_sim::episode::{load_model, run_episode};

/// `0xRRGGBBAA` of an opaque RGB colour, as Rerun stores it.
fn rgba(rgb: [u8; 3]) -> u32 {
    u32::from_be_bytes([rgb[0], rgb[1], rgb[2], 255])
}

/// The recording has a blueprint for its own application, activated, with
/// the scene, the per-quantity views overlaying both controllers, the legend
/// and the events; each controller has its own colour and named series.
fn assert_blueprint_colours_and_names(c: &Contents, controllers: &[&str]) {
    let bp = c
        .blueprint
        .as_ref()
        .expect("the recording carries a blueprint");
    assert_eq!(bp.application_id, "drcbf-dubins");
    assert_eq!(bp.activation, Some((true, true)), "activated and default");
    let names = bp.values("ViewBlueprint:display_name");
    for want in [
        view_names::SCENE,
        view_names::H,
        view_names::RISK,
        view_names::PREMISE_W1,
        view_names::SOLVE_TIMES,
        view_names::LEGEND,
        view_names::EVENTS,
        view_names::input("vx").as_str(),
        view_names::input("omega").as_str(),
    ] {
        assert!(names.contains(&want), "no view {want:?} in {names:?}");
    }
    let classes = bp.values("ViewBlueprint:class_identifier");
    for class in ["3D", "TimeSeries", "TextDocument", "TextLog"] {
        assert!(classes.contains(&class), "no {class} view in {classes:?}");
    }
    let h = bp.view_contents(view_names::H).expect("h view");
    let u = bp.view_contents(&view_names::input("vx")).expect("u view");
    for c_name in controllers {
        let want = format!("+ {}", paths::h(c_name, "obstacle_0"));
        assert!(h.contains(&want.as_str()), "{want} not in {h:?}");
        let want = format!("+ {}", paths::u_nom(c_name, 0));
        assert!(u.contains(&want.as_str()), "{want} not in {u:?}");
    }
    let zero = format!("+ {}", paths::limit(paths::LIMIT_ZERO));
    assert!(h.contains(&zero.as_str()), "{h:?}");
    assert!(
        bp.entities.iter().any(|e| e.ends_with("/EyeControls3D")),
        "the scene view has a camera: {:?}",
        bp.entities
    );

    let text = |entity: String, component: &str| {
        c.static_text
            .get(&(entity.clone(), component.to_owned()))
            .unwrap_or_else(|| panic!("no {component} at {entity}"))
            .clone()
    };
    let colour = |entity: String, component: &str| {
        c.colors
            .get(&(entity.clone(), component.to_owned()))
            .unwrap_or_else(|| panic!("no {component} at {entity}"))
            .clone()
    };
    let legend = text(paths::legend().to_string(), "TextDocument:text").join("");
    let mut seen = Vec::new();
    for (i, c_name) in controllers.iter().enumerate() {
        let (name, rgb) = controller_colour(i);
        seen.push(rgb);
        assert!(
            legend.contains(&format!("| {name} | `{c_name}` |")),
            "legend row of {c_name}: {legend}"
        );
        assert_eq!(
            text(
                paths::h(c_name, "obstacle_0").to_string(),
                "SeriesLines:names"
            ),
            vec![format!("{c_name} · h obstacle_0")]
        );
        let one = |e: String, comp: &str| {
            assert_eq!(colour(e.clone(), comp), [rgba(rgb)].into(), "{e} {comp}");
        };
        one(
            paths::h(c_name, "obstacle_0").to_string(),
            "SeriesLines:colors",
        );
        one(paths::u(c_name, 1).to_string(), "SeriesLines:colors");
        one(paths::trajectory(c_name).to_string(), "LineStrips3D:colors");
        one(
            paths::robot_geom(c_name, "chassis").to_string(),
            "Cylinders3D:colors",
        );
        one(paths::events(c_name).to_string(), "TextLog:color");
        assert_eq!(
            text(
                paths::robot_geom(c_name, "chassis").to_string(),
                "Cylinders3D:labels"
            ),
            vec![(*c_name).to_owned()]
        );
    }
    seen.dedup();
    assert_eq!(seen.len(), controllers.len(), "one colour each");
    let zero = paths::limit(paths::LIMIT_ZERO);
    let r = c.rows.get(&zero.to_string()).copied().unwrap_or_default();
    assert!(
        r.temporal_rows >= 2,
        "{zero}: a line needs two points, has {r:?}"
    );
    // `dubins` measures `worst`, which reads no ε: no ε line (it was drawn at 0
    // under a legend saying ε = 0.01), and the legend says so.
    let eps = paths::limit(paths::LIMIT_EPSILON);
    let r = c.rows.get(&eps.to_string()).copied().unwrap_or_default();
    assert_eq!(r.temporal_rows, 0, "{eps}: {r:?}");
    let legend = text(paths::legend().to_string(), "TextDocument:text");
    assert!(
        legend.iter().any(|t| t.contains("ε unused by `worst`")),
        "{legend:?}"
    );
}

#[test]
fn dubins_recording_holds_the_documented_entities() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("run-recording");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("dubins.rrd");
    let scn = Scenario::builtin("dubins", &["duration_secs=2.0".into()]).unwrap();
    let shared = load_model(&scn).unwrap();
    let mut rec = recording::open(&scn, &shared, RecordSink::Save(path.clone())).unwrap();
    let mut steps = Vec::new();
    for kind in [FilterKind::Cbf, FilterKind::DrCbf] {
        let s = run_episode(&scn, kind, kind.as_str(), &shared, &mut rec).unwrap();
        steps.push((kind.as_str(), s.steps));
    }
    assert!(!path.exists(), "the final file appears only at finish()");
    rec.finish().unwrap();
    let c = read_rrd_file(&path).unwrap();
    let rows = |p: &str| {
        c.rows.get(p).copied().unwrap_or_else(|| {
            panic!(
                "missing entity {p}; have {:?}",
                c.rows.keys().collect::<Vec<_>>()
            )
        })
    };
    assert_eq!(rows("/world/obstacles/obstacle_0").static_rows, 1);
    assert_eq!(rows("/world/obstacles/obstacle_0/band").static_rows, 1);
    assert_eq!(rows("/world/goal").static_rows, 1);
    // The goal's tip and each obstacle's name are points of their own (the label
    // used to sit on the red obstacle in red, the goal under the robots).
    assert_eq!(rows("/world/goal/label").static_rows, 1);
    // The scalar series read back with their times: one value a step, in order.
    let h = &c.scalars["/plots/dr-cbf/h/obstacle_0"];
    assert_eq!(h.len(), 200);
    assert!(h.windows(2).all(|w| w[0].0 < w[1].0), "times increase");
    assert!((h[1].0 - h[0].0 - 0.01).abs() < 1e-9, "{:?}", &h[..2]);
    assert!(
        h.iter().all(|(_, v)| v.is_finite() && *v < 0.0),
        "h ≤ 0 held"
    );
    assert_eq!(rows("/world/obstacles/obstacle_0/label").static_rows, 1);
    assert_eq!(rows("/world/floor").static_rows, 1);
    for (c_name, n) in steps {
        assert_eq!(n, 200, "2 s at 100 Hz");
        for p in [
            format!("/plots/{c_name}/h/obstacle_0"),
            format!("/plots/{c_name}/risk/obstacle_0"),
            format!("/plots/{c_name}/slack/obstacle_0"),
            format!("/plots/{c_name}/u/0"),
            format!("/plots/{c_name}/u_nom/2"),
            format!("/plots/{c_name}/delta"),
            format!("/plots/{c_name}/qp_status"),
            format!("/plots/{c_name}/solve_time_us/qp"),
            format!("/world/{c_name}/robot/chassis"),
        ] {
            assert_eq!(rows(&p).temporal_rows, n, "{p}");
        }
        assert_eq!(
            rows(&format!("/world/{c_name}/trajectory")).temporal_rows,
            n
        );
        assert!(
            rows(&format!("/events/{c_name}")).temporal_rows >= 1,
            "episode-end event"
        );
    }
    assert_blueprint_colours_and_names(&c, &["cbf", "dr-cbf"]);
}

/// The stuck detector's event reaches the recording: a hovering quadcopter (reference
/// at rest) logs one "stuck" warning, one stuck time after the stall began, and none
/// of "moving again" since it never recovers.
#[test]
fn a_stuck_event_is_logged_and_read_back() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("run-recording-stuck");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("stuck.rrd");
    let set: Vec<String> = [
        "reference.omega=0",
        "duration_secs=2",
        "initial_state=[1.5, 2.0, 0.0, 0.0, 0.0, 0.0]",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let scn = Scenario::builtin("quadcopter-path", &set).unwrap();
    let shared = load_model(&scn).unwrap();
    let mut rec = recording::open(&scn, &shared, RecordSink::Save(path.clone())).unwrap();
    let s = run_episode(&scn, FilterKind::None, "none", &shared, &mut rec).unwrap();
    rec.finish().unwrap();
    assert_eq!(s.path.as_ref().unwrap().stuck_events.len(), 1);
    let c = read_rrd_file(&path).unwrap();
    let events = c.event_text.get("/events/none").expect("event log");
    let stuck: Vec<&String> = events.iter().filter(|e| e.contains("stuck")).collect();
    assert_eq!(stuck.len(), 1, "{events:?}");
    assert!(
        stuck[0].starts_with("t = 1.0") && stuck[0].contains("since t = 0.00 s"),
        "{}",
        stuck[0]
    );
    assert!(
        !events.iter().any(|e| e.contains("moving again")),
        "{events:?}"
    );
}

#[test]
fn several_obstacles_get_a_view_each_with_every_controller() {
    // quadcopter-path's four obstacles drew eight unlabelled lines in one h panel.
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("run-recording-obstacles");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("qp.rrd");
    let scn = Scenario::builtin("quadcopter-path", &["duration_secs=0.3".into()]).unwrap();
    let shared = load_model(&scn).unwrap();
    let mut rec = recording::open(&scn, &shared, RecordSink::Save(path.clone())).unwrap();
    let kinds = [FilterKind::Cbf, FilterKind::HoDrCbfExact];
    for kind in kinds {
        run_episode(&scn, kind, kind.as_str(), &shared, &mut rec).unwrap();
    }
    rec.finish().unwrap();
    let c = read_rrd_file(&path).unwrap();
    let bp = c.blueprint.as_ref().expect("blueprint");
    let names: Vec<String> = scn.obstacles.iter().map(|o| o.name().to_owned()).collect();
    assert!(names.len() > 1, "{names:?}");
    for o in &names {
        for (view, path) in [
            (view_names::h_of(o), paths::h as fn(&str, &str) -> _),
            (view_names::risk_of(o), paths::risk as fn(&str, &str) -> _),
        ] {
            let contents = bp
                .view_contents(&view)
                .unwrap_or_else(|| panic!("no view {view:?}"));
            for k in kinds {
                let want = format!("+ {}", path(k.as_str(), o));
                assert!(
                    contents.contains(&want.as_str()),
                    "{want} not in {view}: {contents:?}"
                );
            }
            // Only this obstacle's lines (and the 0 line).
            assert_eq!(contents.len(), kinds.len() + 1, "{view}: {contents:?}");
        }
    }
}
