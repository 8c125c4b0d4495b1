//! Records a synthetic episode (two controllers, two obstacles, 50 steps) and
//! reads it back with Rerun's own decoder, checking the documented layout.

use std::collections::BTreeMap;
use std::path::Path;

/// A fresh folder under Cargo's per-test scratch space (kept after the run, so
/// `rerun rrd verify` can be pointed at the files).
fn scratch(name: &str) -> std::path::PathBuf {
    drcbf_testkit::scratch!(&format!("record-{name}"))
}

use drcbf_record::readback::{self, Contents, Rows};
use drcbf_record::{
    paths, EventLevel, GeomShape, GeomVisual, Goal, NoiseBand, ObstacleStep, PlacedGeom, Pose,
    RecordConfig, RecordError, RecordSink, Recorder, Scene, StepRecord,
};

const STEPS: i64 = 50;
const CONTROLLERS: [&str; 2] = ["cbf", "dr-cbf"];
const OBSTACLES: [&str; 2] = ["o1", "o2"];
/// Step at which dr-cbf falls back, to log one extra event.
const FALLBACK_STEP: i64 = 20;

fn scene() -> Scene {
    let obstacle = |name: &str, shape, x| PlacedGeom {
        visual: GeomVisual {
            name: name.to_owned(),
            shape,
            rgba: [0.8, 0.2, 0.2, 1.0],
        },
        pose: Pose::from_position([x, 1.0, 0.25]),
    };
    Scene {
        floor: Some(PlacedGeom {
            visual: GeomVisual {
                name: "floor".to_owned(),
                shape: GeomShape::Plane {
                    half_extents: [5.0, 5.0],
                },
                rgba: [0.5, 0.5, 0.5, 1.0],
            },
            pose: Pose::from_position([0.0; 3]),
        }),
        obstacles: vec![
            obstacle(
                OBSTACLES[0],
                GeomShape::Cylinder {
                    radius: 0.3,
                    half_length: 0.25,
                },
                1.0,
            ),
            obstacle(OBSTACLES[1], GeomShape::Sphere { radius: 0.2 }, 2.0),
        ],
        bands: OBSTACLES
            .iter()
            .zip([1.0, 2.0])
            .map(|(name, x)| NoiseBand {
                obstacle: (*name).to_owned(),
                center: [x, 1.0, 0.01],
                inner_radius_m: 0.2,
                outer_radius_m: 0.45,
                rgba: [1.0, 0.6, 0.0, 0.4],
                normal: [0.0, 0.0, 1.0],
            })
            .collect(),
        goal: Some(Goal {
            position: [3.0, 2.0, 0.0],
            radius_m: 0.1,
        }),
        reference: vec![[0.0, 0.0, 0.0], [3.0, 2.0, 0.0]],
        walls: Vec::new(),
    }
}

fn robot_geoms() -> Vec<GeomVisual> {
    vec![
        GeomVisual {
            name: "chassis".to_owned(),
            shape: GeomShape::Box {
                half_extents: [0.15, 0.1, 0.05],
            },
            rgba: [0.1, 0.4, 0.9, 1.0],
        },
        GeomVisual {
            name: "bumper".to_owned(),
            shape: GeomShape::Capsule {
                radius: 0.03,
                half_length: 0.1,
            },
            rgba: [0.9, 0.9, 0.9, 1.0],
        },
        GeomVisual {
            name: "hull".to_owned(),
            shape: GeomShape::Mesh {
                vertices: HULL_VERTICES.to_vec(),
                triangles: HULL_TRIANGLES.to_vec(),
            },
            rgba: [0.9, 0.9, 0.9, 1.0],
        },
    ]
}

/// A tetrahedron, the robot's third geom (a mesh).
const HULL_VERTICES: [[f64; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [0.2, 0.0, 0.0],
    [0.0, 0.1, 0.0],
    [0.0, 0.0, 0.05],
];
const HULL_TRIANGLES: [[u32; 3]; 4] = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];

/// The guarded point of step `k` of the controller drawn at `offset`.
fn guarded_point(k: i64, offset: f64) -> [f64; 3] {
    [0.02 * k as f64 + offset, 1.0, 0.25]
}

