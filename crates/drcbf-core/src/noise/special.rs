//! Special functions and numerics: Φ, φ, erfc, the Student-t CDF, ln Γ, the
//! regularised incomplete beta, bisection and Gauss–Legendre quadrature.

use super::*;

/// From this many degrees of freedom on, the Student-t's normalising constant and
/// CDF come from their large-ν expansions: the difference `ln Γ((ν+1)/2) − ln Γ(ν/2)`
/// of two numbers near `(ν/2) ln(ν/2)` loses `log10(ν ln ν)` digits, and the
/// incomplete beta at `x = ν/(ν + t²)` rounds `x` to 1 (`sf(0.3)` of a ν = 1e20 law
/// was 0.5). The expansions are accurate to rounding there
/// (`noise::tests::student_t_matches_high_precision_values_at_any_dof`).
pub const STUDENT_T_LARGE_DOF: f64 = 1e5;

/// `ln[Γ((ν+1)/2) / (√(νπ) Γ(ν/2))]`, the log normalising constant of Student-t.
/// For ν ≥ [`STUDENT_T_LARGE_DOF`], with `z = ν/2`, the Stirling series
/// `ln Γ(z + ½) − ln Γ(z) = ½ ln z − 1/(8z) + 1/(192z³) + 1/(640z⁵) − 17/(14336z⁷)`,
/// so the constant is `−½ ln 2π` plus the series' tail (the Gaussian's at ν → ∞).
pub(super) fn student_t_ln_norm(dof: f64) -> f64 {
    if dof >= STUDENT_T_LARGE_DOF {
        let z = 0.5 * dof;
        let (z2, z3) = (z * z, z * z * z);
        let tail = -1.0 / (8.0 * z) + 1.0 / (192.0 * z3) + 1.0 / (640.0 * z3 * z2)
            - 17.0 / (14336.0 * z3 * z2 * z2);
        return -0.5 * (2.0 * std::f64::consts::PI).ln() + tail;
    }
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
///
/// For ν ≥ [`STUDENT_T_LARGE_DOF`], Fisher's expansion in 1/ν:
/// `F(t) = Φ(t) − φ(t) [(t³ + t)/(4ν) + (3t⁷ − 7t⁵ − 5t³ − 3t)/(96ν²)]`, its next
/// term about `2e-3 t¹²/ν³` of the tail; used where that is below the incomplete
/// beta's error (about `1e-16 ν ln ν`: |t| up to 4 at ν = 1e5, 21 at ν = 1e7, 100 at ν = 1e9, and
/// everywhere from ν = 1e12), the incomplete beta elsewhere. The tail `t < 0` is computed as such, so small tail
/// probabilities keep their digits.
pub fn student_t_cdf(t: f64, dof: f64) -> f64 {
    // Whichever errs less: the expansion's next term is about 2e-3 t¹²/ν³ of the
    // tail, the incomplete beta's ln Γ differences lose about 1e-16 ν ln ν.
    let t12 = (t * t).powi(6);
    if dof >= STUDENT_T_LARGE_DOF
        && t.is_finite()
        && (dof >= 1e12 || t12 < 5e-14 * dof.powi(4) * dof.ln())
    {
        let a = -t.abs();
        let (a2, a3) = (a * a, a * a * a);
        let p = (a3 + a) / (4.0 * dof)
            + (3.0 * a3 * a2 * a2 - 7.0 * a3 * a2 - 5.0 * a3 - 3.0 * a) / (96.0 * dof * dof);
        let tail = normal_cdf(a) - normal_pdf(a) * p;
        return if t > 0.0 { 1.0 - tail } else { tail };
    }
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
