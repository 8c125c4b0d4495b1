//! Bounds on the planar W1 between a law with i.i.d. coordinates and the
//! empirical law of 2-D samples (ground metric ‖·‖₂, the uncertain centre's
//! ball): the premise `W1(P, P̂_N) ≤ ε` has no closed form in the plane, so it is
//! *decided* by a lower and an upper bound and left *undecided* between them.
//!
//! **Lower bound.** For a unit direction u, `|u·(x − y)| ≤ ‖x − y‖₂`, so the 1-D
//! W1 of the projections is at most the planar one: the coordinate axes (whose
//! projection of P is the coordinate law itself, exact by [`super::w1_to_empirical`])
//! and, for a Gaussian law, the diagonals (`(x ± y)/√2` is Gaussian again).
//!
//! **Upper bound.** Any coupling bounds W1. Cut P into `m₁ × m₂` cells of equal
//! mass by the coordinates' quantile levels (`U₁, U₂` uniform, `X_i = Q(U_i)`),
//! and send each cell to the point of its two level midpoints' quantiles: that
//! grid law Q has `m₁m₂` equal atoms, and
//!
//! ```text
//!   W1(P, Q) ≤ E|X₁ − c₁| + E|X₂ − c₂| = D(m₁) + D(m₂),
//!   D(m) = Σ_i ∫_{i/m}^{(i+1)/m} |Q(u) − Q((i + ½)/m)| du,
//! ```
//!
//! exact through the partial first moment `M(u) = ∫_0^u Q = Q(u)·u − G(Q(u))`
//! (valid with atoms too). With `m₁m₂ = kN`, `W1(Q, P̂_N)` is an assignment
//! between the grid's atoms and the samples repeated k times (equal masses:
//! Birkhoff), solved exactly ([`assignment`]). Then
//! `W1(P, P̂) ≤ D(m₁) + D(m₂) + W1(Q, P̂)`. The assignment is O((kN)³): above
//! [`UPPER_MAX_ATOMS`] atoms the upper bound is not computed (∞, so the premise
//! can only fail or stay undecided).

use super::w1_to_empirical;
use crate::noise::Noise;

/// The largest grid (`kN` atoms) the upper bound's assignment is solved for.
pub const UPPER_MAX_ATOMS: usize = 128;

/// Lower and upper bounds on the planar W1 ([`w1_bounds_iid2`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarW1 {
    /// A valid lower bound (NaN for no samples).
    pub lower: f64,
    /// A valid upper bound (∞ when not computed).
    pub upper: f64,
}

/// `D(m)` of the module docs: the mean distance from the law to the midpoint
/// quantiles of `m` equal-mass bins.
pub fn quantisation_cost(law: &Noise, m: usize) -> f64 {
    let mean = law.mean().unwrap_or(f64::NAN);
    // M(u) = Q(u) u − G(Q(u)); M(0) = 0, M(1) = E X.
    let partial = |u: f64| -> f64 {
        if u <= 0.0 {
            0.0
        } else if u >= 1.0 {
            mean
        } else {
            let q = law.quantile(u);
            q * u - law.integrated_cdf(q)
        }
    };
    let mut total = 0.0;
    for i in 0..m {
        let (a, b) = (i as f64 / m as f64, (i + 1) as f64 / m as f64);
        let mid = 0.5 * (a + b);
        let c = law.quantile(mid);
        let (ma, mm, mb) = (partial(a), partial(mid), partial(b));
        // Q ≤ c on [a, mid], ≥ c on [mid, b].
        let left = (c * (mid - a) - (mm - ma)).max(0.0);
        let right = ((mb - mm) - c * (b - mid)).max(0.0);
        total += left + right;
    }
    total
}

/// The most balanced `m₁ × m₂ = kN` grid with `kN ≤ UPPER_MAX_ATOMS`, or `None`.
fn grid(n: usize) -> Option<(usize, usize, usize)> {
    let mut best: Option<(usize, usize, usize)> = None;
    for k in 1..=8 {
        let atoms = k * n;
        if atoms > UPPER_MAX_ATOMS {
            break;
        }
        let m1 = (1..=atoms)
            .take_while(|d| d * d <= atoms)
            .filter(|d| atoms.is_multiple_of(*d))
            .last()
            .unwrap_or(1);
        let m2 = atoms / m1;
        // Prefer the grid whose coarser side (m₁ ≤ m₂) is finest.
        if best.is_none_or(|(b1, b2, _)| m1 > b1 || (m1 == b1 && m2 < b2)) {
            best = Some((m1, m2, k));
        }
    }
    best
}

