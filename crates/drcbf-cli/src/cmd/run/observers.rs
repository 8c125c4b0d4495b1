//! The observers of `drcbf run`: the `--steps` log and a tee that feeds two
//! observers (the recording and the log) from one episode.

/// Collects `--steps` lines; written once, atomically, after the episodes.
#[derive(Default)]
pub(super) struct StepLog {
    pub(super) lines: String,
}
impl drcbf_sim::episode::Observer for StepLog {
    fn on_step(&mut self, v: &drcbf_sim::episode::StepView<'_>) {
        let obstacles: Vec<serde_json::Value> = v
            .diag
            .obstacles
            .iter()
            .enumerate()
            .map(|(j, o)| {
                let p = v.premise.get(j).copied().unwrap_or_default();
                serde_json::json!({
                    "name": o.name,
                    "h": o.h,
                    "risk": o.risk,
                    "row_value": o.row_value,
                    "condition": o.condition,
                    "slack": o.slack,
                    "active": o.active,
                    "p_true": v.p_true.get(j),
                    "clearance_m": v.clearance.get(j),
                    "premise": p,
                })
            })
            .collect();
        let line = serde_json::json!({
            "controller": v.controller,
            "step": v.step,
            "time_secs": v.time_secs,
            "state": v.state,
            // The point the barriers act on, in the world: an MJCF robot's site, a
            // built-in robot's planar position on its plane of motion.
            "guarded_point": v.guarded_point,
            "u_nom": v.diag.u_nom,
            "u": v.diag.u,
            // The QP's outcome: optimal, relaxed (with its largest slack), fallback
            // (with why), or unfiltered; the solver, its iterations and the CLF δ.
            "qp": {
                "status": v.diag.status,
                "solver": v.diag.qp_solver.map(|s| s.name()),
                "iterations": v.diag.qp_iterations,
                "clf_delta": v.diag.delta,
            },
            "saturated": v.saturated,
            "obstacles": obstacles,
        });
        self.lines.push_str(&line.to_string());
        self.lines.push('\n');
    }
}

/// Two observers in turn.
pub(super) struct Tee<'a>(
    pub(super) &'a mut dyn drcbf_sim::episode::Observer,
    pub(super) &'a mut dyn drcbf_sim::episode::Observer,
);
impl drcbf_sim::episode::Observer for Tee<'_> {
    fn on_start(&mut self, c: &str, p: &drcbf_sim::Plant) {
        self.0.on_start(c, p);
        self.1.on_start(c, p);
    }
    fn on_step(&mut self, v: &drcbf_sim::episode::StepView<'_>) {
        self.0.on_step(v);
        self.1.on_step(v);
    }
    fn on_end(&mut self, c: &str, s: &drcbf_sim::episode::EpisodeSummary) {
        self.0.on_end(c, s);
        self.1.on_end(c, s);
    }
}
