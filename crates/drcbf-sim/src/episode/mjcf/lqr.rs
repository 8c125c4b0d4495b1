//! The `lqr` nominal of an MJCF robot: a linear-quadratic regulator about the
//! equilibrium `x* = (q_target, 0)` of the derived model, for robots a joint-space PD
//! cannot hold (an inverted pendulum: one actuator, an unstable pole).
//!
//! * `u*` is the least-squares input that holds `x*`: `u* = G_q̈⁺ (−f_q̈(x*))`;
//! * the linearisation is `A = ∂f/∂x (x*) + ∂(g(x) u*)/∂x (x*)` (the second term by
//!   central differences of `g`, zero when `u* = 0`), `B = g(x*)`;
//! * discretised at the control period `Δt` to second order
//!   (`A_d = I + AΔt + A²Δt²/2`, `B_d = (IΔt + AΔt²/2) B`);
//! * `K = (R + B_dᵀ P B_d)⁻¹ B_dᵀ P A_d` with `P` the fixed point of the discrete
//!   Riccati iteration, `Q = diag(kp on qpos, kd on qvel)`, `R = I`;
//! * `u = u* − K (x − x*)`, then clamped to the input bounds by the caller.
//!
//! Hinges and slides only (`qpos` differences are then plain differences).

use nalgebra::{DMatrix, DVector};

use drcbf_core::dynamics::ControlAffine;

use crate::mjcf::MjcfModel;

/// Most Riccati iterations before the regulator is refused as not converging.
const MAX_ITERATIONS: usize = 200_000;

/// The regulator: its equilibrium, the input holding it and the gain.
pub(crate) struct Regulator {
    x_star: DVector<f64>,
    u_star: DVector<f64>,
    k: DMatrix<f64>,
}

impl Regulator {
    /// The regulator of `model` about `(q_target, 0)` at the control period `dt`,
    /// with state weights `kp` (positions) and `kd` (velocities).
    ///
    /// # Errors
    /// A message when the model has a ball or free joint, the weights are not > 0, or
    /// the Riccati iteration does not converge (the linearisation is not
    /// stabilisable from the actuators).
    pub(crate) fn new(
        model: &MjcfModel,
        q_target: &[f64],
        dt: f64,
        kp: f64,
        kd: f64,
    ) -> Result<Self, String> {
        let (nq, nv) = (model.qpos_dim(), model.dofs());
        let name = model.source_name();
        if nq != nv {
            return Err(format!(
                "the lqr nominal needs hinges and slides only; {name} has a ball or free joint"
            ));
        }
        if !(kp > 0.0 && kd > 0.0) {
            return Err(format!(
                "the lqr nominal weighs the state by mjcf.kp = {kp} and mjcf.kd = {kd}: both must be > 0"
            ));
        }
        let n = nq + nv;
        let mut x_star = DVector::zeros(n);
        x_star.as_mut_slice()[..nq].copy_from_slice(q_target);
        let f = model.f(&x_star);
        let g = model.g(&x_star);
        let m = g.ncols();
        let g_acc = g.rows(nq, nv).into_owned();
        let f_acc = f.rows(nq, nv).into_owned();
        let u_star = g_acc
            .pseudo_inverse(1e-9)
            .map(|p| -(p * f_acc))
            .unwrap_or_else(|_| DVector::zeros(m));
        let mut a = model.jac_f(&x_star);
        if u_star.amax() > 0.0 {
            for j in 0..n {
                let h = crate::mjcf::fd_step(x_star[j]);
                let (mut xp, mut xm) = (x_star.clone(), x_star.clone());
                xp[j] += h;
                xm[j] -= h;
                let col = (model.g(&xp) * &u_star - model.g(&xm) * &u_star) / (2.0 * h);
                let mut c = a.column_mut(j);
                c += &col;
            }
        }
        let eye = DMatrix::<f64>::identity(n, n);
        let ad = &eye + &a * dt + &a * &a * (0.5 * dt * dt);
        let bd = (&eye * dt + &a * (0.5 * dt * dt)) * &g;
        let q = DMatrix::from_diagonal(&DVector::from_fn(n, |i, _| if i < nq { kp } else { kd }));
        let r = DMatrix::<f64>::identity(m, m);
        let mut p = q.clone();
        for _ in 0..MAX_ITERATIONS {
            let s = &r + bd.transpose() * &p * &bd;
            let Some(s_inv) = s.try_inverse() else {
                break;
            };
            let k = s_inv * bd.transpose() * &p * &ad;
            let next = &q + ad.transpose() * &p * (&ad - &bd * &k);
            let change = (&next - &p).amax();
            p = next;
            if !p.iter().all(|v| v.is_finite()) {
                break;
            }
            if change <= 1e-10 * (1.0 + p.amax()) {
                return Ok(Self { x_star, u_star, k });
            }
        }
        Err(format!(
            "the lqr nominal's Riccati iteration does not converge for {name} about q_target = {q_target:?}: its linearisation is not stabilisable from the actuators"
        ))
    }

