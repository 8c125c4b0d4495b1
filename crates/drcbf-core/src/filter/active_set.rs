//! An exact active-set solver for the small, strictly convex QPs of the filters.
//!
//! ```text
//! minimise   ½ zᵀ D z + qᵀ z      D = diag(d), every d_j > 0
//! subject to A z ≤ b              (m rows, n variables, both small)
//! ```
//!
//! With `x = D^{1/2} z + D^{-1/2} q` the problem is the least-distance program
//! `min ½‖x‖²  s.t.  G x ≤ h`, `G = A D^{-1/2}`, `h = b + A D^{-1} q`: the same
//! rows (`G x − h = A z − b`) with the same multipliers. Lawson & Hanson (*Solving
//! Least Squares Problems*, 1974, ch. 23) reduce it to a non-negative least-squares
//! problem in the multipliers,
//!
//! ```text
//! min_{u ≥ 0} ‖M u − e‖,   M = [ −Gᵀ ; −hᵀ ]  ((n+1) × m),   e = e_{n+1},
//! ```
//!
//! solved by their active-set NNLS algorithm, which terminates in finitely many
//! steps. With `r = M u − e`: if `r_{n+1} < 0` then `x = −r_{1:n} / r_{n+1}` and the
//! multipliers are `u / (−r_{n+1})`; `r = 0` makes `u` a Farkas certificate of
//! infeasibility (`Aᵀu = 0`, `bᵀu < 0`).
//!
//! Rows are normalised and `h` is scaled so the solution has norm ≈ 1 (the
//! reduction loses digits when `‖x‖` is large). Every answer is checked against the
//! KKT conditions of the original data, or the certificate against its
//! definition; an answer that fails its check is not returned, and the caller
//! solves the QP with Clarabel instead. Because the QP is strictly convex, a point
//! passing the KKT check is its unique solution (to the tolerance).

/// Relative tolerance of the KKT and certificate checks.
const CHECK_TOL: f64 = 1e-9;

/// What the active-set solver concluded.
#[derive(Debug, Clone, PartialEq)]
pub enum ActiveSetOutcome {
    /// The solution and the row multipliers, KKT-checked.
    Solved {
        /// Primal solution `z`.
        z: Vec<f64>,
        /// Multipliers `y ≥ 0` of the rows.
        y: Vec<f64>,
    },
    /// A checked Farkas certificate: no `z` satisfies the rows.
    Infeasible,
}

/// Workspace of the solver for problems up to a fixed size (no allocation per
/// solve except the returned vectors).
#[derive(Debug, Clone)]
pub struct ActiveSetQp {
    n: usize,
    m: usize,
    /// `M` column-major, `(n+1) × m`.
    mat: Vec<f64>,
    /// Row norms `ν_i` of `G` (0 for an empty row).
    row_norm: Vec<f64>,
    u: Vec<f64>,
    z_ls: Vec<f64>,
    passive: Vec<usize>,
    in_passive: Vec<bool>,
    blocked: Vec<bool>,
    resid: Vec<f64>,
    w: Vec<f64>,
    /// QR workspace: `(n+1) × (n+1)` and the right-hand side.
    qr: Vec<f64>,
    rhs: Vec<f64>,
    /// The last answer of [`ActiveSetQp::solve_in_place`]: `z` and the multipliers
    /// (or the Farkas certificate).
    z_out: Vec<f64>,
    y_out: Vec<f64>,
    iterations: u32,
}

/// What [`ActiveSetQp::solve_in_place`] concluded; the numbers stay in the
/// workspace ([`ActiveSetQp::solution`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActiveSetVerdict {
    /// Solved and KKT-checked.
    Solved,
    /// A checked Farkas certificate.
    Infeasible,
}

