//! Backbone models (issue 3 §1) against physics and closed-form oracles written here, independently of the code:
//! Simpson quadrature of x′ = l (cos θ, sin θ), Taylor series of the straight limit, the helix of a constant twist,
//! finite differences in time and in coefficients.

use std::f64::consts::PI;

use continuum_control::model::backbone::arc::Arc;
use continuum_control::model::backbone::bessel::Bessel;
use continuum_control::model::backbone::modal::{Modal, ModeFamily};
use continuum_control::model::backbone::spatial::{
    relative_transforms, SpatialFrame, SpatialModal,
};
use continuum_control::model::backbone::{
    from_paper_axes, BackboneError, DlsOptions, Frame2, FrameJet, PlanarBackbone, Quadrature, Vec2,
};
use nalgebra::{SVector, Vector2, Vector3};

/// Composite Simpson with `n` (even) intervals of ∫₀ˢ l(σ)(cos θ(σ), sin θ(σ)) dσ.
fn simpson(theta: impl Fn(f64) -> f64, l: impl Fn(f64) -> f64, s: f64, n: usize) -> Vec2 {
    let h = s / n as f64;
    let mut acc = Vec2::zeros();
    for i in 0..=n {
        let x = i as f64 * h;
        let w = if i == 0 || i == n {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        };
        acc += Vector2::new(theta(x).cos(), theta(x).sin()) * (w * l(x));
    }
    acc * (h / 3.0)
}

/// Deterministic uniform numbers in [−1, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
    fn vec<const K: usize>(&mut self, scale: f64) -> SVector<f64, K> {
        SVector::<f64, K>::from_fn(|_, _| scale * self.next())
    }
}

// ---------------------------------------------------------------- arc (paper 000 Eq 20-21, 36-41)

#[test]
fn arc_closed_form_tip_matches_quadrature() {
    let arc = Arc::new();
    let mut worst: f64 = 0.0;
    for &a1 in &[-6.2, -3.0, -1.0, -1e-3, 0.0, 1e-7, 0.5, 2.0, 4.5, 6.2] {
        for &a2 in &[0.5, 1.0, 1.7] {
            let a = Vector2::new(a1, a2);
            for &s in &[0.37, 1.0] {
                let q = simpson(|x| a1 * x, |_| a2, s, 4000);
                worst = worst.max((arc.point(s, &a) - q).norm());
            }
            let mut fr = [Frame2::default(); 6];
            arc.module_frames(&a, &mut fr).unwrap();
            for (i, f) in fr.iter().enumerate() {
                let s = i as f64 / 5.0;
                worst = worst.max((f.position - simpson(|x| a1 * x, |_| a2, s, 4000)).norm());
                assert!((f.theta - a1 * s).abs() < 1e-15);
            }
        }
    }
    println!("arc closed form vs Simpson: worst {worst:e}");
    assert!(worst < 1e-12, "{worst:e}");
}

#[test]
fn arc_matches_paper_000_tip_formula_in_its_axes() {
    // paper 000 Eq 20-21: tip = a2/a1 (1 − cos a1, sin a1) in (x1, x2); a1 = 2 atan2(x1, x2)
    let arc = Arc::new();
    for &a1 in &[-2.0f64, 0.3, 1.0, 4.0] {
        let a2 = 1.4;
        let paper = Vector2::new(a2 / a1 * (1.0 - a1.cos()), a2 / a1 * a1.sin());
        let ours = from_paper_axes(paper);
        assert!((arc.tip(&Vector2::new(a1, a2)) - ours).norm() < 1e-14);
        assert!((2.0 * paper.x.atan2(paper.y) - a1).abs() < 1e-14);
    }
}

#[test]
fn arc_ik_inverts_fk_over_a_grid() {
    let arc = Arc::new();
    let mut worst: f64 = 0.0;
    for &a1 in &[
        -6.2, -4.0, -1.0, -1e-5, -1e-9, 0.0, 1e-9, 1e-5, 0.3, 2.0, 5.0, 6.2,
    ] {
        for &a2 in &[0.2, 1.0, 2.5] {
            let a = Vector2::new(a1, a2);
            let b = arc.ik_tip(&arc.tip(&a)).unwrap();
            worst = worst.max((b - a).norm() / a.norm().max(1.0));
        }
    }
    println!("arc IK(FK(a)) worst relative error {worst:e}");
    assert!(worst < 1e-12, "{worst:e}");
}

#[test]
fn arc_straight_limit_is_continuous() {
    let arc = Arc::new();
    for &a2 in &[0.7, 1.3] {
        for &a1 in &[1e-3, 1e-4, 1e-6, 1e-8, 1e-10, 1e-14, 0.0, -1e-8, -1e-4] {
            let a = Vector2::new(a1, a2);
            // Taylor oracle: sin a1 / a1 and (1 − cos a1)/a1
            let a1_2: f64 = a1 * a1;
            let oracle = Vector2::new(
                1.0 - a1_2 / 6.0 + a1_2 * a1_2 / 120.0 - a1_2.powi(3) / 5040.0,
                a1 / 2.0 - a1 * a1_2 / 24.0 + a1 * a1_2 * a1_2 / 720.0,
            ) * a2;
            let e = (arc.tip(&a) - oracle).norm();
            assert!(e < 1e-14, "a1 {a1}: {e:e}");
            // IK of the straight backbone: a1 = 2 atan2(y, x) → 0, a2 = |x|
            let b = arc.ik_tip(&oracle).unwrap();
            assert!((b - a).norm() < 1e-12, "a1 {a1}: {b:?}");
        }
        // the Jacobian at a1 = 0 exactly: ∂x/∂a1 = 0, ∂y/∂a1 = a2/2, ∂x/∂a2 = 1, ∂y/∂a2 = 0
        let j = arc.tip_jacobian(&Vector2::new(0.0, a2));
        assert!((j[(0, 0)]).abs() < 1e-15 && (j[(1, 0)] - a2 / 2.0).abs() < 1e-15);
        assert!((j[(0, 1)] - 1.0).abs() < 1e-15 && j[(1, 1)].abs() < 1e-15);
    }
}

