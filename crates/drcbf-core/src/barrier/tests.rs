//! Derivatives, noise scales, specs and clearance of the disc barriers.

use super::*;

fn fd_check(b: &dyn Barrier, x: &[f64], w: &[f64]) {
    let n = x.len();
    let mut g = vec![0.0; n];
    let mut hmat = vec![0.0; n * n];
    b.gradient(x, w, &mut g);
    b.hessian(x, w, &mut hmat);
    let eps = 1e-5;
    for i in 0..n {
        let mut xp = x.to_vec();
        let mut xm = x.to_vec();
        xp[i] += eps;
        xm[i] -= eps;
        let fd = (b.value(&xp, w) - b.value(&xm, w)) / (2.0 * eps);
        assert!(
            (fd - g[i]).abs() < 1e-6,
            "{} grad[{i}]: fd {fd} vs {}",
            b.name(),
            g[i]
        );
        let mut gp = vec![0.0; n];
        let mut gm = vec![0.0; n];
        b.gradient(&xp, w, &mut gp);
        b.gradient(&xm, w, &mut gm);
        for j in 0..n {
            let fd = (gp[j] - gm[j]) / (2.0 * eps);
            assert!(
                (fd - hmat[j * n + i]).abs() < 1e-5,
                "{} hess[{j},{i}]",
                b.name()
            );
        }
    }
}

#[test]
fn derivatives_match_finite_differences() {
    let x3 = [0.3, -0.2, 0.7];
    let x6 = [1.1, 0.4, -0.1, 0.5, 0.2, 0.3];
    let circle = CircularObstacle::new("c", [0.5, 0.1], 0.4);
    let rim = NoisyRimObstacle::new("r", [0.5, 0.1], 0.4, 0.05, 0.2, 0.15);
    let cen = UncertainCentreObstacle::new("u", [0.5, 0.1], 0.4);
    for x in [&x3[..], &x6[..]] {
        fd_check(&circle, x, &[0.03]);
        fd_check(&rim, x, &[0.7]);
        fd_check(&rim, x, &[-1.3]);
        fd_check(&cen, x, &[0.05, -0.02]);
    }
    // On another pair of coordinates (the position is not assumed to be x[0..2]).
    let x6 = [0.2, 0.1, -0.1, 0.45, 0.3, 0.3];
    let circle = CircularObstacle::new("c", [0.5, 0.1], 0.4).with_position(3, 5);
    let rim = NoisyRimObstacle::new("r", [0.5, 0.1], 0.4, 0.05, 0.2, 0.15).with_position(4, 2);
    let cen = UncertainCentreObstacle::new("u", [0.5, 0.1], 0.4).with_position(1, 3);
    fd_check(&circle, &x6, &[0.03]);
    fd_check(&rim, &x6, &[0.7]);
    fd_check(&cen, &x6, &[0.05, -0.02]);
    let mut g = [0.0; 6];
    circle.gradient(&x6, &[0.0], &mut g);
    assert_eq!((g[0], g[1], g[2], g[4]), (0.0, 0.0, 0.0, 0.0), "{g:?}");
    assert!(g[3] != 0.0 && g[5] != 0.0, "{g:?}");
}

#[test]
fn noisy_rim_scale_peaks_on_the_rim() {
    let rim = NoisyRimObstacle::new("r", [0.0, 0.0], 1.0, 0.01, 0.3, 0.1);
    let on = rim.sigma(&[1.0, 0.0]).0;
    let far = rim.sigma(&[2.0, 0.0]).0;
    assert!((on - 0.31).abs() < 1e-12);
    assert!(far < 0.011);
    match rim.noise_entry(&[1.0, 0.0]) {
        NoiseEntry::Scaled { sigma, .. } => assert!((sigma - on).abs() < 1e-15),
        other => panic!("expected Scaled, got {other:?}"),
    }
}

#[test]
fn spec_rejects_bad_radius() {
    let spec = BarrierSpec::Circle {
        name: "o".into(),
        centre: [0.0, 0.0],
        radius: -1.0,
    };
    let e = spec.build().unwrap_err();
    assert!(e.to_string().contains("obstacle.radius"), "{e}");
}

#[test]
fn clearance_is_signed_distance() {
    let c = CircularObstacle::new("c", [1.0, 0.0], 0.5);
    assert!((clearance(&c, &[2.0, 0.0, 0.0]) - 0.5).abs() < 1e-12);
    assert!((clearance(&c, &[1.0, 0.25, 0.0]) + 0.25).abs() < 1e-12);
    assert_eq!(disc(&c), Some(([1.0, 0.0], 0.5)));
}