impl ActiveSetQp {
    /// A workspace for `n` variables and `m` rows.
    pub fn new(n: usize, m: usize) -> Self {
        let p = n + 1;
        Self {
            n,
            m,
            mat: vec![0.0; p * m],
            row_norm: vec![0.0; m],
            u: vec![0.0; m],
            z_ls: vec![0.0; p],
            passive: Vec::with_capacity(p),
            in_passive: vec![false; m],
            blocked: vec![false; m],
            resid: vec![0.0; p],
            w: vec![0.0; m],
            qr: vec![0.0; p * p],
            rhs: vec![0.0; p],
            z_out: Vec::with_capacity(n),
            y_out: Vec::with_capacity(m),
            iterations: 0,
        }
    }

    /// Re-sizes the workspace for `n` variables and `m` rows (buffers only grow,
    /// so a solver reused over problems of varying size stops allocating).
    pub fn reshape(&mut self, n: usize, m: usize) {
        if (n, m) == (self.n, self.m) {
            return;
        }
        let p = n + 1;
        self.n = n;
        self.m = m;
        self.mat.resize(p * m, 0.0);
        self.row_norm.resize(m, 0.0);
        self.u.resize(m, 0.0);
        self.z_ls.resize(p, 0.0);
        self.in_passive.resize(m, false);
        self.blocked.resize(m, false);
        self.resid.resize(p, 0.0);
        self.w.resize(m, 0.0);
        self.qr.resize(p * p, 0.0);
        self.rhs.resize(p, 0.0);
    }

    /// NNLS iterations (columns entering the passive set) of the last solve.
    pub fn iterations(&self) -> u32 {
        self.iterations
    }

    /// Solves the QP with diagonal `d` (all > 0), cost `q`, `A` column-major
    /// (`a[col·m + row]`) and `b`. `None` when the data are outside the method
    /// (a non-positive `d_j`, non-finite data) or the answer fails its check.
    pub fn solve(
        &mut self,
        d: &[f64],
        q: &[f64],
        a: &[f64],
        b: &[f64],
    ) -> Option<ActiveSetOutcome> {
        Some(match self.solve_in_place(d, q, a, b)? {
            ActiveSetVerdict::Solved => ActiveSetOutcome::Solved {
                z: self.z_out.clone(),
                y: self.y_out.clone(),
            },
            ActiveSetVerdict::Infeasible => ActiveSetOutcome::Infeasible,
        })
    }

    /// `z` and the row multipliers `y` of the last [`ActiveSetVerdict::Solved`].
    pub fn solution(&self) -> (&[f64], &[f64]) {
        (&self.z_out, &self.y_out)
    }

    /// [`ActiveSetQp::solve`] without allocating once the workspace has seen the
    /// problem's size: the answer stays in the workspace ([`Self::solution`]).
    pub fn solve_in_place(
        &mut self,
        d: &[f64],
        q: &[f64],
        a: &[f64],
        b: &[f64],
    ) -> Option<ActiveSetVerdict> {
        let (n, m) = (self.n, self.m);
        self.iterations = 0;
        if d.len() != n || q.len() != n || a.len() != n * m || b.len() != m {
            return None;
        }
        if !d.iter().all(|v| v.is_finite() && *v > 0.0)
            || !q.iter().chain(a).chain(b).all(|v| v.is_finite())
        {
            return None;
        }
        let Some(beta) = self.load(d, q, a, b) else {
            return Some(ActiveSetVerdict::Infeasible);
        };
        if !self.nnls() {
            return None;
        }
        self.recover(d, q, a, b, beta)
    }