#[test]
fn arc_unreachable_targets_are_typed_errors() {
    let arc = Arc::new();
    assert!(matches!(
        arc.ik_tip(&Vector2::new(-0.5, 0.0)),
        Err(BackboneError::ArcBehindBase { .. })
    ));
    assert!(matches!(
        arc.ik_tip(&Vector2::zeros()),
        Err(BackboneError::ArcAtBase { .. })
    ));
    assert!(matches!(
        arc.ik_tip(&Vector2::new(f64::NAN, 0.0)),
        Err(BackboneError::NonFiniteTarget { index: 0, .. })
    ));
    assert!(matches!(
        arc.validate(&Vector2::new(1.0, -0.5)),
        Err(BackboneError::NonPositiveExtension { value, .. }) if value == -0.5
    ));
    // close to the negative axis: finite, long arc, still a round trip
    let t = Vector2::new(-0.5, 1e-6);
    let a = arc.ik_tip(&t).unwrap();
    assert!(a[1].is_finite() && (arc.tip(&a) - t).norm() < 1e-12);
}

#[test]
fn arc_jacobian_matches_finite_differences() {
    let arc = Arc::new();
    for &a1 in &[-3.0, -1e-7, 0.0, 0.4, 5.0] {
        let a = Vector2::new(a1, 1.2);
        let j = arc.tip_jacobian(&a);
        for k in 0..2 {
            let mut d = Vector2::zeros();
            d[k] = 1e-6;
            let fd = (arc.tip(&(a + d)) - arc.tip(&(a - d))) / 2e-6;
            assert!((j.column(k) - fd).norm() < 1e-8, "a1 {a1} k {k}");
        }
    }
}

// ---------------------------------------------------------------- bessel (paper 002 §2.1)

#[test]
fn bessel_closed_form_tip_matches_quadrature_of_x1() {
    let b = Bessel::new();
    let mut worst: f64 = 0.0;
    for &a1 in &[-2.0, -0.7, 0.0, 0.3, 1.5, 3.0] {
        for &a2 in &[-2.5, -1.0, 0.0, 0.4, 1.2, 3.0] {
            let a = Vector2::new(a1, a2);
            let th = |s: f64| a1 * (2.0 * PI * s).sin() + a2 * (1.0 - (2.0 * PI * s).cos());
            let q = simpson(th, |_| 1.0, 1.0, 4000);
            worst = worst.max((b.tip(&a) - q).norm());
            // the quadrature path of the model itself (point(1)) agrees too
            worst = worst.max((b.point(1.0, &a) - q).norm());
        }
    }
    println!("bessel closed-form tip vs Simpson of x(1): worst {worst:e}");
    assert!(worst < 1e-10, "{worst:e}");
}

#[test]
fn bessel_ik_round_trip() {
    let b = Bessel::new();
    let mut worst: f64 = 0.0;
    for &a1 in &[0.1, 0.5, 1.0, 1.8, 2.3] {
        for &a2 in &[-1.0, -0.3, 0.0, 0.05, 0.6, 1.4] {
            let a = Vector2::new(a1, a2);
            if a.norm() > 2.404 {
                continue;
            }
            let c = b.ik_tip(&b.tip(&a)).unwrap();
            worst = worst.max((c - a).norm());
        }
    }
    println!("bessel IK(FK(a)) worst {worst:e}");
    assert!(worst < 1e-10, "{worst:e}");
    // FK(IK(x)) = x for reachable targets on the branch
    for &(x, y) in &[
        (0.9, 0.1),
        (0.5, -0.3),
        (0.0, 0.0),
        (0.2, 0.05),
        (0.97, 0.0),
    ] {
        let t = Vector2::new(x, y);
        let c = b.ik_tip(&t).unwrap();
        assert!((b.tip(&c) - t).norm() < 1e-12, "{t:?}");
        assert!(c[0] >= 0.0);
    }
}

#[test]
fn bessel_unreachable_targets_are_typed_errors() {
    let b = Bessel::new();
    let e = b.ik_tip(&Vector2::new(1.3, 0.0)).unwrap_err();
    assert_eq!(
        e,
        BackboneError::BeyondLength {
            distance: 1.3,
            length: 1.0
        }
    );
    assert_eq!(
        e.to_string(),
        "|tip| = 1.3 exceeds the inextensible length 1"
    );
    // behind the base at |x| = 0.5: ρ = J0⁻¹(0.5) ≈ 1.52 < |atan2| ≈ 2.94
    match b.ik_tip(&Vector2::new(-0.49, 0.1)) {
        Err(BackboneError::BesselBranch { angle, rho }) => {
            assert!(angle > rho && (rho - 1.5211).abs() < 1e-3, "{angle} {rho}");
        }
        other => panic!("{other:?}"),
    }
    assert!(b.ik_tip(&Vector2::new(0.1, f64::INFINITY)).is_err());
}

// ---------------------------------------------------------------- modal (paper 002 §2.1 Eq 3)

fn bessel_as_fourier(a1: f64, a2: f64) -> SVector<f64, 3> {
    // κ = a1 2π cos 2πs + a2 2π sin 2πs: Fourier modes (1, cos 2πs, sin 2πs)
    SVector::<f64, 3>::new(0.0, 2.0 * PI * a1, 2.0 * PI * a2)
}

