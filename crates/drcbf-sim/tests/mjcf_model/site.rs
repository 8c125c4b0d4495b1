//! The site barrier derived from an MJCF, and the models as trait objects without
//! allocation.

use super::*;

#[test]
fn site_disc_on_the_arm_matches_closed_forms_and_finite_differences() {
    let model = arm();
    let (c, rho) = ([0.9, 0.7], 0.3);
    let disc = SiteDisc::new(&model, "target", "ee", c, rho).expect("site disc");
    assert_eq!(
        (disc.name(), disc.noise_dim(), disc.site()),
        ("target", 1, "ee")
    );
    let mut r = rng(51);
    let (mut worst_h, mut worst_grad, mut worst_hess, mut worst_fd_grad, mut worst_fd_hess): (
        f64,
        f64,
        f64,
        f64,
        f64,
    ) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for _ in 0..30 {
        let x: Vec<f64> = uniform(&mut r, 4, 3.0).as_slice().to_vec();
        let w = [r.random_range(-0.1..0.1)];
        let (p, j, hp) = ARM.ee(&x);
        let d = [p[0] - c[0], p[1] - c[1]];
        let h_ref = rho * rho - d[0] * d[0] - d[1] * d[1] + w[0];
        worst_h = worst_h.max((disc.value(&x, &w) - h_ref).abs());
        assert!(matches!(disc.noise_entry(&x), NoiseEntry::Additive));
        // ∇h = −2 Jᵀ d on q, 0 on q̇.
        let mut grad = [0.0; 4];
        disc.gradient(&x, &w, &mut grad);
        let g_ref = [
            -2.0 * (j[0] * d[0] + j[2] * d[1]),
            -2.0 * (j[1] * d[0] + j[3] * d[1]),
            0.0,
            0.0,
        ];
        worst_grad = worst_grad.max(max_diff(&grad, &g_ref));
        // ∇²h = −2 (Jᵀ J + Σ_k d_k ∇²p_k) on q, 0 elsewhere.
        let mut hess = [0.0; 16];
        disc.hessian(&x, &w, &mut hess);
        let mut h_ref = [0.0; 16];
        for a in 0..2 {
            for b in 0..2 {
                let jtj = j[a] * j[b] + j[2 + a] * j[2 + b];
                let curv = d[0] * hp[0][2 * a + b] + d[1] * hp[1][2 * a + b];
                h_ref[4 * a + b] = -2.0 * (jtj + curv);
            }
        }
        worst_hess = worst_hess.max(max_diff(&hess, &h_ref));
        // Against central differences of the value and of the gradient (step 1e-5).
        for k in 0..4 {
            let step = 1e-5;
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[k] += step;
            xm[k] -= step;
            let dv = (disc.value(&xp, &w) - disc.value(&xm, &w)) / (xp[k] - xm[k]);
            worst_fd_grad = worst_fd_grad.max((dv - grad[k]).abs());
            let (mut gp, mut gm) = ([0.0; 4], [0.0; 4]);
            disc.gradient(&xp, &w, &mut gp);
            disc.gradient(&xm, &w, &mut gm);
            for i in 0..4 {
                let dg = (gp[i] - gm[i]) / (xp[k] - xm[k]);
                worst_fd_hess = worst_fd_hess.max((dg - hess[4 * i + k]).abs());
            }
        }
    }
    eprintln!(
        "site disc on the arm's ee: |h − closed form| ≤ {worst_h:.2e}, |∇h − closed form| ≤ {worst_grad:.2e}, \
         |∇²h − closed form| ≤ {worst_hess:.2e}; vs central differences: ∇h {worst_fd_grad:.2e}, ∇²h {worst_fd_hess:.2e}"
    );
    assert!(worst_h <= 1e-12 && worst_grad <= 1e-12);
    assert!(worst_hess <= 1e-7, "Hessian off by {worst_hess:e}");
    assert!(worst_fd_grad <= 1e-7 && worst_fd_hess <= 1e-6);
    // The shape: the disc, and the clearance ‖P p − c‖ − ρ.
    let x = [0.0, 0.0, 0.0, 0.0];
    let (p, _, _) = ARM.ee(&x);
    assert_eq!(drcbf_core::barrier::disc(&disc), Some((c, rho)));
    let clearance = drcbf_core::barrier::clearance(&disc, &x);
    assert!((clearance - ((p[0] - c[0]).hypot(p[1] - c[1]) - rho)).abs() <= 1e-12);
    assert!((disc.site_position(&x)[0] - 1.8).abs() <= 1e-12);
}