    /// `u* − K (x − x*)` into `out` (unclamped).
    pub(crate) fn control(&self, x: &[f64], out: &mut DVector<f64>) {
        let dx = DVector::from_fn(x.len(), |i, _| x[i] - self.x_star[i]);
        *out = &self.u_star - &self.k * dx;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(file: &str) -> MjcfModel {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../models")
            .join(file);
        MjcfModel::from_path(path.to_str().expect("utf-8 path")).expect("model")
    }

    #[test]
    fn the_gain_solves_the_discrete_riccati_equation_and_stabilises() {
        // The point mass (two double integrators, m = 1 kg, gear 1): with Δt, Q and
        // R = I the gain must satisfy P = Q + AᵀP(A − BK), K = (R + BᵀPB)⁻¹BᵀPA, and
        // A − BK must have its eigenvalues inside the unit circle.
        let m = model("point_mass.xml");
        let (dt, kp, kd) = (0.01, 4.0, 1.0);
        let reg = Regulator::new(&m, &[0.3, -0.2], dt, kp, kd).expect("regulator");
        let x = DVector::from_vec(vec![0.3, -0.2, 0.0, 0.0]);
        let a = m.jac_f(&x);
        let g = m.g(&x);
        let n = 4;
        let eye = DMatrix::<f64>::identity(n, n);
        let ad = &eye + &a * dt + &a * &a * (0.5 * dt * dt);
        let bd = (&eye * dt + &a * (0.5 * dt * dt)) * &g;
        let closed = &ad - &bd * &reg.k;
        let radius = closed
            .complex_eigenvalues()
            .iter()
            .map(|l| l.norm())
            .fold(0.0, f64::max);
        assert!(radius < 1.0, "spectral radius {radius}");
        // The same gain from the other fixed point: K = (R + BᵀPB)⁻¹BᵀPA with P from
        // 5 000 more iterations of the Riccati map started at Q.
        let q = DMatrix::from_diagonal(&DVector::from_vec(vec![kp, kp, kd, kd]));
        let r = DMatrix::<f64>::identity(2, 2);
        let mut p = q.clone();
        for _ in 0..20_000 {
            let s = (&r + bd.transpose() * &p * &bd)
                .try_inverse()
                .expect("inverse");
            let k = s * bd.transpose() * &p * &ad;
            p = &q + ad.transpose() * &p * (&ad - &bd * &k);
        }
        let s = (&r + bd.transpose() * &p * &bd)
            .try_inverse()
            .expect("inverse");
        let k = s * bd.transpose() * &p * &ad;
        assert!((&k - &reg.k).amax() < 1e-6 * k.amax(), "{k} vs {}", reg.k);
        // The regulated point goes to q_target: u = −K(x − x*) with u* = 0.
        let mut out = DVector::zeros(2);
        reg.control(&[0.3, -0.2, 0.0, 0.0], &mut out);
        assert!(out.amax() < 1e-12, "{out}");
        reg.control(&[0.4, -0.2, 0.0, 0.0], &mut out);
        assert!(out[0] < 0.0 && out[1].abs() < 1e-12, "{out}");
    }

    #[test]
    fn bad_weights_and_free_joints_are_refused() {
        let m = model("point_mass.xml");
        let e = Regulator::new(&m, &[0.0, 0.0], 0.01, 0.0, 1.0)
            .err()
            .expect("kp = 0");
        assert!(e.contains("mjcf.kp"), "{e}");
        let quad = model("quadrotor.xml");
        let e = Regulator::new(&quad, &[0.0; 7], 0.01, 1.0, 1.0)
            .err()
            .expect("free joint");
        assert!(e.contains("ball or free joint"), "{e}");
    }
}