#[test]
fn modal_quadrature_converges_at_order_2p() {
    // non-periodic integrand (Legendre κ and ε): composite GL with p points converges at order 2p
    let a = SVector::<f64, 5>::new(2.0, -3.0, 4.0, 0.3, -0.2);
    let th = |s: f64| {
        let k = |x: f64| {
            let u = 2.0 * x - 1.0;
            2.0 - 3.0 * u + 4.0 * (3.0 * u * u - 1.0) / 2.0
        };
        s / 6.0 * (k(0.0) + 4.0 * k(0.5 * s) + k(s))
    };
    let exact = simpson(th, |s| 1.3 - 0.2 * (2.0 * s - 1.0), 1.0, 20000);
    for p in [2usize, 3] {
        let mut errs = Vec::new();
        for panels in [2usize, 4, 8, 16] {
            let m = Modal::<5>::new(
                ModeFamily::Legendre,
                3,
                ModeFamily::Legendre,
                Quadrature::new(panels, p).unwrap(),
            )
            .unwrap();
            errs.push((m.tip(&a) - exact).norm());
        }
        let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        println!(
            "modal GL p = {p}: errors {errs:?}, observed orders {orders:?} (expected {})",
            2 * p
        );
        let last = orders[orders.len() - 1];
        assert!((last - 2.0 * p as f64).abs() < 0.6, "p {p}: {orders:?}");
    }
    // periodic integrand (Fourier modes = the Bessel backbone): GL converges faster than any power; the default
    // rule reproduces the Bessel closed form (paper 002 §2.1) to 1e-13
    let (a1, a2) = (1.7, -0.9);
    let exact = Bessel::new().tip(&Vector2::new(a1, a2));
    let m = Modal::<3>::new(
        ModeFamily::Fourier,
        3,
        ModeFamily::Fourier,
        Quadrature::default(),
    )
    .unwrap();
    let e = (m.tip(&bessel_as_fourier(a1, a2)) - exact).norm();
    println!("modal Fourier vs Bessel closed form: {e:e}");
    assert!(e < 1e-13, "{e:e}");
}

#[test]
fn modal_legendre_extensible_matches_simpson() {
    let m = Modal::<5>::new(
        ModeFamily::Legendre,
        3,
        ModeFamily::Legendre,
        Quadrature::default(),
    )
    .unwrap();
    let a = SVector::<f64, 5>::new(1.0, -2.0, 3.0, 0.2, -0.1);
    // κ = a0 + a1 P1(u) + a2 P2(u), u = 2s − 1 ⇒ θ = ∫ κ; ε = 0.2 − 0.1 (2s − 1)
    let th = |s: f64| {
        let k = |x: f64| {
            let u = 2.0 * x - 1.0;
            1.0 - 2.0 * u + 3.0 * (3.0 * u * u - 1.0) / 2.0
        };
        // κ is quadratic: Simpson on [0, s] is exact
        s / 6.0 * (k(0.0) + 4.0 * k(0.5 * s) + k(s))
    };
    let l = |s: f64| 1.2 - 0.1 * (2.0 * s - 1.0);
    for &s in &[0.3, 0.8, 1.0] {
        let e = (m.point(s, &a) - simpson(th, l, s, 4000)).norm();
        assert!(e < 1e-12, "s {s}: {e:e}");
        assert!((m.theta(s, &a) - th(s)).abs() < 1e-14);
    }
}

#[test]
fn modal_jacobian_matches_finite_differences() {
    let m = Modal::<5>::new(
        ModeFamily::Legendre,
        3,
        ModeFamily::Fourier,
        Quadrature::default(),
    )
    .unwrap();
    let mut rng = Lcg(7);
    for _ in 0..10 {
        let a = rng
            .vec::<5>(1.0)
            .component_mul(&SVector::<f64, 5>::new(3.0, 3.0, 3.0, 0.2, 0.2));
        let j = m.tip_jacobian(&a);
        for k in 0..5 {
            let mut d = SVector::<f64, 5>::zeros();
            d[k] = 1e-6;
            let fd = (m.tip(&(a + d)) - m.tip(&(a - d))) / 2e-6;
            assert!(
                (j.column(k) - fd).norm() < 1e-8,
                "k {k}: {} vs {fd}",
                j.column(k)
            );
        }
    }
}

#[test]
fn modal_ik_reaches_reachable_targets() {
    let opts = DlsOptions::default();
    let mut rng = Lcg(11);
    let inext = Modal::<4>::new(
        ModeFamily::Legendre,
        4,
        ModeFamily::Legendre,
        Quadrature::default(),
    )
    .unwrap();
    let ext = Modal::<5>::new(
        ModeFamily::Legendre,
        3,
        ModeFamily::Legendre,
        Quadrature::default(),
    )
    .unwrap();
    let mut worst: f64 = 0.0;
    let mut iters = 0;
    for _ in 0..20 {
        let t = inext.tip(&rng.vec::<4>(3.0));
        let sol = inext
            .ik_tip(&t, &SVector::zeros(), &SVector::zeros(), &opts)
            .unwrap_or_else(|e| panic!("{t} |t| {} {e}", t.norm()));
        worst = worst.max((inext.tip(&sol.coeffs) - t).norm());
        iters = iters.max(sol.iterations);
        let t = ext.tip(
            &rng.vec::<5>(2.0)
                .component_mul(&SVector::<f64, 5>::new(1.0, 1.0, 1.0, 0.2, 0.1)),
        );
        let sol = ext
            .ik_tip(&t, &SVector::zeros(), &SVector::zeros(), &opts)
            .unwrap_or_else(|e| panic!("{t} {e}"));
        worst = worst.max((ext.tip(&sol.coeffs) - t).norm());
        iters = iters.max(sol.iterations);
    }
    println!("modal IK: worst residual {worst:e}, most iterations {iters}");
    assert!(worst < 1e-10, "{worst:e}");
}