/// On the quadcopter's x–z plane (axes `[0, 2]`) the site `rotor_r` at body
/// `(−L, 0, 0)` is at `(x − L cos θ, z + L sin θ)`.
#[test]
fn site_disc_in_the_x_z_plane() {
    let model = MjcfModel::from_path(model_path("planar_quadcopter.xml")).expect("quadcopter");
    let disc = SiteDisc::new(&model, "rotor", "rotor_r", [0.5, -0.2], 0.4)
        .expect("site disc")
        .with_axes([0, 2])
        .expect("axes");
    let l = 0.2;
    let mut r = rng(61);
    let (mut worst_h, mut worst_grad): (f64, f64) = (0.0, 0.0);
    for _ in 0..30 {
        let x: Vec<f64> = uniform(&mut r, 6, 2.0).as_slice().to_vec();
        let (s, co) = x[2].sin_cos();
        let p = [x[0] - l * co, x[1] + l * s];
        let d = [p[0] - 0.5, p[1] + 0.2];
        worst_h = worst_h.max((disc.value(&x, &[0.0]) - (0.16 - d[0] * d[0] - d[1] * d[1])).abs());
        let mut grad = [0.0; 6];
        disc.gradient(&x, &[0.0], &mut grad);
        let dp_dth = [l * s, l * co];
        let g_ref = [
            -2.0 * d[0],
            -2.0 * d[1],
            -2.0 * (d[0] * dp_dth[0] + d[1] * dp_dth[1]),
            0.0,
            0.0,
            0.0,
        ];
        worst_grad = worst_grad.max(max_diff(&grad, &g_ref));
    }
    eprintln!("site disc on the quadcopter's rotor_r (x–z): |h| err {worst_h:.2e}, |∇h| err {worst_grad:.2e}");
    assert!(worst_h <= 1e-12 && worst_grad <= 1e-12);
}

#[test]
fn site_disc_refuses_bad_parameters() {
    let model = arm();
    let err = SiteDisc::new(&model, "o", "tip", [0.0, 0.0], 1.0).expect_err("no such site");
    assert!(
        matches!(&err, MjcfError::UnknownSite { site, .. } if site == "tip"),
        "{err:?}"
    );
    for radius in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let err = SiteDisc::new(&model, "o", "ee", [0.0, 0.0], radius).expect_err("bad radius");
        assert!(matches!(
            err,
            MjcfError::InvalidParameter {
                name: "SiteDisc radius",
                ..
            }
        ));
    }
    let err = SiteDisc::new(&model, "o", "ee", [f64::NAN, 0.0], 1.0).expect_err("bad centre");
    assert!(matches!(
        err,
        MjcfError::InvalidParameter {
            name: "SiteDisc centre",
            ..
        }
    ));
    for axes in [[0, 0], [1, 3]] {
        let disc = SiteDisc::new(&model, "o", "ee", [0.0, 0.0], 1.0).expect("disc");
        assert!(matches!(
            disc.with_axes(axes),
            Err(MjcfError::InvalidParameter {
                name: "SiteDisc axes",
                ..
            })
        ));
    }
}

// ---------------------------------------------------------------- refusals

#[test]
fn models_are_send_sync_and_usable_as_trait_objects() {
    fn send_sync<T: Send + Sync>() {}
    send_sync::<MjcfModel>();
    send_sync::<SiteDisc>();
    let model: Box<dyn ControlAffine + Send + Sync> = Box::new(arm());
    let x = DVector::from_row_slice(&[0.1, 0.2, 0.3, 0.4]);
    let clone = arm().clone();
    assert_eq!(model.f(&x), clone.f(&x));
    // Several threads on one model: the lock serialises them, results agree.
    let shared = Arc::new(arm());
    let reference = shared.f(&x);
    std::thread::scope(|s| {
        for _ in 0..4 {
            let m = Arc::clone(&shared);
            let (x, reference) = (&x, &reference);
            s.spawn(move || {
                for _ in 0..50 {
                    assert_eq!(&m.f(x), reference);
                }
            });
        }
    });
}

/// The filter's per-step calls allocate nothing: `eval_into` of the model, and the
/// barrier's value, gradient and Hessian (their buffers live with their `MjData`).
#[test]
fn eval_into_and_the_barrier_allocate_nothing() {
    let model = arm();
    let disc = SiteDisc::new(&model, "target", "ee", [0.9, 0.7], 0.3).expect("site disc");
    let x = DVector::from_row_slice(&[0.3, -0.8, 1.2, 0.4]);
    let (mut f, mut g, mut jf) = (
        DVector::zeros(4),
        DMatrix::zeros(4, 2),
        DMatrix::zeros(4, 4),
    );
    let (mut grad, mut hess) = ([0.0; 4], [0.0; 16]);
    // Warm up (first locks, lazily initialised statics).
    model.eval_into(&x, &mut f, &mut g, &mut jf);
    disc.hessian(x.as_slice(), &[0.0], &mut hess);
    let (h, allocations) = drcbf_testkit::alloc::count(|| {
        model.eval_into(&x, &mut f, &mut g, &mut jf);
        disc.gradient(x.as_slice(), &[0.0], &mut grad);
        disc.hessian(x.as_slice(), &[0.0], &mut hess);
        disc.value(x.as_slice(), &[0.0])
    });
    eprintln!(
        "eval_into + barrier value, gradient, Hessian: {allocations} allocations (h = {h:.3})"
    );
    assert_eq!(allocations, 0);
}
