//! The empirical CVaR kernel shared by every closed form.
//!
//! `CVaR_α(c) = min_η η + 1/(1−α) Σ_m p_m (c_m − η)₊` (Rockafellar–Uryasev). With
//! β = 1 − α, sort c descending and hand out probability mass until β is used up:
//! a sample fully inside gets dual weight `p_m/β`, the boundary sample gets the
//! remainder over β, the rest 0. Those weights are `π_m = ∂CVaR/∂c_m`; the boundary
//! value is the VaR η.
//!
//! Derivation and non-uniqueness: `docs/math.md#empirical-cvar`.

/// Mass comparisons within this tolerance count as "exactly used up": this is how
/// `(1−0.9)·10 = 0.9999999999999998` is recognised as k = 1.
pub(crate) const MASS_TOL: f64 = 1e-10;

/// Result of the kernel (π is written into the caller's buffer).
#[derive(Debug, Clone, Copy)]
pub(crate) struct CvarOut {
    pub value: f64,
    pub var: f64,
    /// η not unique (integral mass boundary) or π not unique (ties across the boundary).
    pub nonunique: bool,
}

/// Empirical CVaR of `vals` at tail mass `beta = 1 − α` with optional weights.
/// `pi` (length N) receives ∂CVaR/∂c_m; `pairs` is scratch. No allocation once
/// `pairs` has capacity N.
pub(crate) fn cvar_kernel(
    vals: &[f64],
    weights: Option<&[f64]>,
    beta: f64,
    pairs: &mut Vec<(f64, u32)>,
    pi: &mut [f64],
) -> CvarOut {
    pi.iter_mut().for_each(|p| *p = 0.0);
    pairs.clear();
    pairs.extend(vals.iter().enumerate().map(|(i, &v)| (v, i as u32)));
    let desc = |a: &(f64, u32), b: &(f64, u32)| b.0.total_cmp(&a.0);
    match weights {
        None => uniform(vals.len(), beta, pairs, pi, desc),
        Some(w) => weighted(w, beta, pairs, pi, desc),
    }
}

fn uniform(
    n: usize,
    beta: f64,
    pairs: &mut [(f64, u32)],
    pi: &mut [f64],
    desc: impl Fn(&(f64, u32), &(f64, u32)) -> std::cmp::Ordering,
) -> CvarOut {
    let k = beta * n as f64;
    let kr = k.round();
    let integral = (k - kr).abs() <= 1e-9 * kr.max(1.0);
    if k <= 1.0 || (integral && kr <= 1.0) {
        // The maximum: η = max, unique unless k is exactly 1 (then η ∈ [c_(2), c_(1)]).
        let (mut best, mut arg, mut ties) = (f64::NEG_INFINITY, 0usize, false);
        for &(v, i) in pairs.iter() {
            if v > best {
                best = v;
                arg = i as usize;
                ties = false;
            } else if v == best {
                ties = true;
            }
        }
        pi[arg] = 1.0;
        return CvarOut {
            value: best,
            var: best,
            nonunique: ties || (integral && n > 1),
        };
    }
    let (n_full, frac) = if integral {
        (kr as usize, 0.0)
    } else {
        (k.floor() as usize, k - k.floor())
    };
    // Position of the boundary sample in descending order.
    let j = if frac > 0.0 { n_full } else { n_full - 1 }.min(n - 1);
    pairs.select_nth_unstable_by(j, desc);
    let w = 1.0 / k;
    let mut value = 0.0;
    let mut upper_min = f64::INFINITY;
    for &(v, i) in &pairs[..j] {
        pi[i as usize] = w;
        value += v;
        upper_min = upper_min.min(v);
    }
    value *= w;
    let (eta, ie) = pairs[j];
    let wj = if frac > 0.0 { frac / k } else { w };
    pi[ie as usize] = wj;
    value += wj * eta;
    let lower_max = pairs[j + 1..]
        .iter()
        .fold(f64::NEG_INFINITY, |m, p| m.max(p.0));
    let ties = lower_max == eta || (frac > 0.0 && upper_min == eta);
    CvarOut {
        value,
        var: eta,
        nonunique: ties || integral,
    }
}

fn weighted(
    w: &[f64],
    beta: f64,
    pairs: &mut [(f64, u32)],
    pi: &mut [f64],
    desc: impl Fn(&(f64, u32), &(f64, u32)) -> std::cmp::Ordering,
) -> CvarOut {
    pairs.sort_unstable_by(desc);
    let mut rem = beta;
    let mut value = 0.0;
    let mut boundary = pairs.len() - 1;
    let mut exact = false;
    let mut partial = false;
    for (t, &(v, i)) in pairs.iter().enumerate() {
        let p = w[i as usize];
        if p >= rem - MASS_TOL {
            exact = (p - rem).abs() <= MASS_TOL;
            partial = !exact;
            pi[i as usize] = rem / beta;
            value += rem * v;
            boundary = t;
            break;
        }
        pi[i as usize] = p / beta;
        value += p * v;
        rem -= p;
    }
    value /= beta;
    let eta = pairs[boundary].0;
    let below_tie = pairs[boundary + 1..].iter().any(|q| q.0 == eta);
    let above_tie = partial && pairs[..boundary].iter().any(|q| q.0 == eta);
    CvarOut {
        value,
        var: eta,
        nonunique: below_tie || above_tie || (exact && boundary + 1 < pairs.len()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The Rockafellar–Uryasev objective is piecewise linear in η with kinks at the
    /// samples, so its minimum over the sample values is the CVaR.
    fn brute(c: &[f64], p: &[f64], beta: f64) -> f64 {
        c.iter()
            .map(|&eta| {
                eta + c
                    .iter()
                    .zip(p)
                    .map(|(&x, &w)| w * (x - eta).max(0.0))
                    .sum::<f64>()
                    / beta
            })
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn kernel_matches_brute_force_minimisation() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut pairs = Vec::new();
        for i in 0..500 {
            let n = 1 + i % 23;
            let c: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
            let beta = if i % 4 == 0 {
                0.1
            } else {
                rng.random_range(0.01..0.99)
            };
            let raw: Vec<f64> = (0..n).map(|_| rng.random_range(0.1..1.0)).collect();
            let s: f64 = raw.iter().sum();
            let weighted: Vec<f64> = raw.iter().map(|x| x / s).collect();
            let uniform = vec![1.0 / n as f64; n];
            for (w, p) in [(None, &uniform), (Some(weighted.as_slice()), &weighted)] {
                let mut pi = vec![0.0; n];
                let out = cvar_kernel(&c, w, beta, &mut pairs, &mut pi);
                let reference = brute(&c, p, beta);
                assert!(
                    (out.value - reference).abs() < 1e-10,
                    "case {i}: {} vs {reference}",
                    out.value
                );
                assert!((pi.iter().sum::<f64>() - 1.0).abs() < 1e-9);
                // π is a probability vector with π_m ≤ p_m/β.
                for (q, pm) in pi.iter().zip(p.iter()) {
                    assert!(*q >= 0.0 && *q <= pm / beta + 1e-9);
                }
            }
        }
    }

    #[test]
    fn integral_tail_mass_is_recognised() {
        // (1 − 0.9)·10 = 0.9999999999999998 → k = 1: the maximum, η not unique.
        let c: Vec<f64> = (0..10).map(f64::from).collect();
        let mut pi = vec![0.0; 10];
        let out = cvar_kernel(&c, None, 1.0 - 0.9, &mut Vec::new(), &mut pi);
        assert_eq!(out.value, 9.0);
        assert!(out.nonunique);
        assert_eq!(pi[9], 1.0);
    }
}