#[test]
fn modal_ik_reports_unreachable_targets() {
    let m = Modal::<3>::new(
        ModeFamily::Legendre,
        3,
        ModeFamily::Legendre,
        Quadrature::default(),
    )
    .unwrap();
    let z = SVector::<f64, 3>::zeros();
    let e = m
        .ik_tip(&Vector2::new(1.3, 0.0), &z, &z, &DlsOptions::default())
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "|tip| = 1.3 exceeds the inextensible length 1"
    );
    assert!(matches!(
        m.ik_tip(&Vector2::new(f64::NAN, 0.0), &z, &z, &DlsOptions::default()),
        Err(BackboneError::NonFiniteTarget { .. })
    ));
    // infeasible coefficients: l = 1 + α ψ0 ≤ 0
    let me = Modal::<3>::new(
        ModeFamily::Legendre,
        2,
        ModeFamily::Legendre,
        Quadrature::default(),
    )
    .unwrap();
    assert!(matches!(
        me.validate(&SVector::<f64, 3>::new(0.0, 0.0, -1.5)),
        Err(BackboneError::NonPositiveExtension { .. })
    ));
}

// ---------------------------------------------------------------- time derivatives, every parametrization

/// ẋ, ẍ at t of x(s; a0 + b sin t) against central finite differences in time (h = 1e-4 and 1e-3).
fn check_rates<const K: usize, B: PlanarBackbone<K>>(
    name: &str,
    bb: &B,
    a0: SVector<f64, K>,
    b: SVector<f64, K>,
) {
    let a_at = |t: f64| a0 + b * t.sin();
    let mut worst: (f64, f64) = (0.0, 0.0);
    for &t in &[0.3, 1.1, 2.0] {
        let (a, ad, add) = (a_at(t), b * t.cos(), -b * t.sin());
        let mut buf = [FrameJet::default(); 5];
        bb.module_rates(&a, &ad, &add, &mut buf).unwrap();
        for (i, fj) in buf.iter().enumerate() {
            let s = i as f64 / 4.0;
            let r = bb.point_rates(s, &a, &ad, &add);
            assert!(
                (r.position - fj.position).norm() < 1e-13
                    && (r.acceleration - fj.acceleration).norm() < 1e-11
            );
            let h = 1e-4;
            let v_fd = (bb.point(s, &a_at(t + h)) - bb.point(s, &a_at(t - h))) / (2.0 * h);
            let h2 = 1e-3;
            let acc_fd = (bb.point(s, &a_at(t + h2)) - bb.point(s, &a_at(t)) * 2.0
                + bb.point(s, &a_at(t - h2)))
                / (h2 * h2);
            let th_fd = (bb.theta(s, &a_at(t + h2)) - 2.0 * bb.theta(s, &a_at(t))
                + bb.theta(s, &a_at(t - h2)))
                / (h2 * h2);
            worst.0 = worst.0.max((fj.velocity - v_fd).norm());
            worst.1 = worst
                .1
                .max((fj.acceleration - acc_fd).norm())
                .max((fj.theta.dd - th_fd).abs());
        }
    }
    println!("{name}: |ẋ − FD| {:e}, |ẍ − FD| {:e}", worst.0, worst.1);
    assert!(worst.0 < 1e-7 && worst.1 < 1e-5, "{name}: {worst:?}");
}

#[test]
fn time_derivatives_match_finite_differences_in_time() {
    check_rates(
        "arc",
        &Arc::new(),
        Vector2::new(1.2, 1.0),
        Vector2::new(0.8, 0.3),
    );
    check_rates(
        "arc near straight",
        &Arc::new(),
        Vector2::new(0.0, 1.0),
        Vector2::new(1e-3, 0.2),
    );
    check_rates(
        "bessel",
        &Bessel::new(),
        Vector2::new(0.7, -0.4),
        Vector2::new(0.5, 0.6),
    );
    let m = Modal::<5>::new(
        ModeFamily::Legendre,
        3,
        ModeFamily::Legendre,
        Quadrature::default(),
    )
    .unwrap();
    check_rates(
        "modal legendre",
        &m,
        SVector::<f64, 5>::new(1.0, -2.0, 0.5, 0.1, 0.05),
        SVector::<f64, 5>::new(0.5, 1.0, -1.0, 0.1, -0.05),
    );
    let f = Modal::<4>::new(
        ModeFamily::Fourier,
        3,
        ModeFamily::Fourier,
        Quadrature::default(),
    )
    .unwrap();
    check_rates(
        "modal fourier",
        &f,
        SVector::<f64, 4>::new(0.5, 3.0, -2.0, 0.1),
        SVector::<f64, 4>::new(1.0, -2.0, 2.0, 0.1),
    );
}

#[test]
fn arc_tip_acceleration_matches_uniform_rotation_oracle() {
    // a1 fixed, a2(t) = 1 + 0.5 t: the tip moves on a ray, ẋ = tip/a2·ȧ2, ẍ = 0
    let arc = Arc::new();
    let a = Vector2::new(1.3, 1.5);
    let r = arc.point_rates(1.0, &a, &Vector2::new(0.0, 0.5), &Vector2::zeros());
    assert!((r.velocity - arc.tip(&a) / 1.5 * 0.5).norm() < 1e-15);
    assert!(r.acceleration.norm() < 1e-15);
    // straight backbone bending at rate ω about the base: ẋ(s) = ȧ1·s²/2 ŷ at a1 = 0, ẍ_x = −ȧ1² s³/3 (Taylor)
    let w = 0.7;
    let r = arc.point_rates(
        0.8,
        &Vector2::new(0.0, 1.0),
        &Vector2::new(w, 0.0),
        &Vector2::zeros(),
    );
    assert!((r.velocity - Vector2::new(0.0, w * 0.64 / 2.0)).norm() < 1e-15);
    assert!((r.acceleration - Vector2::new(-w * w * 0.8f64.powi(3) / 3.0, 0.0)).norm() < 1e-15);
}