fn step_record(k: i64, offset: f64) -> StepRecord {
    let t = 0.02 * k as f64;
    let (s, c) = (0.1 * t).sin_cos();
    let pose = Pose {
        pos: [t + offset, 0.5 * t, 0.05],
        mat: [c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0],
    };
    StepRecord {
        step: k,
        time_secs: t,
        obstacles: OBSTACLES
            .iter()
            .enumerate()
            .map(|(i, name)| ObstacleStep {
                name: (*name).to_owned(),
                h: -1.0 + 0.01 * k as f64 + i as f64 * 0.1,
                risk: Some(-0.8 + 0.01 * k as f64),
                row_value: Some(-0.7 + 0.01 * k as f64),
                w1_to_samples: Some(0.01),
                premise_held: Some(k % 2 == 0),
                var: Some(-0.9 + 0.01 * k as f64),
                slack: -0.05,
                // Obstacle 0's row binds from step 10, is relaxed from 30, and
                // lets go at 40.
                active: i == 0 && (10..40).contains(&k),
                relaxation: if i == 0 && (30..40).contains(&k) {
                    0.01
                } else {
                    0.0
                },
            })
            .collect(),
        u_nom: vec![1.0, 0.1 * t],
        u: vec![0.9, 0.1 * t],
        delta: Some(0.0),
        qp_status_code: i64::from(k >= 30),
        qp_status: if k >= 30 { "relaxed" } else { "optimal" }.to_owned(),
        risk_solve_time_us: Some(12.0),
        qp_solve_time_us: 15.0,
        robot_geom_poses: vec![pose, pose, pose],
        robot_position: pose.pos,
        guarded_point: Some(guarded_point(k, offset)),
    }
}

/// Logs the synthetic episode; returns how many events each controller got.
fn record_episode(rec: &Recorder) -> Result<BTreeMap<String, usize>, RecordError> {
    rec.log_scene_static(&scene())?;
    let mut events = BTreeMap::new();
    for (j, controller) in CONTROLLERS.iter().enumerate() {
        rec.log_robot_geoms_static(controller, &robot_geoms())?;
        // Two QP status changes are logged by log_step itself: none → optimal,
        // optimal → relaxed.
        let mut n = 2;
        for k in 0..STEPS {
            rec.log_step(controller, &step_record(k, j as f64))?;
            if *controller == "dr-cbf" && k == FALLBACK_STEP {
                rec.log_event(controller, EventLevel::Warn, "fallback: QP infeasible")?;
                n += 1;
            }
        }
        rec.log_event(controller, EventLevel::Info, "episode end: time limit")?;
        events.insert((*controller).to_owned(), n + 1);
    }
    Ok(events)
}

fn read_rrd(bytes: &[u8]) -> Contents {
    readback::read_rrd(bytes).expect("decode rrd")
}

/// The layout the module documents, with the row counts this episode must give.
fn expected_rows(events: &BTreeMap<String, usize>) -> BTreeMap<String, Rows> {
    let st = Rows {
        static_rows: 1,
        temporal_rows: 0,
    };
    let per_step = |n| Rows {
        static_rows: 1,
        temporal_rows: n,
    };
    let steps = STEPS as usize;
    let mut e = BTreeMap::new();
    for p in [
        paths::world(),
        paths::floor(),
        paths::goal(),
        paths::goal_label(),
        paths::reference(),
    ] {
        e.insert(p.to_string(), st);
    }
    for o in OBSTACLES {
        e.insert(paths::obstacle(o).to_string(), st);
        e.insert(paths::obstacle_band(o).to_string(), st);
        e.insert(paths::obstacle_label(o).to_string(), st);
    }
    for c in CONTROLLERS {
        for g in ["chassis", "bumper", "hull"] {
            e.insert(paths::robot_geom(c, g).to_string(), per_step(steps));
        }
        e.insert(
            paths::trajectory(c).to_string(),
            Rows {
                static_rows: 0,
                temporal_rows: steps,
            },
        );
        for o in OBSTACLES {
            for p in [
                paths::h(c, o),
                paths::risk(c, o),
                paths::row_value(c, o),
                paths::premise_w1(c, o),
                paths::premise_held(c, o),
                paths::var(c, o),
                paths::slack(c, o),
                paths::row_state(c, o),
            ] {
                e.insert(p.to_string(), per_step(steps));
            }
        }
        // o1's row: marked active at step 10, relaxed at 30, cleared at 40; o2's
        // never binds and gets no mark.
        e.insert(
            paths::row_mark(c, OBSTACLES[0]).to_string(),
            Rows {
                static_rows: 0,
                temporal_rows: 3,
            },
        );
        for i in 0..2 {
            e.insert(paths::u_nom(c, i).to_string(), per_step(steps));
            e.insert(paths::u(c, i).to_string(), per_step(steps));
        }
        for p in [
            paths::delta(c),
            paths::qp_status(c),
            paths::solve_time_us_risk(c),
            paths::solve_time_us_qp(c),
            paths::guarded_point(c, "x"),
            paths::guarded_point(c, "y"),
            paths::guarded_point(c, "z"),
        ] {
            e.insert(p.to_string(), per_step(steps));
        }
        e.insert(
            paths::events(c).to_string(),
            Rows {
                static_rows: 0,
                temporal_rows: events[c],
            },
        );
    }
    e
}