    /// Loads the problem into `self.mat` as the NNLS matrix `M = [−G; −βh]` (rows
    /// normalised); β, or `None` for a zero row with `b_i < 0` (a one-row
    /// certificate of infeasibility).
    fn load(&mut self, d: &[f64], q: &[f64], a: &[f64], b: &[f64]) -> Option<f64> {
        let (n, m, p) = (self.n, self.m, self.n + 1);
        // G_i = a_iᵀ D^{-1/2}, h_i = b_i + a_iᵀ D^{-1} q, each row normalised.
        let mut hmax_violated: f64 = 0.0;
        for i in 0..m {
            let col = &mut self.mat[i * p..(i + 1) * p];
            let mut norm2 = 0.0;
            let mut h = b[i];
            for j in 0..n {
                let aij = a[j * m + i];
                let g = aij / d[j].sqrt();
                col[j] = g;
                norm2 += g * g;
                h += aij * q[j] / d[j];
            }
            let nu = norm2.sqrt();
            self.row_norm[i] = nu;
            if nu == 0.0 {
                // 0 ≤ b_i: satisfied or a one-row certificate.
                if b[i] < 0.0 {
                    return None;
                }
                col.iter_mut().for_each(|v| *v = 0.0);
                continue;
            }
            for v in col[..n].iter_mut() {
                *v /= nu;
            }
            col[n] = h / nu;
            hmax_violated = hmax_violated.max(-col[n]);
        }
        // Scale h by β so that ‖x*‖ ≥ 1 and typically O(1); M = [−G; −βh].
        let beta = if hmax_violated > 0.0 {
            1.0 / hmax_violated
        } else {
            1.0
        };
        for i in 0..m {
            let col = &mut self.mat[i * p..(i + 1) * p];
            for v in col[..n].iter_mut() {
                *v = -*v;
            }
            col[n] *= -beta;
        }
        Some(beta)
    }

    /// From the NNLS solution `u`, the QP's `z` and `y` (checked by the KKT
    /// conditions) or a Farkas certificate of infeasibility (checked too).
    fn recover(
        &mut self,
        d: &[f64],
        q: &[f64],
        a: &[f64],
        b: &[f64],
        beta: f64,
    ) -> Option<ActiveSetVerdict> {
        let (n, m, p) = (self.n, self.m, self.n + 1);
        // r = M u − e.
        for k in 0..p {
            self.resid[k] = if k == n { -1.0 } else { 0.0 };
        }
        for i in 0..m {
            if self.u[i] != 0.0 {
                let col = &self.mat[i * p..(i + 1) * p];
                for (r, c) in self.resid.iter_mut().zip(col) {
                    *r += c * self.u[i];
                }
            }
        }
        let rn = -self.resid[n];
        if rn <= 1e-10 {
            // Candidate certificate: y_i = u_i / ν_i (un-normalised rows).
            self.y_out.clear();
            self.y_out.extend((0..m).map(|i| {
                if self.row_norm[i] > 0.0 {
                    self.u[i] / self.row_norm[i]
                } else {
                    0.0
                }
            }));
            return farkas_holds(a, b, n, m, &self.y_out).then_some(ActiveSetVerdict::Infeasible);
        }
        // x = r_{1:n} / rn (scaled by β), multipliers u / rn (scaled by β).
        self.z_out.clear();
        self.z_out.extend((0..n).map(|j| {
            let x = self.resid[j] / rn / beta;
            x / d[j].sqrt() - q[j] / d[j]
        }));
        self.y_out.clear();
        self.y_out.extend((0..m).map(|i| {
            if self.row_norm[i] > 0.0 {
                self.u[i] / rn / beta / self.row_norm[i]
            } else {
                0.0
            }
        }));
        kkt_holds(d, q, a, b, &self.z_out, &self.y_out).then_some(ActiveSetVerdict::Solved)
    }

