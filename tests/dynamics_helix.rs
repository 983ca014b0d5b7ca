//! Oracles of the helix closed form (`model::dynamics::helix`, paper 002 §2.3.2 specialised to the spatial arc):
//! planar reduction to the arc's closed form, closed form = spatial quadrature, exact statics against an
//! independent RK4 integration, the momentum balance by finite differences of positions only, O(1/n) convergence
//! to the 3-D plate chain, and Stewart legs that balance every cut wrench.

use continuum_control::model::backbone::arc::Arc;
use continuum_control::model::backbone::helix::{Helix, HelixCoeffs};
use continuum_control::model::backbone::modal::ModeFamily;
use continuum_control::model::backbone::spatial::{SpatialFrame, SpatialModal};
use continuum_control::model::backbone::Quadrature;
use continuum_control::model::dynamics::helix::{HelixDynamics, HelixDynamicsConfig};
use continuum_control::model::dynamics::spatial::{
    SpatialCutWrench, SpatialDynamics, SpatialDynamicsConfig, SpatialMassModel, StewartConfig,
};
use continuum_control::model::dynamics::{
    Density, DynamicsConfig, MassModel, Payload, PlanarDynamics, TrussConfig,
};
use nalgebra::{Matrix3, Vector2, Vector3, Vector4};

type V3 = Vector3<f64>;

fn mass(g: V3, payload: f64, ext: V3) -> SpatialMassModel {
    SpatialMassModel {
        density: Density::uniform(2.0).unwrap(),
        payload_mass: payload,
        gravity: g,
        external_load: ext,
    }
}

fn helix_ws(n: usize, m: SpatialMassModel) -> HelixDynamics {
    HelixDynamics::new(HelixDynamicsConfig {
        modules: n,
        mass: m,
        stewart: StewartConfig::default(),
    })
    .unwrap()
}

fn scale(c: &[SpatialCutWrench]) -> (f64, f64) {
    let sf = c.iter().map(|w| w.force.norm()).fold(0.0, f64::max);
    let sm = c.iter().map(|w| w.moment.norm()).fold(0.0, f64::max);
    (sf, sm)
}

fn dev(a: &[SpatialCutWrench], b: &[SpatialCutWrench]) -> (f64, f64) {
    let (sf, sm) = scale(b);
    let mut e = (0.0f64, 0.0f64);
    for (x, y) in a.iter().zip(b) {
        e.0 = e.0.max((x.force - y.force).norm() / sf);
        e.1 = e.1.max((x.moment - y.moment).norm() / sm);
    }
    e
}

fn motions() -> [(HelixCoeffs, HelixCoeffs, HelixCoeffs); 3] {
    [
        (
            Vector4::new(0.7, -1.1, 2.3, 0.15),
            Vector4::new(0.4, -0.8, 0.3, 0.2),
            Vector4::new(-1.0, 0.5, 2.0, -0.3),
        ),
        (
            Vector4::new(-2.0, 0.5, 3.5, -0.25),
            Vector4::new(1.5, 0.0, -0.7, 0.1),
            Vector4::new(0.3, -2.5, 1.0, 0.6),
        ),
        (
            Vector4::new(1e-6, 0.0, -2e-6, 0.0),
            Vector4::new(0.5, 0.5, 0.5, 0.0),
            Vector4::new(0.0, 1.0, 0.0, 0.2),
        ),
    ]
}

