//! Adversarial laws: the CVaR-worst and chance-worst push-forwards of a base law
//! inside a W1 ball, their solved maps, and their moments and atoms.

use super::*;

/// The solved map of a [`Noise::CvarWorst`] law: `T(w) = w` for `w < q` or
/// `w > hi`; `w + delta` for `q ≤ w < cut`; `hi` for `cut ≤ w ≤ hi`.
///
/// Without a cap `cut = hi = +∞` (a rigid shift of the tail). With a cap that
/// does not bind, `cut = hi − delta ∈ [q, hi]` and `level = alpha`. When it binds,
/// `q = cut` is the lowered tail start `q'`, `level = F(q') < alpha`, and
/// `delta = hi − q'` (all of `[q', hi]` collapses onto `hi`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CvarWorstMap {
    /// Quantile level of the moved tail's start: `alpha`, or `F(q') < alpha`
    /// when the cap binds.
    pub level: f64,
    /// Start of the moved tail, `F⁻¹(level)`.
    pub q: f64,
    /// Rigid shift of `[q, cut)`.
    pub delta: f64,
    /// Start of the part collapsed onto `hi` (+∞ without a cap).
    pub cut: f64,
    /// The cap (+∞ without one).
    pub hi: f64,
    /// Mass of the atom at `hi`, `P(cut ≤ W ≤ hi)` (0 without a cap).
    pub atom_mass: f64,
    /// Whether the cap bound (the tail start was lowered below `F⁻¹(alpha)`).
    pub cap_binds: bool,
    /// Transport cost `E[T(W) − W] = W1(P, T#P)` (the radius when feasible).
    pub cost: f64,
}

impl CvarWorstMap {
    /// The map `T(w)`.
    pub fn apply(&self, w: f64) -> f64 {
        if w < self.q || w > self.hi {
            w
        } else if w < self.cut {
            w + self.delta
        } else {
            self.hi
        }
    }
}

/// The solved map of a [`Noise::ChanceWorst`] law: `T(w) = atom` for
/// `lo ≤ w ≤ threshold`, else `w`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChanceWorstMap {
    /// The threshold t.
    pub threshold: f64,
    /// Lower end `t − d` of the moved mass.
    pub lo: f64,
    /// Where it goes: `t⁺ = threshold.next_up()`.
    pub atom: f64,
    /// Moved mass `m = P(lo ≤ W ≤ t)`.
    pub mass: f64,
    /// Transport cost `∫_{lo}^{t} (t⁺ − w) dP = W1(P, T#P)` (the radius when
    /// feasible).
    pub cost: f64,
}

impl ChanceWorstMap {
    /// The map `T(w)`.
    pub fn apply(&self, w: f64) -> f64 {
        if w >= self.lo && w <= self.threshold {
            self.atom
        } else {
            w
        }
    }
}

/// The solved push-forward map of an adversarial law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AdversarialMap {
    /// Of a [`Noise::CvarWorst`].
    CvarWorst(CvarWorstMap),
    /// Of a [`Noise::ChanceWorst`].
    ChanceWorst(ChanceWorstMap),
}

impl AdversarialMap {
    /// The map `T(w)`.
    pub fn apply(&self, w: f64) -> f64 {
        match self {
            AdversarialMap::CvarWorst(m) => m.apply(w),
            AdversarialMap::ChanceWorst(m) => m.apply(w),
        }
    }

    /// Transport cost `E[T(W) − W] = W1(P, T#P)`.
    pub fn cost(&self) -> f64 {
        match self {
            AdversarialMap::CvarWorst(m) => m.cost,
            AdversarialMap::ChanceWorst(m) => m.cost,
        }
    }