    /// Lawson–Hanson NNLS on `self.mat` with target `e_{n+1}`; `false` when it
    /// does not terminate within its iteration budget.
    fn nnls(&mut self) -> bool {
        let (m, p) = (self.m, self.n + 1);
        self.u.iter_mut().for_each(|v| *v = 0.0);
        self.in_passive.iter_mut().for_each(|v| *v = false);
        self.blocked.iter_mut().for_each(|v| *v = false);
        self.passive.clear();
        let col_scale = (0..m)
            .map(|i| {
                self.mat[i * p..(i + 1) * p]
                    .iter()
                    .map(|v| v.abs())
                    .sum::<f64>()
            })
            .fold(1.0, f64::max);
        let budget = 3 * m + 10;
        let mut inner_total = 0;
        loop {
            let best = self.entering_column(col_scale);
            let Some(t) = best else {
                return true;
            };
            if self.passive.len() >= p {
                // p independent columns fit e exactly: the residual is rounding.
                return true;
            }
            self.iterations += 1;
            if self.iterations as usize > budget {
                return false;
            }
            self.passive.push(t);
            self.in_passive[t] = true;
            let mut first = true;
            loop {
                inner_total += 1;
                if inner_total > 4 * budget {
                    return false;
                }
                let solved = self.least_squares();
                let pos_t = self.passive.iter().position(|&j| j == t);
                if first && (!solved || pos_t.is_some_and(|k| self.z_ls[k] <= 0.0)) {
                    // Rounding made the entering column useless: exclude it until
                    // the iterate moves (Lawson & Hanson, step 6).
                    self.passive.pop();
                    self.in_passive[t] = false;
                    self.blocked[t] = true;
                    break;
                }
                if !solved {
                    return false;
                }
                first = false;
                if self.z_ls[..self.passive.len()].iter().all(|v| *v > 0.0) {
                    for (k, &j) in self.passive.iter().enumerate() {
                        self.u[j] = self.z_ls[k];
                    }
                    self.blocked.iter_mut().for_each(|v| *v = false);
                    break;
                }
                // Move toward z until the first passive coefficient hits zero.
                let mut alpha = f64::INFINITY;
                for (k, &j) in self.passive.iter().enumerate() {
                    let zk = self.z_ls[k];
                    if zk <= 0.0 {
                        let uj = self.u[j];
                        alpha = alpha.min(uj / (uj - zk));
                    }
                }
                for (k, &j) in self.passive.iter().enumerate() {
                    self.u[j] += alpha * (self.z_ls[k] - self.u[j]);
                }
                let u = &mut self.u;
                let in_p = &mut self.in_passive;
                self.passive.retain(|&j| {
                    let keep = u[j] > 1e-300;
                    if !keep {
                        u[j] = 0.0;
                        in_p[j] = false;
                    }
                    keep
                });
                self.blocked.iter_mut().for_each(|v| *v = false);
                if self.passive.is_empty() {
                    break;
                }
            }
        }
    }

    /// The NNLS gradient `w = Mᵀ (e − M u)` into `self.w`, and the column to
    /// enter: the free, unblocked one of largest `w` above the rounding tolerance.
    fn entering_column(&mut self, col_scale: f64) -> Option<usize> {
        let (n, m, p) = (self.n, self.m, self.n + 1);
        // w = Mᵀ (e − M u)
        for k in 0..p {
            self.resid[k] = if k == n { 1.0 } else { 0.0 };
        }
        for i in 0..m {
            if self.u[i] != 0.0 {
                let col = &self.mat[i * p..(i + 1) * p];
                for (r, c) in self.resid.iter_mut().zip(col) {
                    *r -= c * self.u[i];
                }
            }
        }
        // Rounding in w grows with the size of the iterate (large multipliers
        // near infeasibility), so the optimality tolerance does too.
        let u_size: f64 = self.u.iter().map(|v| v.abs()).sum();
        let tol = 10.0 * f64::EPSILON * (m.max(p) as f64) * col_scale * (1.0 + u_size * col_scale);
        let mut best: Option<(usize, f64)> = None;
        for i in 0..m {
            let col = &self.mat[i * p..(i + 1) * p];
            let wi: f64 = col.iter().zip(&self.resid).map(|(c, r)| c * r).sum();
            self.w[i] = wi;
            if !self.in_passive[i]
                && !self.blocked[i]
                && wi > tol
                && best.is_none_or(|(_, bw)| wi > bw)
            {
                best = Some((i, wi));
            }
        }
        best.map(|(t, _)| t)
    }

