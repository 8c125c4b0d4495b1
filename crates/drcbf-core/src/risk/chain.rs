//! [`chain_rule`]: state gradients and Hessians of a risk value from the
//! per-sample ones.

use nalgebra::{DMatrix, DVector};

use super::RiskError;

/// Chain rule through the sensitivities: `∇R = Σ_m π_m ∇c_m` and, when per-sample
/// Hessians are given, `∇²R = Σ_m π_m ∇²c_m` (exact almost everywhere for the LP
/// measures, whose π is locally constant). The support and radius
/// terms (`d_support_hi ∇c_hi + d_radius ∇(σε)`) are left to the caller.
///
/// `grads\[m\]` is `∇_x c_m` (all of one dimension n); `hessians\[m\]` is `∇²_x c_m`
/// (n × n).
pub fn chain_rule(
    pi: &[f64],
    grads: &[DVector<f64>],
    hessians: Option<&[DMatrix<f64>]>,
) -> Result<(DVector<f64>, Option<DMatrix<f64>>), RiskError> {
    if pi.is_empty() {
        return Err(RiskError::Empty);
    }
    if grads.len() != pi.len() {
        return Err(RiskError::LengthMismatch {
            name: "grads",
            expected: pi.len(),
            got: grads.len(),
        });
    }
    let dim = grads[0].len();
    let mut g = DVector::zeros(dim);
    for (gm, &w) in grads.iter().zip(pi) {
        if gm.len() != dim {
            return Err(RiskError::LengthMismatch {
                name: "gradient dimension",
                expected: dim,
                got: gm.len(),
            });
        }
        g.axpy(w, gm, 1.0);
    }
    let h = match hessians {
        None => None,
        Some(hs) => {
            if hs.len() != pi.len() {
                return Err(RiskError::LengthMismatch {
                    name: "hessians",
                    expected: pi.len(),
                    got: hs.len(),
                });
            }
            let mut h = DMatrix::zeros(dim, dim);
            for (hm, &w) in hs.iter().zip(pi) {
                if hm.shape() != (dim, dim) {
                    return Err(RiskError::LengthMismatch {
                        name: "hessian dimension",
                        expected: dim * dim,
                        got: hm.len(),
                    });
                }
                h += hm * w;
            }
            Some(h)
        }
    };
    Ok((g, h))
}
