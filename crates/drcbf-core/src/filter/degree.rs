//! The relative degree of a barrier under a model, from its Lie derivatives.
//!
//! The test and the conditions it selects: `docs/math.md#barrier-conditions`.

use nalgebra::{DMatrix, DVector};

use super::config::{invalid, FilterError};
use crate::barrier::Barrier;
use crate::dynamics::ControlAffine;

/// Probe states of the relative-degree test: deterministic, generic (no entry is
/// 0, no two equal), so a Lie derivative that is not structurally zero is not zero
/// at all of them.
fn probe_states(n: usize) -> impl Iterator<Item = DVector<f64>> {
    (0..4).map(move |k| {
        DVector::from_iterator(
            n,
            (0..n).map(|i| 0.37 + 0.61 * (1.3 * (i + 1) as f64 + 2.1 * k as f64).sin()),
        )
    })
}

/// The relative degree of `b` under `model`: 1 when `L_g h = ∇h·g` is non-zero at
/// some probe state, 2 when it vanishes there but `L_g ψ` (`ψ = L_f h + h`) does
/// not; an error otherwise (the filters handle degrees 1 and 2).
pub(super) fn relative_degree(
    model: &(dyn ControlAffine + Send + Sync),
    b: &dyn Barrier,
) -> Result<u8, FilterError> {
    let n = model.state_dim();
    let m = model.input_dim();
    let w = vec![0.0; b.noise_dim()];
    let (mut f, mut g, mut jf) = (
        DVector::zeros(n),
        DMatrix::zeros(n, m),
        DMatrix::zeros(n, n),
    );
    let (mut grad, mut hess) = (vec![0.0; n], vec![0.0; n * n]);
    let nonzero = |v: &DVector<f64>, g: &DMatrix<f64>| {
        let lg = g.transpose() * v;
        let scale = v.amax() * g.amax();
        lg.amax() > 1e-9 * scale && scale > 0.0
    };
    let mut first = false;
    let mut second = false;
    for x in probe_states(n) {
        model.eval_into(&x, &mut f, &mut g, &mut jf);
        b.gradient(x.as_slice(), &w, &mut grad);
        b.hessian(x.as_slice(), &w, &mut hess);
        let dh = DVector::from_column_slice(&grad);
        first |= nonzero(&dh, &g);
        let h2 = DMatrix::from_row_slice(n, n, &hess);
        let dpsi = &h2 * &f + jf.transpose() * &dh + &dh;
        second |= nonzero(&dpsi, &g);
    }
    match (first, second) {
        (true, _) => Ok(1),
        (false, true) => Ok(2),
        (false, false) => Err(invalid(
            "obstacle",
            b.name(),
            "the input enters neither ∇h·g nor ∇(L_f h)·g at the probe states: relative degree > 2 (or h constant) is not supported",
        )),
    }
}