    /// Least squares `min ‖M_P z − e‖` over the passive columns by Householder QR
    /// into `z_ls`; `false` when the columns are numerically dependent.
    fn least_squares(&mut self) -> bool {
        let (n, p) = (self.n, self.n + 1);
        let k = self.passive.len();
        for (c, &j) in self.passive.iter().enumerate() {
            self.qr[c * p..(c + 1) * p].copy_from_slice(&self.mat[j * p..(j + 1) * p]);
        }
        for r in 0..p {
            self.rhs[r] = if r == n { 1.0 } else { 0.0 };
        }
        let mut max_diag: f64 = 0.0;
        for c in 0..k {
            let col = c * p;
            let norm = self.qr[col + c..col + p]
                .iter()
                .map(|v| v * v)
                .sum::<f64>()
                .sqrt();
            if norm == 0.0 {
                return false;
            }
            let alpha = if self.qr[col + c] > 0.0 { -norm } else { norm };
            // v = x − α e₁ stored in place; R_cc = α.
            self.qr[col + c] -= alpha;
            let vnorm2: f64 = self.qr[col + c..col + p].iter().map(|v| v * v).sum();
            if vnorm2 > 0.0 {
                for c2 in c + 1..k {
                    let col2 = c2 * p;
                    let dot: f64 = (c..p).map(|r| self.qr[col + r] * self.qr[col2 + r]).sum();
                    let f = 2.0 * dot / vnorm2;
                    for r in c..p {
                        self.qr[col2 + r] -= f * self.qr[col + r];
                    }
                }
                let dot: f64 = (c..p).map(|r| self.qr[col + r] * self.rhs[r]).sum();
                let f = 2.0 * dot / vnorm2;
                for r in c..p {
                    self.rhs[r] -= f * self.qr[col + r];
                }
            }
            // Keep R_cc on the diagonal; the reflector is no longer needed.
            self.qr[col + c] = alpha;
            max_diag = max_diag.max(alpha.abs());
        }
        // Back substitution R z = (Qᵀe)_{1:k}.
        for c in (0..k).rev() {
            let diag = self.qr[c * p + c];
            if diag.abs() <= 1e-12 * max_diag {
                return false;
            }
            let mut s = self.rhs[c];
            for c2 in c + 1..k {
                s -= self.qr[c2 * p + c] * self.z_ls[c2];
            }
            self.z_ls[c] = s / diag;
        }
        true
    }
}

/// KKT of the original QP at `(z, y)`: primal feasibility, stationarity and
/// complementary slackness, each relative to the size of its terms.
fn kkt_holds(d: &[f64], q: &[f64], a: &[f64], b: &[f64], z: &[f64], y: &[f64]) -> bool {
    let (n, m) = (d.len(), b.len());
    for i in 0..m {
        let mut lhs = 0.0;
        let mut scale = b[i].abs();
        for j in 0..n {
            let t = a[j * m + i] * z[j];
            lhs += t;
            scale += t.abs();
        }
        let slack = b[i] - lhs;
        if -slack > CHECK_TOL * (1.0 + scale) {
            return false;
        }
        if y[i] < 0.0 || y[i] * slack > CHECK_TOL * (1.0 + y[i] * (1.0 + scale)) {
            return false;
        }
    }
    for j in 0..n {
        let mut g = d[j] * z[j] + q[j];
        let mut scale = (d[j] * z[j]).abs() + q[j].abs();
        for i in 0..m {
            let t = a[j * m + i] * y[i];
            g += t;
            scale += t.abs();
        }
        if g.abs() > CHECK_TOL * (1.0 + scale) {
            return false;
        }
    }
    true
}