// ---------------------------------------------------------------- spatial (paper 001 §2.2, paper 002 §2.2)

#[test]
fn spatial_planar_omega_reproduces_planar_backbone() {
    // 3 Legendre modes per axis (only z used) + 2 Legendre extension modes: K = 11
    let sp = SpatialModal::<11>::new(ModeFamily::Legendre, 3, ModeFamily::Legendre, 400).unwrap();
    let pl = Modal::<5>::new(
        ModeFamily::Legendre,
        3,
        ModeFamily::Legendre,
        Quadrature::default(),
    )
    .unwrap();
    let a = SVector::<f64, 5>::new(2.0, -3.0, 1.5, 0.2, -0.1);
    let mut asp = SVector::<f64, 11>::zeros();
    for k in 0..3 {
        asp[6 + k] = a[k];
    }
    asp[9] = a[3];
    asp[10] = a[4];
    let mut fs = [SpatialFrame::identity(); 5];
    let mut fp = [Frame2::default(); 5];
    sp.module_frames(&asp, &mut fs).unwrap();
    pl.module_frames(&a, &mut fp).unwrap();
    let mut worst: f64 = 0.0;
    for (g, f) in fs.iter().zip(fp.iter()) {
        worst = worst.max((g.position - Vector3::new(f.position.x, f.position.y, 0.0)).norm());
        let (sn, cs) = f.theta.sin_cos();
        let rz = nalgebra::Matrix3::new(cs, -sn, 0.0, sn, cs, 0.0, 0.0, 0.0, 1.0);
        worst = worst.max((g.rotation - rz).norm());
    }
    println!("spatial (ω about z) vs planar modal: worst {worst:e}");
    assert!(worst < 1e-10, "{worst:e}");
}

#[test]
fn spatial_rotation_stays_orthonormal() {
    let sp = SpatialModal::<10>::new(ModeFamily::Fourier, 3, ModeFamily::Legendre, 1000).unwrap();
    let mut rng = Lcg(3);
    let mut worst: f64 = 0.0;
    for _ in 0..5 {
        let mut a = rng.vec::<10>(4.0);
        a[9] *= 0.05;
        let mut fs = [SpatialFrame::identity(); 11];
        sp.module_frames(&a, &mut fs).unwrap();
        for g in &fs {
            worst = worst
                .max((g.rotation.transpose() * g.rotation - nalgebra::Matrix3::identity()).norm());
            assert!((g.rotation.determinant() - 1.0).abs() < 1e-12);
        }
    }
    println!("spatial |RᵀR − I| worst {worst:e}");
    assert!(worst < 1e-12, "{worst:e}");
}

#[test]
fn spatial_constant_omega_gives_the_closed_form_helix() {
    // Fourier mode 0 = 1: ω = (a0, a1, a2) constant, l = 1 + a3 constant
    let sp = SpatialModal::<4>::new(ModeFamily::Fourier, 1, ModeFamily::Fourier, 7).unwrap();
    for (w, eps) in [
        (Vector3::new(1.0, 2.0, 3.0), 0.2),
        (Vector3::new(0.0, 0.0, 1e-5), -0.1),
        (Vector3::new(4.0, -1.0, 0.5), 0.0),
    ] {
        let a = SVector::<f64, 4>::new(w.x, w.y, w.z, eps);
        let l = 1.0 + eps;
        // helix oracle: R(σ)e1 rotates about ŵ at rate |w|: x(s) = l[(e1·ŵ)ŵ s + sin(|w|s)/|w| e⊥ + (1 − cos|w|s)/|w| ŵ×e⊥]
        let wn = w.norm();
        let wh = w / wn;
        let e1 = Vector3::x();
        let par = wh * e1.dot(&wh);
        let perp = e1 - par;
        for &s in &[0.25, 0.6, 1.0] {
            let oracle = (par * s
                + perp * ((wn * s).sin() / wn)
                + wh.cross(&perp) * (2.0 * (0.5 * wn * s).sin().powi(2) / wn))
                * l;
            let tangent = par + perp * (wn * s).cos() + wh.cross(&perp) * (wn * s).sin();
            let g = sp.frame(s, &a);
            assert!(
                (g.position - oracle).norm() < 1e-12,
                "{w} s {s}: {:e}",
                (g.position - oracle).norm()
            );
            assert!((g.rotation.column(0) - tangent).norm() < 1e-12);
        }
        // every module of a uniform helix is the same rigid transform
        let mut fs = [SpatialFrame::identity(); 6];
        let mut rel = [SpatialFrame::identity(); 5];
        sp.module_frames(&a, &mut fs).unwrap();
        relative_transforms(&fs, &mut rel).unwrap();
        for r in &rel[1..] {
            assert!(
                (r.rotation - rel[0].rotation).norm() < 1e-12
                    && (r.position - rel[0].position).norm() < 1e-12
            );
        }
        for i in 0..5 {
            let back = fs[i].compose(&rel[i]);
            assert!((back.position - fs[i + 1].position).norm() < 1e-14);
        }
    }
}

#[test]
fn spatial_magnus_converges_at_order_4() {
    let a = SVector::<f64, 9>::from_column_slice(&[1.0, 2.0, -1.0, -2.0, 1.5, 0.5, 3.0, -1.0, 2.0]);
    let fine = SpatialModal::<9>::new(ModeFamily::Legendre, 3, ModeFamily::Legendre, 1024)
        .unwrap()
        .frame(1.0, &a);
    let errs: Vec<f64> = [4usize, 8, 16]
        .iter()
        .map(|&n| {
            let g = SpatialModal::<9>::new(ModeFamily::Legendre, 3, ModeFamily::Legendre, n)
                .unwrap()
                .frame(1.0, &a);
            (g.position - fine.position).norm() + (g.rotation - fine.rotation).norm()
        })
        .collect();
    let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    println!("spatial Magnus errors {errs:?}, orders {orders:?}");
    assert!((orders[1] - 4.0).abs() < 0.5, "{orders:?}");
}