/// Bounds on `W1(P ⊗ P, P̂_N)` in the plane for `samples` (row-major pairs)
/// and `law` the law of each coordinate (module docs).
pub fn w1_bounds_iid2(law: &Noise, samples: &[f64]) -> PlanarW1 {
    let n = samples.len() / 2;
    if n == 0 || !samples.len().is_multiple_of(2) || samples.iter().any(|v| !v.is_finite()) {
        return PlanarW1 {
            lower: f64::NAN,
            upper: f64::INFINITY,
        };
    }
    let mut scratch = Vec::with_capacity(n);
    let coord = |i: usize| -> Vec<f64> { samples.chunks_exact(2).map(|p| p[i]).collect() };
    let mut lower = f64::max(
        w1_to_empirical(law, &coord(0), &mut scratch),
        w1_to_empirical(law, &coord(1), &mut scratch),
    );
    if let Noise::Gaussian { mean, std } = *law {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        for (sign, m) in [(1.0, mean * 2.0 * s), (-1.0, 0.0)] {
            let proj: Vec<f64> = samples
                .chunks_exact(2)
                .map(|p| s * (p[0] + sign * p[1]))
                .collect();
            let diag = Noise::Gaussian { mean: m, std };
            lower = lower.max(w1_to_empirical(&diag, &proj, &mut scratch));
        }
    }
    let upper = match grid(n) {
        None => f64::INFINITY,
        Some((m1, m2, k)) => {
            let atoms: Vec<[f64; 2]> = (0..m1)
                .flat_map(|i| {
                    let x = law.quantile((i as f64 + 0.5) / m1 as f64);
                    (0..m2).map(move |j| (x, j))
                })
                .map(|(x, j)| [x, law.quantile((j as f64 + 0.5) / m2 as f64)])
                .collect();
            let targets: Vec<[f64; 2]> = samples
                .chunks_exact(2)
                .flat_map(|p| std::iter::repeat_n([p[0], p[1]], k))
                .collect();
            let size = atoms.len();
            let cost = |r: usize, c: usize| {
                let (a, b) = (atoms[r], targets[c]);
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
            };
            let matched = assignment(size, &cost);
            quantisation_cost(law, m1) + quantisation_cost(law, m2) + matched / size as f64
        }
    };
    PlanarW1 { lower, upper }
}

/// The least total cost of a perfect matching of an `n × n` cost matrix
/// (Hungarian method with potentials, O(n³)).
pub fn assignment(n: usize, cost: &dyn Fn(usize, usize) -> f64) -> f64 {
    // 1-based: row p[j] is matched to column j; u, v the potentials.
    let inf = f64::INFINITY;
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; n + 1];
    let mut p = vec![0usize; n + 1];
    let mut way = vec![0usize; n + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![inf; n + 1];
        let mut used = vec![false; n + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = inf;
            let mut j1 = 0;
            for j in 1..=n {
                if !used[j] {
                    let cur = cost(i0 - 1, j - 1) - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=n {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    (1..=n).map(|j| cost(p[j] - 1, j - 1)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Every permutation of a small matrix: the assignment is the least.
    #[test]
    fn assignment_is_the_least_over_all_permutations() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        use rand::Rng;
        for _ in 0..50 {
            let n = 5;
            let c: Vec<f64> = (0..n * n).map(|_| rng.random_range(0.0..1.0)).collect();
            let cost = |r: usize, k: usize| c[r * n + k];
            let mut best = f64::INFINITY;
            let mut perm: Vec<usize> = (0..n).collect();
            permute(&mut perm, 0, &mut |p| {
                best = best.min(p.iter().enumerate().map(|(r, &k)| cost(r, k)).sum());
            });
            assert!((assignment(n, &cost) - best).abs() < 1e-12);
        }
    }

    fn permute(v: &mut Vec<usize>, k: usize, f: &mut dyn FnMut(&[usize])) {
        if k == v.len() {
            f(v);
            return;
        }
        for i in k..v.len() {
            v.swap(k, i);
            permute(v, k + 1, f);
            v.swap(k, i);
        }
    }

    /// The quantisation cost against quadrature of |Q(u) − c| and → 0 as m grows.
    #[test]
    fn quantisation_cost_is_exact_and_vanishes() {
        let law = Noise::Laplace {
            mean: 0.1,
            scale: 0.2,
        };
        for m in [1usize, 4, 10] {
            let exact = quantisation_cost(&law, m);
            let steps = 200_000;
            let mut quad = 0.0;
            for s in 0..steps {
                let u = (s as f64 + 0.5) / steps as f64;
                let i = ((u * m as f64) as usize).min(m - 1);
                let c = law.quantile((i as f64 + 0.5) / m as f64);
                quad += (law.quantile(u) - c).abs() / steps as f64;
            }
            assert!((exact - quad).abs() < 2e-4, "m {m}: {exact} vs {quad}");
        }
        assert!(quantisation_cost(&law, 40) < 0.1 * quantisation_cost(&law, 1));
    }

    /// Lower ≤ upper, and the two bracket a Monte-Carlo-free reference: for
    /// samples drawn from a law shifted by (d, 0) the planar W1 is at least d − the
    /// samples' own W1, so a large shift fails the lower bound, and samples of the
    /// law itself get an upper bound of the order of the empirical W1.
    #[test]
    fn the_bounds_bracket_and_decide() {
        let law = Noise::Gaussian {
            mean: 0.0,
            std: 0.1,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let n = 100;
        let mut w = vec![0.0; 2 * n];
        law.fill(&mut rng, &mut w);
        let b = w1_bounds_iid2(&law, &w);
        assert!(b.lower <= b.upper, "{b:?}");
        assert!(b.upper < 0.12, "{b:?}");
        // Shifted by 0.3 in x: the x-marginal alone is ≈ 0.3 away.
        let shifted: Vec<f64> = w.chunks_exact(2).flat_map(|p| [p[0] + 0.3, p[1]]).collect();
        let s = w1_bounds_iid2(&law, &shifted);
        assert!(s.lower > 0.25 && s.lower <= s.upper, "{s:?}");
        // Too many samples for the assignment: no upper bound.
        let mut big = vec![0.0; 2 * 200];
        law.fill(&mut rng, &mut big);
        assert_eq!(w1_bounds_iid2(&law, &big).upper, f64::INFINITY);
    }
}