/// ω = (0, 0, a1), 1 + ε = a2: the helix closed form gives the arc closed form's forces and moments (rates and
/// accelerations included), F_z = N_x = N_y = 0, and its Stewart legs are those that carry the arc's wrenches at the
/// arc's own frames embedded in 3-D (the planar truss has 3 legs, the Stewart module 6: the leg loads compared are
/// the Stewart projection of the planar solution).
#[test]
fn planar_helix_is_the_arc() {
    let n = 7;
    let arc = Arc::new();
    let mut pm = MassModel::uniform(2.0, Vector2::new(0.0, -9.81)).unwrap();
    pm.payload = Payload {
        mass: 0.2,
        inertia: 0.0,
    };
    pm.external_load = Vector2::new(0.1, 0.3);
    let mut cfg = DynamicsConfig::new(n, pm);
    cfg.truss = TrussConfig::default();
    let mut pw = PlanarDynamics::new(cfg).unwrap();
    let mut hw = helix_ws(
        n,
        mass(V3::new(0.0, -9.81, 0.0), 0.2, V3::new(0.1, 0.3, 0.0)),
    );
    let st = StewartConfig::default();
    let mut worst = [0.0f64; 3];
    for &(a1, a2, r1, r2, q1, q2) in &[
        (1.2, 1.1, 0.0, 0.0, 0.0, 0.0),
        (1.2, 1.1, 0.5, -0.3, 1.5, 2.0),
        (-2.9, 0.8, -1.0, 0.2, -0.4, 0.7),
        (1e-7, 1.3, 2.0, 0.0, 1.0, 0.5),
    ] {
        let (a, ad, add) = (
            Vector2::new(a1, a2),
            Vector2::new(r1, r2),
            Vector2::new(q1, q2),
        );
        let p = pw.compute_arc(&arc, &a, &ad, &add).unwrap().to_vec();
        let rates = pw.module_rates().to_vec();
        let h = hw
            .compute(
                &Helix,
                &Helix::from_arc(a1, a2),
                &Vector4::new(0.0, 0.0, r1, r2),
                &Vector4::new(0.0, 0.0, q1, q2),
            )
            .unwrap()
            .to_vec();
        let sf = p.iter().map(|c| c.force.norm()).fold(0.0, f64::max);
        let sm = p.iter().map(|c| c.moment.abs()).fold(0.0, f64::max);
        let emb = |k: usize| {
            let (s, c) = rates[k].theta.v.sin_cos();
            SpatialFrame {
                rotation: Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
                position: V3::new(rates[k].position.x, rates[k].position.y, 0.0),
            }
        };
        let mut sl = 0.0f64;
        let mut legs = vec![0.0; 6 * n];
        for i in 0..n {
            let cut = SpatialCutWrench {
                force: V3::new(p[i].force.x, p[i].force.y, 0.0),
                moment: V3::new(0.0, 0.0, p[i].moment),
            };
            let (f, _) = st.project(&emb(i), &emb(i + 1), &cut);
            legs[6 * i..6 * i + 6].copy_from_slice(&f);
            sl = f.iter().fold(sl, |m, v| m.max(v.abs()));
        }
        for (c, q) in p.iter().zip(&h) {
            let ef = (Vector2::new(q.force.x, q.force.y) - c.force)
                .norm()
                .max(q.force.z.abs())
                / sf;
            let em = (q.moment.z - c.moment)
                .abs()
                .max(q.moment.x.abs())
                .max(q.moment.y.abs())
                / sm;
            worst[0] = worst[0].max(ef);
            worst[1] = worst[1].max(em);
        }
        for (x, y) in hw.member_forces().iter().zip(&legs) {
            worst[2] = worst[2].max((x - y).abs() / sl);
        }
    }
    println!(
        "planar helix vs arc (relative): F {:.2e}, N {:.2e}, legs {:.2e}",
        worst[0], worst[1], worst[2]
    );
    assert!(worst.iter().all(|&e| e < 1e-9), "{worst:?}");
}