#[test]
fn spatial_ik_round_trip_and_unreachable() {
    let sp = SpatialModal::<7>::new(ModeFamily::Legendre, 2, ModeFamily::Legendre, 64).unwrap();
    let mut rng = Lcg(5);
    let opts = DlsOptions::default();
    let mut worst: f64 = 0.0;
    for _ in 0..10 {
        let mut a = rng.vec::<7>(2.0);
        a[6] *= 0.1;
        let t = sp.tip(&a);
        let sol = sp
            .ik_tip(&t, &SVector::zeros(), &SVector::zeros(), &opts)
            .unwrap();
        worst = worst.max((sp.tip(&sol.coeffs) - t).norm());
    }
    println!("spatial IK worst residual {worst:e}");
    assert!(worst < 1e-10, "{worst:e}");
    let inext = SpatialModal::<6>::new(ModeFamily::Legendre, 2, ModeFamily::Legendre, 64).unwrap();
    let z = SVector::<f64, 6>::zeros();
    let e = inext
        .ik_tip(&Vector3::new(0.0, 1.3, 0.0), &z, &z, &opts)
        .unwrap_err();
    assert_eq!(
        e,
        BackboneError::BeyondLength {
            distance: 1.3,
            length: 1.0
        }
    );
}

#[test]
fn spatial_jacobian_matches_finite_differences() {
    let sp = SpatialModal::<7>::new(ModeFamily::Legendre, 2, ModeFamily::Fourier, 128).unwrap();
    let a = SVector::<f64, 7>::from_column_slice(&[1.0, -0.5, 2.0, 0.3, -1.0, 1.5, 0.1]);
    let (_, j) = sp.tip_and_jacobian(&a);
    for k in 0..7 {
        let mut d = SVector::<f64, 7>::zeros();
        d[k] = 1e-6;
        let fd = (sp.tip(&(a + d)) - sp.tip(&(a - d))) / 2e-6;
        assert!(
            (j.column(k) - fd).norm() < 1e-6,
            "k {k}: {} vs {fd}",
            j.column(k)
        );
    }
}

// ---------------------------------------------------------------- no allocation in evaluation

mod counting {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    pub struct Counting;
    thread_local! {
        pub static ON: Cell<bool> = const { Cell::new(false) };
        pub static COUNT: Cell<u64> = const { Cell::new(0) };
    }
    fn note() {
        let _ = ON.try_with(|on| {
            if on.get() {
                let _ = COUNT.try_with(|c| c.set(c.get() + 1));
            }
        });
    }
    // SAFETY: forwards to the system allocator; the bookkeeping uses const thread-locals without destructors.
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, l: Layout) -> *mut u8 {
            note();
            unsafe { System.alloc(l) }
        }
        unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
            unsafe { System.dealloc(p, l) }
        }
        unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
            note();
            unsafe { System.realloc(p, l, n) }
        }
    }
    /// Allocations made by `f` on this thread.
    pub fn count(f: impl FnOnce()) -> u64 {
        COUNT.with(|c| c.set(0));
        ON.with(|o| o.set(true));
        f();
        ON.with(|o| o.set(false));
        COUNT.with(|c| c.get())
    }
}

#[global_allocator]
static ALLOC: counting::Counting = counting::Counting;

#[test]
fn evaluation_allocates_nothing() {
    let m = Modal::<5>::new(
        ModeFamily::Legendre,
        3,
        ModeFamily::Fourier,
        Quadrature::default(),
    )
    .unwrap();
    let a = SVector::<f64, 5>::new(1.0, -2.0, 0.5, 0.1, 0.05);
    let ad = SVector::<f64, 5>::new(0.3, 0.1, -0.2, 0.01, 0.0);
    let mut frames = [Frame2::default(); 101];
    let mut rates = [FrameJet::default(); 101];
    let sp = SpatialModal::<7>::new(ModeFamily::Legendre, 2, ModeFamily::Legendre, 64).unwrap();
    let asp = SVector::<f64, 7>::from_column_slice(&[1.0, -0.5, 2.0, 0.3, -1.0, 1.5, 0.1]);
    let mut sframes = [SpatialFrame::identity(); 11];
    let mut rel = [SpatialFrame::identity(); 10];
    let arc = Arc::new();
    let bes = Bessel::new();
    let mut sink = 0.0;
    let n = counting::count(|| {
        m.module_frames(&a, &mut frames).unwrap();
        m.module_rates(&a, &ad, &ad, &mut rates).unwrap();
        sink += m.tip_jacobian(&a)[(0, 0)] + m.point_rates(0.4, &a, &ad, &ad).acceleration.x;
        arc.module_rates(
            &Vector2::new(1.0, 1.1),
            &Vector2::new(0.2, 0.1),
            &Vector2::zeros(),
            &mut rates,
        )
        .unwrap();
        bes.module_rates(
            &Vector2::new(1.0, 0.3),
            &Vector2::new(0.2, 0.1),
            &Vector2::zeros(),
            &mut rates,
        )
        .unwrap();
        sink += arc.ik_tip(&Vector2::new(0.5, 0.3)).unwrap()[0]
            + bes.ik_tip(&Vector2::new(0.5, 0.3)).unwrap()[0];
        sp.module_frames(&asp, &mut sframes).unwrap();
        relative_transforms(&sframes, &mut rel).unwrap();
        sink += sp.tip_and_jacobian(&asp).1[(0, 0)];
    });
    assert!(sink.is_finite());
    // the counter itself sees allocations
    assert!(counting::count(|| drop(std::hint::black_box(vec![1u8; 8]))) >= 1);
    assert_eq!(n, 0, "evaluation allocated {n} times");
}

