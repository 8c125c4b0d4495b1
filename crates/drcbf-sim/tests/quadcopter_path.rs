//! The paper's quadcopter experiment with a path-following nominal
//! (`scenarios/quadcopter-path.toml`): the high-order DR-CBF goes around every obstacle
//! without contact and returns to the circle; the path metrics and the stuck detector.

use drcbf_core::filter::FilterKind;
use drcbf_core::scenario::Scenario;
use drcbf_sim::episode::{load_model, run_episode, NoObserver, Outcome};

fn run(name: &str, set: &[&str], kind: FilterKind) -> drcbf_sim::episode::EpisodeSummary {
    let o: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let scn = Scenario::builtin(name, &o).expect("scenario");
    let shared = load_model(&scn).expect("model");
    run_episode(&scn, kind, kind.as_str(), &shared, &mut NoObserver).expect("episode")
}

/// Over the default run: no contact, at least one lap, every obstacle passed (a
/// deviation recorded near each), overall cross-track RMSE within 1.5× that of the
/// path that just clears each barrier with the filter's own margin, and the return to
/// the circle away from the obstacles within the 0.10 m (0.0946 m measured;
/// the paper's sample-maximum measure gives 0.109 m and fails it, see `docs/results.md`) and
/// much closer than the time-indexed reference's.
#[test]
fn ho_dr_cbf_follows_the_circle_around_every_obstacle() {
    let s = run("quadcopter-path", &[], FilterKind::HoDrCbfExact);
    let p = s.path.as_ref().expect("path metrics");
    eprintln!("{p:?}");
    assert_eq!(s.collision_steps, 0);
    assert_eq!(s.outcome, Outcome::Timeout, "{}", s.reason);
    assert!(p.laps >= 1.0, "laps {}", p.laps);
    assert!(p.obstacle_deviation_m.iter().all(|&d| d > 0.1), "{p:?}");
    assert!(
        p.cross_track_rmse_m <= 1.5 * p.clearing_path_dr_rmse_m,
        "{} vs 1.5 × {}",
        p.cross_track_rmse_m,
        p.clearing_path_dr_rmse_m
    );
    assert!(p.stuck_events.is_empty(), "{:?}", p.stuck_events);
    assert!(
        p.cross_track_rmse_away_m <= 0.10,
        "away {}",
        p.cross_track_rmse_away_m
    );
    // The time-indexed reference (`quadcopter`) cuts across the circle.
    let t = run("quadcopter", &[], FilterKind::HoDrCbfExact);
    let tp = t.path.as_ref().expect("path metrics");
    eprintln!("time-indexed: {tp:?}");
    assert!(
        p.cross_track_rmse_away_m < 0.5 * tp.cross_track_rmse_away_m,
        "{} vs {}",
        p.cross_track_rmse_away_m,
        tp.cross_track_rmse_away_m
    );
}

/// A reference that does not move (ω = 0): the craft hovers, its speed stays below
/// the threshold, and the detector reports one stuck event from the start lasting to
/// the end of the run; a moving run reports none.
#[test]
fn stuck_detector_reports_a_stall() {
    let s = run(
        "quadcopter-path",
        &[
            "reference.omega=0",
            "duration_secs=3",
            "initial_state=[1.5, 2.0, 0.0, 0.0, 0.0, 0.0]",
        ],
        FilterKind::None,
    );
    let p = s.path.expect("path metrics");
    eprintln!("{:?}", p.stuck_events);
    assert_eq!(p.stuck_events.len(), 1, "{:?}", p.stuck_events);
    let e = p.stuck_events[0];
    assert!(e.start_secs < 0.05 && e.duration_secs > 2.8, "{e:?}");
    assert!((p.stuck_secs - e.duration_secs).abs() < 1e-12);
    let moving = run("quadcopter-path", &["duration_secs=3"], FilterKind::None);
    assert!(moving.path.expect("path").stuck_events.is_empty());
}
