//! The world's side of a step: the noise it realises before the filter (or the
//! laws an adversary plays after it, answering the filter's samples), and the
//! realised obstacles — MuJoCo's twins of the obstacles as that noise shapes them —
//! with the robot's signed distance to each.

use drcbf_core::barrier::{Barrier, NoiseEntry};
use drcbf_core::filter::{SafetyFilter, SampleSource};
use drcbf_core::metrics::play_adversary;
use drcbf_core::noise::{DiscreteLaw, Noise, SampleAdversary};
use drcbf_core::scenario::{Realise, Scenario};

use super::samples::EpisodeSamples;
use crate::{Plant, SimError};

/// What the world carries from step to step.
pub(super) struct World {
    /// The controller's samples (when not its own draws) and the realised noise.
    pub(super) sources: EpisodeSamples,
    /// Per obstacle: MuJoCo's signed distance from the robot to the realised
    /// obstacle this step (`None` where the noise has no fixed shape to realise).
    pub(super) realised_distance: Vec<Option<f64>>,
    /// The law the realised noise was last drawn from (per-episode realisation
    /// draws again when a shift changes the law, so `w` follows the law in force).
    realised_under: Option<Noise>,
    /// Per obstacle, the law a `world.adversary` played this step, and scratch.
    pub(super) played: Vec<DiscreteLaw>,
    scratch: Vec<f64>,
}

impl World {
    /// The world of an episode of `scn` under `filter`, its streams seeded `seed`.
    pub(super) fn new(scn: &Scenario, filter: &SafetyFilter, seed: u64) -> Self {
        let n_obs = filter.barriers().len();
        Self {
            sources: EpisodeSamples::new(scn, filter, seed),
            realised_distance: vec![None; n_obs],
            realised_under: None,
            played: (0..n_obs)
                .map(|_| DiscreteLaw::with_capacity(scn.filter.n_samples))
                .collect(),
            scratch: Vec::with_capacity(scn.filter.n_samples),
        }
    }

    /// Before the filter, without an adversary: draws this step's noise from the
    /// law `world` when it is due, and sets the realised obstacles (robot at `x`).
    pub(super) fn realise(
        &mut self,
        scn: &Scenario,
        step: usize,
        world: &Noise,
        plant: &mut Plant,
        barriers: &[Box<dyn Barrier>],
        x: &[f64],
    ) -> Result<(), String> {
        if fresh_noise(scn, step, world, self.realised_under.as_ref()) {
            self.sources.realise(world);
            if self.realised_under.as_ref() != Some(world) {
                self.realised_under = Some(world.clone());
            }
        }
        let current = &self.sources.current;
        realise_obstacles(
            scn,
            plant,
            barriers,
            x,
            current,
            &mut self.realised_distance,
        )
    }

    /// After the filter: `adversary` answers the step `filter` took at the state it
    /// read, `x_obs`; the world's noise is drawn from the laws it played, and the
    /// realised obstacles set (robot at `x`).
    pub(super) fn answer(
        &mut self,
        adversary: SampleAdversary,
        scn: &Scenario,
        filter: &SafetyFilter,
        plant: &mut Plant,
        x: &[f64],
        x_obs: &[f64],
    ) -> Result<(), String> {
        let hi = scn.filter.support.map(|s| s[1]);
        let level = (scn.filter.alpha, hi);
        play_adversary(
            adversary,
            filter,
            x_obs,
            level,
            &mut self.played,
            &mut self.scratch,
        );
        if scn.world.realise != Realise::Off || scn.filter.samples == SampleSource::Window {
            self.sources.realise_from(&self.played);
        }
        let current = &self.sources.current;
        let barriers = filter.barriers();
        realise_obstacles(
            scn,
            plant,
            barriers,
            x,
            current,
            &mut self.realised_distance,
        )
    }
}

/// Sets the realised twins from this step's noise `current` and measures the
/// robot's distance to them, when the world is realised.
fn realise_obstacles(
    scn: &Scenario,
    plant: &mut Plant,
    barriers: &[Box<dyn Barrier>],
    x: &[f64],
    current: &[Vec<f64>],
    out: &mut Vec<Option<f64>>,
) -> Result<(), String> {
    if scn.world.realise == Realise::Off {
        return Ok(());
    }
    realise_and_measure(plant, barriers, x, current, out)
        .map_err(|e| format!("realised obstacles: {e}"))
}

/// Sets each obstacle's realised twin in MuJoCo from this step's noise `w_t` and
/// returns MuJoCo's signed distance from the robot to it (`None` for noise without
/// a fixed shape: the noisy rim's scale depends on the state).
///
/// Additive noise `h = ρ_b² − ‖p − c‖² + w`: the unsafe set is the disc of radius
/// `sqrt(ρ_b² + w)` around c (empty when `ρ_b² + w ≤ 0`); the uncertain centre
/// moves the disc to `c + w`.
fn realise_and_measure(
    plant: &mut Plant,
    barriers: &[Box<dyn Barrier>],
    x: &[f64],
    current: &[Vec<f64>],
    out: &mut Vec<Option<f64>>,
) -> Result<(), SimError> {
    out.clear();
    for (j, b) in barriers.iter().enumerate() {
        let w = &current[j];
        let shaped = match (b.noise_entry(x), b.noise_dim()) {
            (NoiseEntry::Additive, 1) => {
                plant.set_realised_additive(j, w[0])?;
                true
            }
            (NoiseEntry::UncertainCentre { .. } | NoiseEntry::General, 2) => {
                plant.set_realised_centre_shift(j, [w[0], w[1]])?;
                true
            }
            _ => false,
        };
        out.push(if shaped {
            Some(plant.realised_distance(j)?)
        } else {
            None
        });
    }
    Ok(())
}

/// Whether the world draws its noise this step: per step, or once per episode —
/// once per law in force, so a shift mid-episode draws `w` from the new law.
fn fresh_noise(scn: &Scenario, step: usize, world: &Noise, drawn_under: Option<&Noise>) -> bool {
    match scn.world.realise {
        Realise::PerStep => true,
        Realise::PerEpisode => step == 0 || drawn_under != Some(world),
        Realise::Off => scn.filter.samples == SampleSource::Window,
    }
}
