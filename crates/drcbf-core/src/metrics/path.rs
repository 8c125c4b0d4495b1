//! Path following and its stuck detection, accumulated step by step.

use super::{PathMetrics, StuckEvent};
use crate::barrier::Barrier;

/// Accumulates [`PathMetrics`] step by step.
pub(super) struct PathMeter {
    reference: crate::control::CircularReference,
    discs: Vec<([f64; 2], f64)>,
    spec: crate::control::PathFollowingSpec,
    sq: f64,
    n: usize,
    sq_away: f64,
    n_away: usize,
    angle0: f64,
    angle: f64,
    deviation: Vec<f64>,
    slow_since: Option<f64>,
    events: Vec<StuckEvent>,
    margin_sum: Vec<f64>,
    margin_n: usize,
    /// `(t, unwrapped angle)` over the last progress window.
    history: std::collections::VecDeque<(f64, f64)>,
}

impl PathMeter {
    pub(super) fn new(
        reference: crate::control::CircularReference,
        barriers: &[Box<dyn Barrier>],
        spec: crate::control::PathFollowingSpec,
        p0: [f64; 2],
    ) -> Self {
        let c = reference.centre;
        let a0 = (p0[1] - c[1]).atan2(p0[0] - c[0]);
        Self {
            reference,
            discs: barriers
                .iter()
                .map(|b| crate::barrier::disc(b.as_ref()).unwrap_or(([f64::NAN; 2], 0.0)))
                .collect(),
            spec,
            sq: 0.0,
            n: 0,
            sq_away: 0.0,
            n_away: 0,
            angle0: a0,
            angle: a0,
            deviation: vec![0.0; barriers.len()],
            slow_since: None,
            events: Vec::new(),
            margin_sum: vec![0.0; barriers.len()],
            margin_n: 0,
            history: std::collections::VecDeque::new(),
        }
    }

    /// The margin `R − h` the filter's risk put on each barrier this step.
    pub(super) fn observe_margins(&mut self, obstacles: &[crate::filter::ObstacleDiagnostics]) {
        if obstacles.len() != self.margin_sum.len() {
            return;
        }
        for (m, o) in self.margin_sum.iter_mut().zip(obstacles) {
            *m += o.risk - o.h;
        }
        self.margin_n += 1;
    }

    pub(super) fn observe(&mut self, t: f64, p: [f64; 2], speed: f64) {
        let e = crate::control::path::cross_track(&self.reference, p);
        self.sq += e * e;
        self.n += 1;
        let mut away = true;
        for (j, (c, rho)) in self.discs.iter().enumerate() {
            if (p[0] - c[0]).hypot(p[1] - c[1]) <= 2.0 * rho {
                away = false;
                self.deviation[j] = self.deviation[j].max(e);
            }
        }
        if away {
            self.sq_away += e * e;
            self.n_away += 1;
        }
        let c = self.reference.centre;
        self.angle =
            crate::control::path::unwrap_near((p[1] - c[1]).atan2(p[0] - c[0]), self.angle);
        // Evaluated every step: it keeps the window's history.
        let stalled = self.progress_stalled(t);
        if speed < self.spec.stuck_speed_mps || stalled {
            let since = *self.slow_since.get_or_insert(t);
            let d = t - since;
            match self.events.last_mut() {
                Some(ev) if ev.start_secs == since => ev.duration_secs = d,
                _ if d >= self.spec.stuck_secs => self.events.push(StuckEvent {
                    start_secs: since,
                    duration_secs: d,
                }),
                _ => {}
            }
        } else {
            self.slow_since = None;
        }
    }

    /// Whether the arc length travelled along the circle over the last full progress
    /// window is below the progress threshold (false until a window has elapsed).
    pub(super) fn progress_stalled(&mut self, t: f64) -> bool {
        let w = self.spec.stuck_window_secs;
        if w <= 0.0 {
            return false;
        }
        self.history.push_back((t, self.angle));
        // Keep the newest sample at least a window old as the front.
        while self.history.len() > 1 && self.history[1].0 <= t - w + 1e-9 {
            self.history.pop_front();
        }
        match self.history.front() {
            Some(&(t0, a0)) if t0 <= t - w + 1e-9 => {
                let arc = (self.angle - a0) * self.reference.omega.signum() * self.reference.radius;
                arc < self.spec.stuck_progress_m
            }
            _ => false,
        }
    }