/// The closed form equals the spatial quadrature (SpatialDynamics on the same constant twist: SpatialModal with one
/// constant mode per axis and a constant ε, exact for helices; Gauss–Legendre 8 × 8 per unit s; exact jets),
/// wrenches and leg forces, on fully spatial helices in motion with payload, gravity and an external load.
#[test]
fn closed_form_equals_spatial_quadrature() {
    let sp = SpatialModal::<4>::new(ModeFamily::Legendre, 1, ModeFamily::Legendre, 16).unwrap();
    let g = V3::new(0.3, -9.81, 1.2);
    let ext = V3::new(0.1, 0.3, -0.2);
    let mut worst = [0.0f64; 3];
    for n in [1usize, 5, 40] {
        let mut q = SpatialDynamics::<4>::new(SpatialDynamicsConfig {
            modules: n,
            mass: mass(g, 0.2, ext),
            stewart: StewartConfig::default(),
            quadrature: Quadrature::new(8, 8).unwrap(),
            fd_step: 2e-3,
        })
        .unwrap();
        let mut h = helix_ws(n, mass(g, 0.2, ext));
        for (a, ad, add) in motions() {
            let cq = q.compute(&sp, &a, &ad, &add).unwrap().to_vec();
            let ch = h.compute(&Helix, &a, &ad, &add).unwrap().to_vec();
            let (ef, em) = dev(&ch, &cq);
            let sl = q.member_forces().iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let el = h
                .member_forces()
                .iter()
                .zip(q.member_forces())
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs() / sl));
            worst = [worst[0].max(ef), worst[1].max(em), worst[2].max(el)];
        }
    }
    // a tightly wound helix (|ω| ≈ 21 rad, three turns) in one and two modules: the module moments' Gauss rule
    // must split the module (bandwidth 2|ω|), the reference gets 64 panels per unit s
    let wound = (
        Vector4::new(12.0, -9.0, 15.0, 0.3),
        Vector4::new(1.0, 2.0, -1.5, 0.1),
        Vector4::new(-3.0, 0.5, 2.0, 0.2),
    );
    for n in [1usize, 2] {
        let mut q = SpatialDynamics::<4>::new(SpatialDynamicsConfig {
            modules: n,
            mass: mass(g, 0.2, ext),
            stewart: StewartConfig::default(),
            quadrature: Quadrature::new(64, 8).unwrap(),
            fd_step: 2e-3,
        })
        .unwrap();
        let mut h = helix_ws(n, mass(g, 0.2, ext));
        let (a, ad, add) = wound;
        let cq = q.compute(&sp, &a, &ad, &add).unwrap().to_vec();
        let ch = h.compute(&Helix, &a, &ad, &add).unwrap().to_vec();
        let (ef, em) = dev(&ch, &cq);
        worst = [worst[0].max(ef), worst[1].max(em), worst[2]];
    }
    println!(
        "helix closed form vs spatial quadrature (relative): F {:.2e}, N {:.2e}, legs {:.2e}",
        worst[0], worst[1], worst[2]
    );
    assert!(worst.iter().all(|&e| e < 1e-11), "{worst:?}");
}

/// RK4 of R′ = R[ω]×, x′ = l R e1, Q′ = x (Q = ∫₀ˢ x) — independent of the exponential — at s = i/n.
fn rk4_moments(a: &HelixCoeffs, n: usize, per: usize) -> Vec<(V3, V3)> {
    let w = V3::new(a[0], a[1], a[2]);
    let l = 1.0 + a[3];
    let hat = |v: &V3| Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0);
    let wh = hat(&w);
    let f = |r: &Matrix3<f64>, x: &V3| (r * wh, r.column(0) * l, *x);
    let (mut r, mut x, mut q) = (Matrix3::identity(), V3::zeros(), V3::zeros());
    let h = 1.0 / (n * per) as f64;
    let mut out = vec![(x, q)];
    for _ in 0..n {
        for _ in 0..per {
            let (r1, x1, q1) = f(&r, &x);
            let (r2, x2, q2) = f(&(r + r1 * (0.5 * h)), &(x + x1 * (0.5 * h)));
            let (r3, x3, q3) = f(&(r + r2 * (0.5 * h)), &(x + x2 * (0.5 * h)));
            let (r4, x4, q4) = f(&(r + r3 * h), &(x + x3 * h));
            r += (r1 + r2 * 2.0 + r3 * 2.0 + r4) * (h / 6.0);
            x += (x1 + x2 * 2.0 + x3 * 2.0 + x4) * (h / 6.0);
            q += (q1 + q2 * 2.0 + q3 * 2.0 + q4) * (h / 6.0);
        }
        out.push((x, q));
    }
    out
}

