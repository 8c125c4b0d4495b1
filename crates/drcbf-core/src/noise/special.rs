//! Special functions and numerics: Φ, φ, erfc, the Student-t CDF, ln Γ, the
//! regularised incomplete beta, bisection and Gauss–Legendre quadrature.

use super::*;

/// `ln[Γ((ν+1)/2) / (√(νπ) Γ(ν/2))]`, the log normalising constant of Student-t.
pub(super) fn student_t_ln_norm(dof: f64) -> f64 {
    ln_gamma(0.5 * (dof + 1.0)) - ln_gamma(0.5 * dof) - 0.5 * (dof * std::f64::consts::PI).ln()
}

/// Standard normal density φ(z).
pub fn normal_pdf(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// Smallest `t` (to the last few ulps) with `g(t) ≥ target`, `g`
/// non-decreasing; `[a, b]` is the starting bracket, widened by doubling.
pub(super) fn bisect_increasing<G: Fn(f64) -> f64>(g: G, target: f64, a: f64, b: f64) -> f64 {
    let (mut lo, mut hi) = (a, b);
    let mut w = (b - a).abs().max(1e-300);
    for _ in 0..2_000 {
        if g(lo) < target {
            break;
        }
        lo -= w;
        w *= 2.0;
    }
    let mut w = (b - a).abs().max(1e-300);
    for _ in 0..2_000 {
        if g(hi) >= target {
            break;
        }
        hi += w;
        w *= 2.0;
    }
    for _ in 0..2_200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if g(mid) >= target {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    0.5 * (lo + hi)
}

/// 10-point Gauss–Legendre nodes (positive half) and weights on [−1, 1].
pub(super) const GL10_X: [f64; 5] = [
    0.148_874_338_981_631_2,
    0.433_395_394_129_247_2,
    0.679_409_568_299_024_4,
    0.865_063_366_688_984_5,
    0.973_906_528_517_171_7,
];

pub(super) const GL10_W: [f64; 5] = [
    0.295_524_224_714_752_9,
    0.269_266_719_309_996_4,
    0.219_086_362_515_982,
    0.149_451_349_150_580_6,
    0.066_671_344_308_688_1,
];

/// 10-point Gauss–Legendre rule on `[a, b]` (exact for degree ≤ 19).
pub(super) fn gauss_legendre<F: Fn(f64) -> f64>(f: &F, a: f64, b: f64) -> f64 {
    let (m, h) = (0.5 * (a + b), 0.5 * (b - a));
    let mut s = 0.0;
    for (x, w) in GL10_X.iter().zip(GL10_W.iter()) {
        s += w * (f(m - h * x) + f(m + h * x));
    }
    s * h
}

/// Adaptive bisection with 10-point Gauss–Legendre over the pieces between
/// consecutive `cuts`: a panel is accepted when its one-rule and two-half-rule
/// values agree to its share of `tol` (halved at each bisection; the initial
/// pieces share `tol` by length) or to 1e-14 relative.
pub(super) fn adaptive_gauss_legendre<F: Fn(f64) -> f64>(
    f: &F,
    cuts: &[f64],
    tol: f64,
) -> Quadrature {
    const MAX_DEPTH: u32 = 48;
    const MAX_PANELS: usize = 20_000;
    let total = match (cuts.first(), cuts.last()) {
        (Some(a), Some(b)) if b > a => b - a,
        _ => {
            return Quadrature {
                value: 0.0,
                error: 0.0,
                converged: true,
            }
        }
    };
    let mut out = Quadrature {
        value: 0.0,
        error: 0.0,
        converged: true,
    };
    let mut stack: Vec<(f64, f64, f64, f64, u32)> = cuts
        .windows(2)
        .filter(|w| w[1] > w[0])
        .map(|w| {
            (
                w[0],
                w[1],
                gauss_legendre(f, w[0], w[1]),
                tol * (w[1] - w[0]) / total,
                0,
            )
        })
        .collect();
    let mut panels = 0usize;
    while let Some((a, b, coarse, t, depth)) = stack.pop() {
        let m = 0.5 * (a + b);
        let (l, r) = (gauss_legendre(f, a, m), gauss_legendre(f, m, b));
        let fine = l + r;
        let diff = (fine - coarse).abs();
        panels += 1;
        let capped = depth >= MAX_DEPTH || panels >= MAX_PANELS || m <= a || m >= b;
        if diff <= t || diff <= 1e-14 * fine.abs() || capped {
            if capped && diff > t && diff > 1e-14 * fine.abs() {
                out.converged = false;
            }
            out.value += fine;
            out.error += diff;
        } else {
            stack.push((a, m, l, 0.5 * t, depth + 1));
            stack.push((m, b, r, 0.5 * t, depth + 1));
        }
    }
    out
}

/// Standard normal CDF Φ(z) via `erfc`.
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * erfc(-z / std::f64::consts::SQRT_2)
}

/// Complementary error function (libm's, accurate to about 1 ulp).
pub fn erfc(x: f64) -> f64 {
    libm::erfc(x)
}

/// Student-t CDF with ν degrees of freedom, through the regularised incomplete beta
/// (statrs'); NaN for a NaN `t` or a `dof` that is not > 0.
pub fn student_t_cdf(t: f64, dof: f64) -> f64 {
    let x = dof / (dof + t * t);
    let tail = 0.5 * reg_inc_beta(0.5 * dof, 0.5, x);
    if t > 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// ln Γ(x) (statrs' Lanczos approximation, about 1e-15 relative).
pub(super) fn ln_gamma(x: f64) -> f64 {
    statrs::function::gamma::ln_gamma(x)
}

/// Regularised incomplete beta `I_x(a, b)` (statrs'), NaN outside its domain
/// rather than statrs' panic.
pub(super) fn reg_inc_beta(a: f64, b: f64, x: f64) -> f64 {
    statrs::function::beta::checked_beta_reg(a, b, x).unwrap_or(f64::NAN)
}