/// Entities Rerun adds by itself (recording properties); ignored.
fn is_rerun_internal(path: &str) -> bool {
    path.starts_with("/__")
}

fn assert_layout(bytes: &[u8], events: &BTreeMap<String, usize>) {
    let contents = read_rrd(bytes);
    let rows: BTreeMap<String, Rows> = contents
        .rows
        .into_iter()
        .filter(|(p, _)| !is_rerun_internal(p))
        .collect();
    let expected = expected_rows(events);
    let missing: Vec<_> = expected.keys().filter(|p| !rows.contains_key(*p)).collect();
    let extra: Vec<_> = rows.keys().filter(|p| !expected.contains_key(*p)).collect();
    assert!(missing.is_empty(), "missing entities: {missing:?}");
    assert!(extra.is_empty(), "undocumented entities: {extra:?}");
    for (path, want) in &expected {
        assert_eq!(&rows[path], want, "row counts of {path}");
    }
    for (j, c) in CONTROLLERS.iter().enumerate() {
        // The mesh is its own triangles, once, in its frame.
        let hull = paths::robot_geom(c, "hull").to_string();
        let rows = |component: &str| {
            contents
                .vectors
                .get(&(hull.clone(), component.to_owned()))
                .cloned()
                .unwrap_or_default()
        };
        let vertices = rows("Mesh3D:vertex_positions");
        assert_eq!(vertices.len(), 1, "one static row of vertices");
        assert_eq!(vertices[0].step, None);
        let want: Vec<Vec<f64>> = HULL_VERTICES
            .iter()
            .map(|v| v.iter().map(|&x| f64::from(x as f32)).collect())
            .collect();
        assert_eq!(vertices[0].elements, want);
        let triangles = rows("Mesh3D:triangle_indices");
        let want: Vec<Vec<f64>> = HULL_TRIANGLES
            .iter()
            .map(|t| t.iter().map(|&i| f64::from(i)).collect())
            .collect();
        assert_eq!(triangles.len(), 1);
        assert_eq!(triangles[0].elements, want);
        // Posed each step like the other geoms.
        assert_eq!(rows("Transform3D:translation").len(), STEPS as usize);
        // The guarded point, one series per axis.
        for (axis, i) in [("x", 0), ("y", 1), ("z", 2)] {
            let series = &contents.scalars[&paths::guarded_point(c, axis).to_string()];
            assert_eq!(series.len(), STEPS as usize, "{c} {axis}");
            for (k, &(_, v)) in series.iter().enumerate() {
                assert_eq!(
                    v,
                    guarded_point(k as i64, j as f64)[i],
                    "{c} {axis} step {k}"
                );
            }
        }
    }
    // The row state series: 0, then 1 from step 10, 2 from 30, 0 again from 40.
    for c in CONTROLLERS {
        let series = &contents.scalars[&paths::row_state(c, OBSTACLES[0]).to_string()];
        let states: Vec<f64> = series.iter().map(|&(_, v)| v).collect();
        let want: Vec<f64> = (0..STEPS)
            .map(|k| match k {
                10..30 => 1.0,
                30..40 => 2.0,
                _ => 0.0,
            })
            .collect();
        assert_eq!(states, want, "{c}");
        let mark = paths::row_mark(c, OBSTACLES[0]).to_string();
        assert_eq!(
            contents
                .times
                .get(&(mark.clone(), paths::TIMELINE_STEP.to_owned())),
            Some(&vec![10, 30, 40]),
            "{mark}"
        );
    }
    // Every per-step series sits at steps 0..50 and at sim_time 0.02·k s.
    let want_steps: Vec<i64> = (0..STEPS).collect();
    let want_nanos: Vec<i64> = (0..STEPS).map(|k| k * 20_000_000).collect();
    for c in CONTROLLERS {
        for p in [paths::h(c, OBSTACLES[1]), paths::robot_geom(c, "chassis")] {
            let key = |t: &str| (p.to_string(), t.to_owned());
            assert_eq!(
                contents.times.get(&key(paths::TIMELINE_STEP)),
                Some(&want_steps),
                "step timeline of {p}"
            );
            assert_eq!(
                contents.times.get(&key(paths::TIMELINE_SIM_TIME)),
                Some(&want_nanos),
                "sim_time timeline of {p}"
            );
        }
    }
}