/// Statics: F_i = −(1 − σ)(ρg + b_ext) − m_p g exactly (base force = total weight), and
/// N_i = −(P(σ) − (1 − σ)x_σ) × b − (x(1) − x_σ) × m_p g with P(σ) = ∫_σ^1 x from the RK4 integration.
#[test]
fn statics_are_exact() {
    let n = 8;
    let g = V3::new(0.5, -9.81, 2.0);
    let ext = V3::new(0.1, 0.3, -0.2);
    let mp = 0.3;
    let mut h = helix_ws(n, mass(g, mp, ext));
    let z = HelixCoeffs::zeros();
    let mut worst = [0.0f64; 2];
    for (a, _, _) in motions() {
        let c = h.compute(&Helix, &a, &z, &z).unwrap().to_vec();
        let mom = rk4_moments(&a, n, 4000);
        let b = g * 2.0 + ext;
        let (x1, q1) = mom[n];
        let sf = (b + g * mp).norm();
        let sm = c.iter().map(|w| w.moment.norm()).fold(1e-300, f64::max);
        for i in 0..n {
            let s = i as f64 / n as f64;
            let fe = -b * (1.0 - s) - g * mp;
            let (xs, qs) = mom[i];
            let ne = -(q1 - qs - xs * (1.0 - s)).cross(&b) - (x1 - xs).cross(&(g * mp));
            worst[0] = worst[0].max((c[i].force - fe).norm() / sf);
            worst[1] = worst[1].max((c[i].moment - ne).norm() / sm);
        }
    }
    println!(
        "helix statics: F vs weight {:.2e}, N vs RK4 {:.2e} (relative)",
        worst[0], worst[1]
    );
    assert!(worst[0] < 1e-13 && worst[1] < 1e-11, "{worst:?}");
}

/// The momentum balance at the base from positions only (no jets): with g = b_ext = 0 and no payload,
/// F_0 = ρ d²/dt² ∫x and N_0 = ρ ∫ x × ẍ, ẍ by central differences of x(s; a(t)), a(t) = a + ȧt + ät²/2, at
/// 24-point Gauss nodes.
#[test]
fn base_wrench_matches_finite_differences_of_positions() {
    let mut h = helix_ws(3, mass(V3::zeros(), 0.0, V3::zeros()));
    let quad = Quadrature::new(4, 12).unwrap();
    let dt = 1e-4;
    let mut worst = 0.0f64;
    for (a, ad, add) in motions() {
        let c = h.compute(&Helix, &a, &ad, &add).unwrap()[0];
        let at = |t: f64| a + ad * t + add * (0.5 * t * t);
        let (mut f, mut m) = (V3::zeros(), V3::zeros());
        quad.for_each(0.0, 1.0, |s, w| {
            let x = |t: f64| Helix.point(s, &at(t));
            let acc = (x(dt) - x(0.0) * 2.0 + x(-dt)) / (dt * dt);
            f += acc * (2.0 * w);
            m += x(0.0).cross(&acc) * (2.0 * w);
        });
        let sc = c.force.norm().max(c.moment.norm()).max(1e-3);
        worst = worst
            .max((c.force - f).norm() / sc)
            .max((c.moment - m).norm() / sc);
    }
    println!("helix base wrench vs FD of positions: {worst:.2e} (relative)");
    assert!(worst < 1e-5, "{worst}");
}

