//! A real MuJoCo run recorded to .rrd and read back with Rerun's decoder.
#![cfg(all(feature = "mujoco", feature = "rerun"))]

use drcbf::episode::{load_model, recording, run_episode};
use drcbf::filter::FilterKind;
use drcbf::record::readback::read_rrd_file;
use drcbf::scenario::Scenario;

#[test]
fn dubins_recording_holds_the_documented_entities() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("run-recording");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("dubins.rrd");
    let scn = Scenario::builtin("dubins", &["duration_secs=2.0".into()]).unwrap();
    let shared = load_model(&scn).unwrap();
    let mut rec = recording::open(&scn, &shared, Some(&path), None, false)
        .unwrap()
        .unwrap();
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
}