#[test]
fn record_saved_episode_reads_back_with_the_documented_layout() {
    let dir = scratch("saved");
    let out = dir.join("episode.rrd");
    let rec = Recorder::save(&out).expect("open recording");
    let partial = rec
        .partial_path()
        .expect("file sink has a partial path")
        .to_owned();
    assert!(partial.exists(), "partial file is created at construction");
    assert!(!out.exists(), "output must not exist before finish");

    let events = record_episode(&rec).expect("record episode");
    assert!(!out.exists(), "output must not exist before finish");
    let finished = rec.finish().expect("finish");

    assert_eq!(finished.as_deref(), Some(out.as_path()));
    assert!(out.exists(), "output exists after finish");
    assert!(!partial.exists(), "partial file is renamed away");
    let bytes = std::fs::read(&out).expect("read rrd");
    assert_layout(&bytes, &events);
}

#[test]
fn record_in_memory_episode_has_the_same_layout() {
    let rec = Recorder::memory().expect("open memory recording");
    let events = record_episode(&rec).expect("record episode");
    let bytes = rec
        .memory_rrd_bytes()
        .expect("encode")
        .expect("memory sink gives bytes");
    assert_layout(&bytes, &events);
    assert_eq!(rec.finish().expect("finish"), None);
}

#[test]
fn record_controllers_logging_from_their_own_threads_keep_their_own_time() {
    let rec = Recorder::memory().expect("open memory recording");
    rec.log_scene_static(&scene()).expect("log scene");
    let events: BTreeMap<String, usize> = std::thread::scope(|scope| {
        let handles: Vec<_> = CONTROLLERS
            .iter()
            .enumerate()
            .map(|(j, controller)| {
                let rec = &rec;
                scope.spawn(move || -> Result<(String, usize), RecordError> {
                    rec.log_robot_geoms_static(controller, &robot_geoms())?;
                    let mut n = 2;
                    for k in 0..STEPS {
                        rec.log_step(controller, &step_record(k, j as f64))?;
                        if *controller == "dr-cbf" && k == FALLBACK_STEP {
                            rec.log_event(controller, EventLevel::Warn, "fallback")?;
                            n += 1;
                        }
                    }
                    rec.log_event(controller, EventLevel::Info, "episode end: time limit")?;
                    Ok(((*controller).to_owned(), n + 1))
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("thread").expect("record"))
            .collect()
    });
    let bytes = rec.memory_rrd_bytes().expect("encode").expect("bytes");
    assert_layout(&bytes, &events);
}

#[test]
fn record_two_recorders_with_one_recording_id_share_the_recording() {
    let config = RecordConfig::from_sink(RecordSink::Memory).with_recording_id("shared-run");
    let a = Recorder::from_config(&config).expect("open a");
    let b = Recorder::from_config(&config).expect("open b");
    let id = |r: &Recorder| r.stream().store_info().map(|i| i.store_id.clone());
    assert!(id(&a).is_some());
    assert_eq!(id(&a), id(&b));
}

#[test]
fn record_dropping_without_finish_leaves_no_output_file() {
    let dir = scratch("dropped");
    let out = dir.join("episode.rrd");
    let partial = {
        let rec = Recorder::save(&out).expect("open recording");
        rec.log_scene_static(&scene()).expect("log scene");
        rec.log_robot_geoms_static("cbf", &robot_geoms())
            .expect("log geoms");
        rec.log_step("cbf", &step_record(0, 0.0)).expect("log step");
        // An error mid-run: the caller bails out with `?` and drops the recorder.
        let bad = StepRecord {
            robot_geom_poses: Vec::new(),
            ..step_record(1, 0.0)
        };
        let err = rec.log_step("cbf", &bad).expect_err("wrong pose count");
        assert!(matches!(
            err,
            RecordError::GeomCount {
                expected: 3,
                got: 0,
                ..
            }
        ));
        rec.partial_path().expect("partial path").to_owned()
    };
    assert!(!out.exists(), "no output file without finish");
    assert!(partial.exists(), "the partial file stays for inspection");
    let names: Vec<_> = std::fs::read_dir(&dir)
        .expect("list")
        .map(|e| e.expect("entry").file_name())
        .collect();
    assert_eq!(names.len(), 1, "only the partial file: {names:?}");
}

#[test]
fn record_unwritable_outputs_fail_at_construction_naming_the_path() {
    let dir = scratch("unwritable");

    // A folder that does not exist.
    let missing = dir.join("no-such-folder").join("episode.rrd");
    let err = Recorder::save(&missing)
        .err()
        .expect("missing folder fails");
    assert!(matches!(err, RecordError::OutputPath { .. }), "{err:?}");
    assert!(
        err.to_string().contains(&missing.display().to_string()),
        "{err}"
    );

    // A folder in the way of the file.
    let err = Recorder::save(&dir)
        .err()
        .expect("a folder as output fails");
    assert!(
        err.to_string().contains(&dir.display().to_string()),
        "{err}"
    );

    // A file where the folder should be.
    let file = dir.join("plain-file");
    std::fs::write(&file, b"x").expect("write");
    let under_file = file.join("episode.rrd");
    let err = Recorder::save(&under_file)
        .err()
        .expect("file as folder fails");
    assert!(
        err.to_string().contains(&under_file.display().to_string()),
        "{err}"
    );

    // A folder nobody can create files in (even root cannot in /proc).
    let proc_out = Path::new("/proc/drcbf-record-test.rrd");
    if Path::new("/proc").is_dir() {
        let err = Recorder::save(proc_out)
            .err()
            .expect("/proc is not writable");
        assert!(matches!(err, RecordError::Unwritable { .. }), "{err:?}");
        assert!(
            err.to_string().contains("/proc/drcbf-record-test.rrd"),
            "{err}"
        );
    }
}

#[test]
fn record_reserved_controller_names_are_refused() {
    let rec = Recorder::memory().expect("open");
    for name in paths::RESERVED_WORLD_CHILDREN {
        let err = rec
            .log_step(name, &StepRecord::default())
            .expect_err("reserved");
        assert!(matches!(err, RecordError::ReservedController { .. }));
    }
}

#[test]
fn record_a_bad_connect_url_is_an_error_naming_it() {
    let err = Recorder::connect(Some("not a url")).err().expect("bad url");
    assert!(err.to_string().contains("not a url"), "{err}");
}

#[test]
fn record_finish_without_a_viewer_is_an_error_not_a_hang() {
    // Port 1 on loopback: nothing listens there. Connecting is lazy, so only
    // finish() notices (Rerun gives up after about 5 s of trying).
    let rec = Recorder::connect(Some("rerun+http://127.0.0.1:1/proxy")).expect("connect is lazy");
    rec.log_event("cbf", EventLevel::Info, "hello")
        .expect("log");
    let err = rec.finish().expect_err("no viewer to flush to");
    assert!(matches!(err, RecordError::Flush { .. }), "{err:?}");
    assert!(err.to_string().contains("127.0.0.1:1"), "{err}");
}