    /// The start of the stuck event under way, if the robot is stuck now.
    pub(super) fn stuck_since(&self) -> Option<f64> {
        let since = self.slow_since?;
        self.events
            .last()
            .filter(|e| e.start_secs == since)
            .map(|e| e.start_secs)
    }

    pub(super) fn finish(self) -> PathMetrics {
        let rmse = |sq: f64, n: usize| {
            if n > 0 {
                (sq / n as f64).sqrt()
            } else {
                f64::NAN
            }
        };
        let effective: Vec<([f64; 2], f64)> = self
            .discs
            .iter()
            .zip(&self.margin_sum)
            .map(|(&(c, rho), &m)| {
                let m = if self.margin_n > 0 {
                    m / self.margin_n as f64
                } else {
                    0.0
                };
                (c, (rho * rho + m).max(0.0).sqrt())
            })
            .collect();
        PathMetrics {
            clearing_path_dr_rmse_m: crate::control::path::clearing_path_rmse(
                &self.reference,
                &effective,
            ),
            effective_radius_m: effective.iter().map(|d| d.1).collect(),
            cross_track_rmse_m: rmse(self.sq, self.n),
            cross_track_rmse_away_m: rmse(self.sq_away, self.n_away),
            clearing_path_rmse_m: crate::control::path::clearing_path_rmse(
                &self.reference,
                &self.discs,
            ),
            laps: (self.angle - self.angle0) * self.reference.omega.signum()
                / std::f64::consts::TAU,
            obstacle_deviation_m: self.deviation,
            stuck_secs: self.events.iter().fold(0.0, |t, e| t + e.duration_secs),
            stuck_events: self.events,
        }
    }
}

#[cfg(test)]
mod stuck_tests {
    use super::*;

    fn meter() -> PathMeter {
        let reference = crate::control::CircularReference {
            centre: [0.0, 2.0],
            radius: 1.5,
            omega: 0.5,
            phase: 0.0,
        };
        PathMeter::new(
            reference,
            &[],
            crate::control::PathFollowingSpec::default(),
            [1.5, 2.0],
        )
    }

    /// A craft hovering at one spot on the circle with a speed that jitters between
    /// 0.04 and 0.2 m/s (above the 0.05 m/s threshold most of the time): the speed
    /// criterion alone never holds for 1 s, the net progress over the 2 s window is nil,
    /// so one event is reported; the same speeds with the craft moving along the circle
    /// at 0.75 m/s report none.
    #[test]
    fn a_craft_jittering_in_place_is_stuck_by_its_net_progress() {
        let dt = 0.01;
        let mut hover = meter();
        let mut moving = meter();
        for k in 0..600 {
            let t = k as f64 * dt;
            let jitter = if k % 3 == 0 { 0.04 } else { 0.2 };
            // A 1 cm wobble about (1.5, 2.0).
            let p = [1.5 + 0.01 * (7.0 * t).sin(), 2.0 + 0.01 * (5.0 * t).cos()];
            hover.observe(t, p, jitter);
            let a = 0.5 * t;
            moving.observe(t, [1.5 * a.cos(), 2.0 + 1.5 * a.sin()], jitter);
        }
        let h = hover.finish();
        assert_eq!(h.stuck_events.len(), 1, "{:?}", h.stuck_events);
        // The window fills at t = 2 s; the stall is reported from then on.
        let e = h.stuck_events[0];
        assert!((e.start_secs - 2.0).abs() < 0.02, "{e:?}");
        assert!(e.duration_secs > 3.9, "{e:?}");
        assert!(moving.finish().stuck_events.is_empty());
        // With the progress criterion off, the hover goes unreported (the gap).
        let mut off = meter();
        off.spec.stuck_window_secs = 0.0;
        for k in 0..600 {
            let t = k as f64 * dt;
            let jitter = if k % 3 == 0 { 0.04 } else { 0.2 };
            off.observe(t, [1.5, 2.0], jitter);
        }
        assert!(off.finish().stuck_events.is_empty());
    }
}