/// `y ≥ 0`, `Aᵀy ≈ 0` and `bᵀy < 0` clearly: no point satisfies `A z ≤ b`.
fn farkas_holds(a: &[f64], b: &[f64], n: usize, m: usize, y: &[f64]) -> bool {
    if y.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
        return false;
    }
    let by: f64 = b.iter().zip(y).map(|(b, y)| b * y).sum();
    let by_scale: f64 = b.iter().zip(y).map(|(b, y)| (b * y).abs()).sum();
    // (Written so that a NaN fails the check.)
    if by.is_nan() || by >= -CHECK_TOL * by_scale.max(f64::MIN_POSITIVE) {
        return false;
    }
    (0..n).all(|j| {
        let (mut s, mut scale) = (0.0, 0.0);
        for i in 0..m {
            let t = a[j * m + i] * y[i];
            s += t;
            scale += t.abs();
        }
        // |Aᵀy| small against |bᵀy|: then A z ≤ b would give 0 ≈ yᵀAz ≤ bᵀy < 0.
        s.abs() <= CHECK_TOL * scale.max(by.abs())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(
        qp: &mut ActiveSetQp,
        d: &[f64],
        q: &[f64],
        a: &[f64],
        b: &[f64],
    ) -> ActiveSetOutcome {
        match qp.solve(d, q, a, b) {
            Some(o) => o,
            None => panic!("no checked answer"),
        }
    }

    #[test]
    fn projection_onto_a_halfplane_and_box() {
        // min ½‖z − (2, 1)‖² s.t. z₀ + z₁ ≤ 1, −z₀ ≤ 0, −z₁ ≤ 0  →  z = (1, 0).
        let mut qp = ActiveSetQp::new(2, 3);
        let a = [1.0, -1.0, 0.0, 1.0, 0.0, -1.0]; // column-major 3 × 2
        match outcome(&mut qp, &[1.0, 1.0], &[-2.0, -1.0], &a, &[1.0, 0.0, 0.0]) {
            ActiveSetOutcome::Solved { z, y } => {
                assert!((z[0] - 1.0).abs() < 1e-12 && z[1].abs() < 1e-12, "{z:?}");
                assert!((y[0] - 1.0).abs() < 1e-12 && y[1].abs() < 1e-12, "{y:?}");
                // KKT: z − (2, 1) + Aᵀy = 0 with y₁ = 0 gives y₀ = 1 and y₂ = 0.
                assert!(y[2].abs() < 1e-12, "{y:?}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn unconstrained_minimum_when_feasible() {
        let mut qp = ActiveSetQp::new(2, 1);
        // min z₀² + ½z₁² − z₀ s.t. z₀ + z₁ ≤ 10 → z = (0.5, 0), no active row.
        match outcome(&mut qp, &[2.0, 1.0], &[-1.0, 0.0], &[1.0, 1.0], &[10.0]) {
            ActiveSetOutcome::Solved { z, y } => {
                assert!((z[0] - 0.5).abs() < 1e-14 && z[1].abs() < 1e-14);
                assert_eq!(y, vec![0.0]);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn infeasible_rows_give_a_certificate() {
        let mut qp = ActiveSetQp::new(1, 2);
        // z ≤ −1 and −z ≤ −1.
        let got = outcome(&mut qp, &[1.0], &[0.0], &[1.0, -1.0], &[-1.0, -1.0]);
        assert_eq!(got, ActiveSetOutcome::Infeasible);
        // An empty row 0 ≤ −1.
        let mut qp = ActiveSetQp::new(1, 1);
        let got = outcome(&mut qp, &[1.0], &[0.0], &[0.0], &[-1.0]);
        assert_eq!(got, ActiveSetOutcome::Infeasible);
    }

    #[test]
    fn outside_the_method_is_none() {
        let mut qp = ActiveSetQp::new(1, 1);
        assert!(qp.solve(&[0.0], &[0.0], &[1.0], &[1.0]).is_none());
        assert!(qp.solve(&[1.0], &[f64::NAN], &[1.0], &[1.0]).is_none());
        assert!(qp.solve(&[1.0, 1.0], &[0.0], &[1.0], &[1.0]).is_none());
    }

    #[test]
    fn degenerate_duplicate_rows_are_solved() {
        // The same active row three times (a degenerate vertex).
        let mut qp = ActiveSetQp::new(2, 3);
        let a = [1.0, 1.0, 2.0, 0.0, 0.0, 0.0];
        match outcome(&mut qp, &[1.0, 1.0], &[-3.0, 0.0], &a, &[1.0, 1.0, 2.0]) {
            ActiveSetOutcome::Solved { z, y } => {
                assert!((z[0] - 1.0).abs() < 1e-12 && z[1].abs() < 1e-12, "{z:?}");
                // Stationarity: z₀ − 3 + y₀ + y₁ + 2y₂ = 0.
                assert!((y[0] + y[1] + 2.0 * y[2] - 2.0).abs() < 1e-10, "{y:?}");
            }
            other => panic!("{other:?}"),
        }
    }
}