/// Richardson-extrapolated central differences in time of f along a(t) = a + ȧt + ät²/2 (first and second
/// derivative, O(h⁴)).
fn fd_time<const K: usize, T>(
    a: &SVector<f64, K>,
    ad: &SVector<f64, K>,
    add: &SVector<f64, K>,
    h: f64,
    f: impl Fn(&SVector<f64, K>) -> T,
) -> (T, T)
where
    T: Copy
        + std::ops::Sub<Output = T>
        + std::ops::Add<Output = T>
        + std::ops::Mul<f64, Output = T>,
{
    let at = |t: f64| f(&(a + ad * t + add * (0.5 * t * t)));
    let (p1, m1, p2, m2, z) = (at(h), at(-h), at(2.0 * h), at(-2.0 * h), at(0.0));
    let d1h = (p1 - m1) * (0.5 / h);
    let d12 = (p2 - m2) * (0.25 / h);
    let d2h = (p1 + m1 - z * 2.0) * (1.0 / (h * h));
    let d22 = (p2 + m2 - z * 2.0) * (0.25 / (h * h));
    (
        d1h * (4.0 / 3.0) - d12 * (1.0 / 3.0),
        d2h * (4.0 / 3.0) - d22 * (1.0 / 3.0),
    )
}

/// The exact time jets of the Magnus integration (R, Ṙ, R̈, x, ẋ, ẍ, angular velocity and acceleration) against
/// finite differences of the integrator's own output along a(t), at every module frame of a fully spatial,
/// extensible backbone; their values are bitwise the plain `module_frames`.
#[test]
fn spatial_frame_jets_match_finite_differences() {
    use continuum_control::model::backbone::spatial::SpatialFrameJet;
    let sp = SpatialModal::<9>::new(ModeFamily::Legendre, 2, ModeFamily::Legendre, 48).unwrap();
    let mut rng = Lcg(11);
    let mut worst = [0.0f64; 6];
    for _ in 0..4 {
        let mut a = rng.vec::<9>(2.5);
        let ad = rng.vec::<9>(1.5);
        let add = rng.vec::<9>(3.0);
        for k in 6..9 {
            a[k] *= 0.1;
        }
        let n = 5;
        let mut jets = [SpatialFrameJet::identity(); 6];
        let mut frames = [SpatialFrame::identity(); 6];
        sp.module_frame_jets(&a, &ad, &add, &mut jets).unwrap();
        sp.module_frames(&a, &mut frames).unwrap();
        for i in 0..=n {
            assert_eq!(jets[i].frame(), frames[i]);
            let h = 1e-3;
            // the same Magnus grid as module_frames (module by module)
            let fr = |c: &SVector<f64, 9>| {
                let mut f = [SpatialFrame::identity(); 6];
                sp.module_frames(c, &mut f).unwrap();
                f[i]
            };
            let (xd, xdd) = fd_time(&a, &ad, &add, h, |c| fr(c).position);
            let (rd, rdd) = fd_time(&a, &ad, &add, h, |c| fr(c).rotation);
            // d/dt of the jets' own angular velocity along a(t), ȧ(t) = ȧ + ät: checks the angular
            // acceleration independently of R̈
            let w_at = |t: f64| {
                let mut f = [SpatialFrameJet::identity(); 6];
                let c = a + ad * t + add * (0.5 * t * t);
                sp.module_frame_jets(&c, &(ad + add * t), &add, &mut f)
                    .unwrap();
                f[i].angular_velocity()
            };
            let wd = ((w_at(h) - w_at(-h)) * (4.0 / 3.0) * (0.5 / h))
                - ((w_at(2.0 * h) - w_at(-2.0 * h)) * (1.0 / 3.0) * (0.25 / h));
            let j = &jets[i];
            let rel = |e: f64, sc: f64| e / sc.max(1.0);
            for (w, e) in worst.iter_mut().zip([
                rel((j.position.d - xd).norm(), xd.norm()),
                rel((j.position.dd - xdd).norm(), xdd.norm()),
                rel((j.rotation.d - rd).norm(), rd.norm()),
                rel((j.rotation.dd - rdd).norm(), rdd.norm()),
                rel(
                    (j.angular_velocity() - vee(&(rd * frames[i].rotation.transpose()))).norm(),
                    rd.norm(),
                ),
                rel((j.angular_acceleration() - wd).norm(), wd.norm()),
            ]) {
                *w = w.max(e);
            }
        }
    }
    println!(
        "spatial jets vs FD (relative): ẋ {:.1e}, ẍ {:.1e}, Ṙ {:.1e}, R̈ {:.1e}, ω {:.1e}, ω̇ {:.1e}",
        worst[0], worst[1], worst[2], worst[3], worst[4], worst[5]
    );
    // first derivatives: FD truncation + rounding ~1e-12; second: rounding ε|x|/h² ~1e-10 (h = 1e-3 s)
    assert!(
        [0, 2, 4, 5].iter().all(|&k| worst[k] < 1e-10) && worst[1] < 1e-8 && worst[3] < 1e-8,
        "{worst:?}"
    );
}