/// Continuum vs the 3-D plate chain (point masses ρ/n at g(k/n), exact accelerations): the difference is O(1/n)
/// (halves as n doubles).
#[test]
fn continuum_converges_to_the_plate_chain_as_one_over_n() {
    let (a, ad, add) = motions()[0];
    let m = mass(V3::new(0.3, -9.81, 1.2), 0.2, V3::new(0.1, 0.3, -0.2));
    let mut errs = Vec::new();
    for n in [8usize, 16, 32, 64, 128] {
        let mut h = helix_ws(n, m);
        let cf = h.compute(&Helix, &a, &ad, &add).unwrap().to_vec();
        let ne = h
            .compute_newton_euler(&Helix, &a, &ad, &add)
            .unwrap()
            .to_vec();
        let (ef, em) = dev(&cf, &ne);
        errs.push(ef.max(em));
    }
    let ratios: Vec<f64> = errs.windows(2).map(|w| w[1] / w[0]).collect();
    println!("helix continuum vs plate chain: errors {errs:.3?}, ratios {ratios:.3?}");
    assert!(
        ratios.iter().all(|r| (0.4..0.6).contains(r)),
        "{errs:?} {ratios:?}"
    );
}

/// The Stewart legs of every module, from the module frames in closed form (not the recursion), balance the cut
/// wrench: Σ f_k e_k = F_i, Σ (b_k − x_i) × f_k e_k = N_i; they equal the general 6 × 6 projection of each module;
/// the recursive frames equal the closed-form ones at n = 1000.
#[test]
fn stewart_legs_balance_every_cut_and_frames_do_not_drift() {
    let st = StewartConfig::default();
    for n in [6usize, 1000] {
        let mut h = helix_ws(
            n,
            mass(V3::new(0.3, -9.81, 1.2), 0.2, V3::new(0.1, 0.3, -0.2)),
        );
        let (a, ad, add) = motions()[1];
        let cuts = h.compute(&Helix, &a, &ad, &add).unwrap().to_vec();
        let legs = h.member_forces().to_vec();
        assert!(h.status().iter().all(|s| !s.singular && !s.saturated));
        let (mut res, mut gen, mut drift) = (0.0f64, 0.0f64, 0.0f64);
        for i in 0..n {
            let b = Helix.frame(i as f64 / n as f64, &a);
            let t = Helix.frame((i + 1) as f64 / n as f64, &a);
            let (mut f, mut m) = (V3::zeros(), V3::zeros());
            for (k, (v, arm)) in st.legs(&b, &t).iter().enumerate() {
                let e = v / v.norm();
                f += e * legs[6 * i + k];
                m += arm.cross(&(e * legs[6 * i + k]));
            }
            let sc = cuts[i].force.norm() + cuts[i].moment.norm() / st.base_radius;
            res = res
                .max((f - cuts[i].force).norm() / sc)
                .max((m - cuts[i].moment).norm() / st.base_radius / sc);
            let (g, _) = st.project(&b, &t, &cuts[i]);
            let sl = g.iter().fold(0.0f64, |x, v| x.max(v.abs()));
            for k in 0..6 {
                gen = gen.max((g[k] - legs[6 * i + k]).abs() / sl);
            }
            let fr = &h.frames()[i];
            drift = drift
                .max((fr.rotation - b.rotation).amax())
                .max((fr.position - b.position).amax());
        }
        println!(
            "n = {n}: Stewart balance residual {res:.2e}, vs general projection {gen:.2e}, frame drift {drift:.2e}"
        );
        assert!(
            res < 1e-12 && gen < 1e-9 && drift < 1e-12,
            "{res} {gen} {drift}"
        );
    }
}

#[test]
fn bad_input_is_refused() {
    let mut h = helix_ws(4, mass(V3::zeros(), 0.0, V3::zeros()));
    let z = HelixCoeffs::zeros();
    assert!(h
        .compute(&Helix, &Vector4::new(0.0, 0.0, 1.0, -1.0), &z, &z)
        .is_err());
    let e = h
        .compute(&Helix, &z, &Vector4::new(f64::NAN, 0.0, 0.0, 0.0), &z)
        .unwrap_err();
    assert!(e.to_string().contains("rates"), "{e}");
    let mut m = mass(V3::zeros(), 0.0, V3::zeros());
    m.density = Density::piecewise(&[(0.5, 1.0), (1.0, 2.0)]).unwrap();
    assert!(HelixDynamics::new(HelixDynamicsConfig {
        modules: 3,
        mass: m,
        stewart: StewartConfig::default()
    })
    .is_err());
}