    /// The point `s` with `F_T(t) = F(s)` (`F` the base CDF), so the pushed law's
    /// CDF and survival function are the base's at `s` — no cancellation.
    ///
    /// CVaR-worst: `t ≥ hi` → `t`; else `t − δ` if that is in the shifted tail
    /// (`≥ q`), else `min(t, q)` (the gap `[q, q + δ)` is flat). Chance-worst:
    /// `min(t, lo)` up to the threshold, `t` above it.
    pub(super) fn cdf_argument(&self, t: f64) -> f64 {
        match self {
            AdversarialMap::CvarWorst(m) => {
                if t >= m.hi {
                    t
                } else {
                    let s = t - m.delta;
                    if m.cut > m.q && s >= m.q {
                        s
                    } else {
                        t.min(m.q)
                    }
                }
            }
            AdversarialMap::ChanceWorst(m) => {
                if t <= m.threshold {
                    t.min(m.lo)
                } else {
                    t
                }
            }
        }
    }

    /// Where the base density is read for the pushed law's continuous part at
    /// `t` (`None`: inside the emptied gap, density 0).
    pub(super) fn pdf_argument(&self, t: f64) -> Option<f64> {
        match self {
            AdversarialMap::CvarWorst(m) => {
                if t >= m.hi {
                    return Some(t);
                }
                let s = t - m.delta;
                if m.cut > m.q && s >= m.q {
                    Some(s)
                } else if t < m.q {
                    Some(t)
                } else {
                    None
                }
            }
            AdversarialMap::ChanceWorst(m) => (t < m.lo || t > m.threshold).then_some(t),
        }
    }
}