/// The position-only transport the quadrature nodes use (`transport_position`, `transport_position_jet`: the last
/// Magnus step through `se3_exp_position`, cross products instead of the rotation) is the full transport's position
/// and jets to rounding — one step and several steps, both branches of B(q), C(q) (|w| below and above 1) — and the
/// jet's value is bitwise the plain position-only transport.
#[test]
fn position_only_transport_equals_the_full_transport() {
    use continuum_control::model::backbone::spatial::{se3_exp, se3_exp_position};
    let sp = SpatialModal::<9>::new(ModeFamily::Legendre, 2, ModeFamily::Legendre, 16).unwrap();
    let mut rng = Lcg(5);
    let mut worst = [0.0f64; 4];
    for _ in 0..6 {
        let a = rng.vec::<9>(3.0) * 0.4;
        let ad = rng.vec::<9>(1.5);
        let add = rng.vec::<9>(3.0);
        // the base frame jet of a module at s = 0.2, then nodes 0.01 (one step) and 0.31 (five steps) further
        let g = sp.frame_jet(0.2, &a, &ad, &add);
        for s1 in [0.21, 0.51, 0.95] {
            let full = sp.transport_jet(&g, 0.2, s1, &a, &ad, &add).position;
            let pos = sp.transport_position_jet(&g, 0.2, s1, &a, &ad, &add);
            let plain = sp.transport_position(&g.frame(), 0.2, s1, &a);
            assert_eq!(pos.v, plain, "value bits at s1 = {s1}");
            let rel = |x: Vector3<f64>, y: Vector3<f64>| (x - y).norm() / y.norm().max(1.0);
            for (w, e) in worst.iter_mut().zip([
                rel(plain, sp.transport(&g.frame(), 0.2, s1, &a).position),
                rel(pos.v, full.v),
                rel(pos.d, full.d),
                rel(pos.dd, full.dd),
            ]) {
                *w = w.max(e);
            }
        }
    }
    // the two exponentials' translations for small and large rotation angles
    for w in [
        Vector3::new(1e-4, -2e-4, 3e-4),
        Vector3::new(0.5, -0.3, 0.6),
        Vector3::new(1.4, 2.1, -0.7),
    ] {
        let v = Vector3::new(0.9, 0.2, -0.1);
        let e = (se3_exp_position(&v, &w) - se3_exp(&v, &w).position).norm();
        assert!(e < 1e-15, "|w| = {}: {e:e}", w.norm());
    }
    println!(
        "position-only vs full transport (relative): x {:.1e} (jet {:.1e}), ẋ {:.1e}, ẍ {:.1e}",
        worst[0], worst[1], worst[2], worst[3]
    );
    assert!(worst.iter().all(|&e| e < 1e-13), "{worst:?}");
}

fn vee(m: &nalgebra::Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        0.5 * (m[(2, 1)] - m[(1, 2)]),
        0.5 * (m[(0, 2)] - m[(2, 0)]),
        0.5 * (m[(1, 0)] - m[(0, 1)]),
    )
}

/// Bending about z only (same Legendre curvature and extension modes as a planar Modal): the spatial frame jets
/// equal the exact planar jets of the PlanarBackbone trait (x, ẋ, ẍ in the x–y plane, z parts 0, angular
/// velocity (0, 0, θ̇), angular acceleration (0, 0, θ̈)) to the Magnus discretisation error.
#[test]
fn spatial_frame_jets_reproduce_planar_jets() {
    use continuum_control::model::backbone::spatial::SpatialFrameJet;
    let sp = SpatialModal::<11>::new(ModeFamily::Legendre, 3, ModeFamily::Legendre, 400).unwrap();
    let pl = Modal::<5>::new(
        ModeFamily::Legendre,
        3,
        ModeFamily::Legendre,
        Quadrature::default(),
    )
    .unwrap();
    let emb = |v: &SVector<f64, 5>| {
        let mut o = SVector::<f64, 11>::zeros();
        for k in 0..3 {
            o[6 + k] = v[k];
        }
        o[9] = v[3];
        o[10] = v[4];
        o
    };
    let a = SVector::<f64, 5>::new(2.0, -3.0, 1.5, 0.2, -0.1);
    let ad = SVector::<f64, 5>::new(-1.2, 0.8, 2.0, 0.3, 0.2);
    let add = SVector::<f64, 5>::new(3.0, -1.0, 0.5, -0.6, 0.4);
    let n = 4;
    let mut js = [SpatialFrameJet::identity(); 5];
    let mut jp = [FrameJet::default(); 5];
    sp.module_frame_jets(&emb(&a), &emb(&ad), &emb(&add), &mut js)
        .unwrap();
    pl.module_rates(&a, &ad, &add, &mut jp).unwrap();
    let mut worst = [0.0f64; 4];
    let mut sc = [0.0f64; 4];
    for (g, p) in js.iter().zip(jp.iter()).take(n + 1) {
        let e3 = |v: &Vec2| Vector3::new(v.x, v.y, 0.0);
        let errs = [
            (g.position.d - e3(&p.velocity)).norm(),
            (g.position.dd - e3(&p.acceleration)).norm(),
            (g.angular_velocity() - Vector3::new(0.0, 0.0, p.theta.d)).norm(),
            (g.angular_acceleration() - Vector3::new(0.0, 0.0, p.theta.dd)).norm(),
        ];
        let scales = [
            p.velocity.norm(),
            p.acceleration.norm(),
            p.theta.d.abs(),
            p.theta.dd.abs(),
        ];
        for k in 0..4 {
            worst[k] = worst[k].max(errs[k]);
            sc[k] = sc[k].max(scales[k]);
        }
    }
    let rel: Vec<f64> = worst.iter().zip(&sc).map(|(w, s)| w / s).collect();
    println!(
        "spatial jets (ω about z) vs planar jets, relative: ẋ {:.1e}, ẍ {:.1e}, θ̇ {:.1e}, θ̈ {:.1e}",
        rel[0], rel[1], rel[2], rel[3]
    );
    assert!(sc.iter().all(|s| *s > 0.1), "non-trivial motion {sc:?}");
    assert!(rel.iter().all(|r| *r < 1e-9), "{rel:?}");
}