thread_local! {
    /// Solved maps of the adversarial laws seen last on this thread (a pure
    /// memo: the map is a function of the law's parameters; a law with a NaN
    /// parameter never compares equal and is simply re-solved).
    static SOLVED_MAPS: std::cell::RefCell<Vec<(Noise, AdversarialMap)>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

/// How many solved maps [`SOLVED_MAPS`] keeps per thread.
pub(super) const SOLVED_MAPS_CAP: usize = 16;

/// A point `c ∈ [lo, hi]` with `g(c) = 0` for a non-decreasing `g` with
/// `g(lo) ≤ 0 ≤ g(hi)`, by bisection down to adjacent floats.
pub(super) fn bisect_root<G: Fn(f64) -> f64>(g: G, mut lo: f64, mut hi: f64) -> f64 {
    for _ in 0..2_200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        let v = g(mid);
        if v == 0.0 {
            return mid;
        }
        if v < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    if g(hi).abs() < g(lo).abs() {
        hi
    } else {
        lo
    }
}

/// The largest `c ≤ top` (found by doubling steps down from `top`) with
/// `spend(c) ≥ target`, for `spend` non-increasing; `None` if none within 2000
/// doublings (the target is more than the total).
pub(super) fn bracket_below<S: Fn(f64) -> f64>(
    spend: S,
    target: f64,
    top: f64,
    step: f64,
) -> Option<f64> {
    let mut w = step.abs().max(1e-300);
    let mut c = top - w;
    for _ in 0..2_000 {
        if spend(c) >= target {
            return Some(c);
        }
        w *= 2.0;
        c = top - w;
        if !c.is_finite() {
            return None;
        }
    }
    None
}

/// The CVaR-worst map (see [`Noise::CvarWorst`]) for a continuous base, with
/// `G` the base's integrated CDF:
///
/// * no cap: `q = F⁻¹(α)`, `δ = r / P(W ≥ q)`;
/// * cap `h`, `r ≤ H_max = ∫_q^h (h − w) dF = G(h) − G(q) − F(q)(h − q)`:
///   `cut ∈ [q, h]` with `H(cut) = H_max − r`, `H(c) = G(c) − G(q) − F(q)(c − q)`
///   (the cost is then `δ·P(q ≤ W < cut) + ∫_cut^h (h − w) dF = H_max − H(cut)`),
///   `δ = h − cut`;
/// * cap binding (`r > H_max`): `q' ≤ min(q, h)` with
///   `J(q') = G(h) − G(q') − F(q')(h − q') = r`, everything in `[q', h]` to `h`.
///
/// `H` is increasing on `[q, h]`, `J` decreasing: both solved by bisection to
/// adjacent floats. Infeasible radii (more than `G(h)`) saturate (`cost < r`).
/// The cut point `c ≤ top` where moving the mass of `[c, top)` costs `spend(c) =
/// radius` (`spend` decreasing in c): bracketed below `top`, then bisected. When
/// even everything below `top` costs less than `radius`, a point far below the
/// base's central range (all its mass).
pub(super) fn cut_spending<S: Fn(f64) -> f64>(
    base: &Noise,
    spend: S,
    radius: f64,
    top: f64,
) -> f64 {
    let (a, b) = base.central_range();
    let lo = match bracket_below(&spend, radius, top, 0.0625 * (b - a)) {
        Some(lo) => lo,
        None => a - 1e3 * (b - a),
    };
    if spend(lo) >= radius {
        bisect_root(|c| radius - spend(c), lo, top)
    } else {
        lo
    }
}

pub(super) fn solve_cvar_worst(
    base: &Noise,
    alpha: f64,
    radius: f64,
    hi: Option<f64>,
) -> CvarWorstMap {
    let q = base.quantile(alpha);
    let identity = CvarWorstMap {
        level: alpha,
        q,
        delta: 0.0,
        cut: f64::INFINITY,
        hi: f64::INFINITY,
        atom_mass: 0.0,
        cap_binds: false,
        cost: 0.0,
    };
    if radius.is_nan() || radius <= 0.0 {
        return identity;
    }
    let g = |x: f64| base.integrated_cdf(x);
    let Some(h) = hi else {
        let tail = base.sf(q);
        let delta = radius / tail;
        return CvarWorstMap {
            delta,
            cost: delta * tail,
            ..identity
        };
    };
    let (gq, fq, gh) = (g(q), base.cdf(q), g(h));
    let h_of = |c: f64| g(c) - gq - fq * (c - q);
    let h_max = if h > q { h_of(h).max(0.0) } else { 0.0 };
    if radius <= h_max {
        let target = h_max - radius;
        let cut = bisect_root(|c| h_of(c) - target, q, h);
        return CvarWorstMap {
            delta: h - cut,
            cut,
            hi: h,
            atom_mass: base.interval_mass(cut, h),
            cost: h_max - h_of(cut),
            ..identity
        };
    }
    let j_of = |c: f64| gh - g(c) - base.cdf(c) * (h - c);
    let c = cut_spending(base, j_of, radius, q.min(h));
    CvarWorstMap {
        level: base.cdf(c),
        q: c,
        delta: h - c,
        cut: c,
        hi: h,
        atom_mass: base.interval_mass(c, h),
        cap_binds: true,
        cost: j_of(c).max(0.0),
    }
}

/// The chance-worst map (see [`Noise::ChanceWorst`]) for a continuous base:
/// `lo ≤ t` with `K(lo) = G(t⁺) − G(lo) − F(lo)(t⁺ − lo) = ∫_lo^t (t⁺ − w) dF = r`
/// (`K` decreasing), by bisection to adjacent floats. Infeasible radii (more than
/// `G(t⁺)`) saturate (`cost < r`).
pub(super) fn solve_chance_worst(base: &Noise, threshold: f64, radius: f64) -> ChanceWorstMap {
    let t = threshold;
    let atom = t.next_up();
    let identity = ChanceWorstMap {
        threshold: t,
        lo: t,
        atom,
        mass: 0.0,
        cost: 0.0,
    };
    if radius.is_nan() || radius <= 0.0 {
        return identity;
    }
    let g = |x: f64| base.integrated_cdf(x);
    let gt = g(atom);
    let k_of = |c: f64| gt - g(c) - base.cdf(c) * (atom - c);
    let c = cut_spending(base, k_of, radius, t);
    ChanceWorstMap {
        threshold: t,
        lo: c,
        atom,
        mass: base.interval_mass(c, t),
        cost: k_of(c).max(0.0),
    }
}

impl Noise {
    /// Whether this is an adversarial push-forward law ([`Noise::CvarWorst`],
    /// [`Noise::ChanceWorst`]).
    pub fn is_adversarial(&self) -> bool {
        matches!(self, Noise::CvarWorst { .. } | Noise::ChanceWorst { .. })
    }

    /// The solved monotone map of an adversarial law (`None` for the others).
    ///
    /// Solving costs a quantile and a bisection through the base's integrated
    /// CDF; the result is memoised per thread (the last 16 laws), so repeated
    /// `cdf`/`sample` calls on the same law are cheap.
    pub fn adversarial_map(&self) -> Option<AdversarialMap> {
        self.solved_map()
    }

    pub(super) fn solved_map(&self) -> Option<AdversarialMap> {
        if !self.is_adversarial() {
            return None;
        }
        let hit = SOLVED_MAPS.with(|c| c.borrow().iter().find(|(k, _)| k == self).map(|(_, m)| *m));
        if hit.is_some() {
            return hit;
        }
        let map = match self {
            Noise::CvarWorst {
                base,
                alpha,
                radius,
                hi,
            } => AdversarialMap::CvarWorst(solve_cvar_worst(base, *alpha, *radius, *hi)),
            Noise::ChanceWorst {
                base,
                threshold,
                radius,
            } => AdversarialMap::ChanceWorst(solve_chance_worst(base, *threshold, *radius)),
            _ => return None,
        };
        SOLVED_MAPS.with(|c| {
            let mut c = c.borrow_mut();
            if c.len() >= SOLVED_MAPS_CAP {
                c.remove(0);
            }
            c.push((self.clone(), map));
        });
        Some(map)
    }

    /// The atoms of the law as `(location, mass)`: the cap `hi` of a capped
    /// [`Noise::CvarWorst`], `t⁺` of a [`Noise::ChanceWorst`] (when their mass is
    /// positive); none for the continuous laws. [`Noise::pdf`] is the density of
    /// the remaining, absolutely continuous part.
    pub fn atoms(&self) -> Vec<(f64, f64)> {
        match self.solved_map() {
            Some(AdversarialMap::CvarWorst(m)) if m.atom_mass > 0.0 => vec![(m.hi, m.atom_mass)],
            Some(AdversarialMap::ChanceWorst(m)) if m.mass > 0.0 => vec![(m.atom, m.mass)],
            _ => Vec::new(),
        }
    }

    /// Standard deviation of an adversarial law `T#P`, `D = T(W) − W`:
    /// `Var(T(W)) = Var(W) + E[D·(2(W − μ) + D)] − (E D)²`. Where `T` shifts by δ
    /// the term is `2δ E[(W − μ); ·] + δ² P(·)` (closed form through `G`:
    /// `E[(W − μ) 1{W ≤ x}] = (x − μ)F(x) − G(x)`); where it collapses onto a point
    /// `K` it is `∫ ((K − μ)² − (w − μ)²) f(w) dw` (adaptive Gauss–Legendre).
    pub(super) fn adversarial_std_dev(&self, base: &Noise) -> f64 {
        let sd = base.std_dev();
        let (Some(map), Some(mu)) = (self.solved_map(), base.mean()) else {
            return f64::NAN;
        };
        if !sd.is_finite() {
            return sd;
        }
        let g = |x: f64| base.integrated_cdf(x);
        let below = |x: f64| (x - mu) * base.cdf(x) - g(x);
        let density = base.density();
        let kinks = base.kinks();
        let collapse = |a: f64, b: f64, k: f64| {
            if b <= a {
                return 0.0;
            }
            let mut cuts = vec![a, b];
            cuts.extend(kinks.iter().copied().filter(|x| *x > a && *x < b));
            cuts.sort_by(f64::total_cmp);
            let f = |w: f64| ((k - mu).powi(2) - (w - mu).powi(2)) * density(w);
            adaptive_gauss_legendre(&f, &cuts, 1e-15).value
        };
        let extra = match map {
            AdversarialMap::CvarWorst(m) => {
                let mut e = 0.0;
                if m.cut > m.q {
                    let (first, mass) = if m.cut.is_finite() {
                        (below(m.cut) - below(m.q), base.interval_mass(m.q, m.cut))
                    } else {
                        (-below(m.q), base.sf(m.q))
                    };
                    e += 2.0 * m.delta * first + m.delta * m.delta * mass;
                }
                if m.hi.is_finite() {
                    e += collapse(m.cut, m.hi, m.hi);
                }
                e
            }
            AdversarialMap::ChanceWorst(m) => collapse(m.lo, m.threshold, m.atom),
        };
        let cost = map.cost();
        (sd * sd + extra - cost * cost).max(0.0).sqrt()
    }
}
