//! Physics checks of the continuum dynamics (paper 000 §3-4, paper 002 §2.3.2): closed form vs quadrature,
//! finite differences in time of the momenta, statics against the classical centroid of a circular arc, the
//! Newton–Euler chain and its O(1/n) distance to the continuum, virtual work of the projections, singular trusses,
//! parallel = serial bit for bit, planar-embedded spatial = planar.

use continuum_control::model::backbone::arc::Arc;
use continuum_control::model::backbone::bessel::Bessel;
use continuum_control::model::backbone::fit::truss_module_legs;
use continuum_control::model::backbone::modal::{Modal, ModeFamily};
use continuum_control::model::backbone::spatial::{SpatialFrame, SpatialModal};
use continuum_control::model::backbone::{FrameJet, Jet2, PlanarBackbone, Quadrature, Vec2};
use continuum_control::model::dynamics::spatial::{
    SpatialCutWrench, SpatialDynamics, SpatialDynamicsConfig, SpatialMassModel, StewartConfig,
};
use continuum_control::model::dynamics::{
    CutWrench, Density, DynamicsConfig, DynamicsError, MassModel, Payload, PlanarDynamics,
    TrussConfig,
};
use nalgebra::{Isometry2, Rotation3, SVector, Vector2, Vector3};

type V2 = SVector<f64, 2>;
const G: Vec2 = Vec2::new(0.0, -9.81);

fn cross(a: &Vec2, b: &Vec2) -> f64 {
    a.x * b.y - a.y * b.x
}

fn full_mass() -> MassModel {
    MassModel {
        density: Density::uniform(2.5).unwrap(),
        rotary_inertia: 0.01,
        payload: Payload {
            mass: 0.3,
            inertia: 0.002,
        },
        gravity: Vector2::new(1.0, -9.81),
        external_load: Vector2::new(0.4, 0.7),
    }
}

fn workspace(n: usize, mass: MassModel, threads: usize) -> PlanarDynamics {
    let mut cfg = DynamicsConfig::new(n, mass);
    cfg.threads = threads;
    cfg.truss = TrussConfig {
        width: 0.08,
        ..TrussConfig::default()
    };
    PlanarDynamics::new(cfg).unwrap()
}

fn max_dev(a: &[CutWrench], b: &[CutWrench]) -> (f64, f64) {
    let mut df = 0.0f64;
    let mut dm = 0.0f64;
    for (x, y) in a.iter().zip(b) {
        df = df.max((x.force - y.force).norm());
        dm = dm.max((x.moment - y.moment).abs());
    }
    (df, dm)
}

fn scale(a: &[CutWrench]) -> (f64, f64) {
    a.iter().fold((0.0f64, 0.0f64), |(f, m), c| {
        (f.max(c.force.norm()), m.max(c.moment.abs()))
    })
}

const CASES: [([f64; 2], [f64; 2], [f64; 2]); 6] = [
    ([1.3, 1.1], [0.7, -0.4], [2.0, 1.5]),
    ([0.0, 1.0], [1.2, 0.3], [-3.0, 0.8]),
    ([1e-9, 0.9], [-0.5, 0.2], [1.0, -2.0]),
    ([-2.4, 1.2], [2.0, 0.5], [4.0, -1.0]),
    ([5.5, 0.8], [-1.0, -0.6], [0.5, 3.0]),
    ([0.9, 1.0], [0.0, 0.0], [0.0, 0.0]),
];

/// The arc closed form equals the generic quadrature (8 panels × 8 Gauss points per unit s, ≥ 1 panel per
/// module) to ~1e-12 relative, including a1 = 0 and a1 = 1e-9 (the series branch) and a1 = 5.5.
#[test]
fn arc_closed_form_matches_quadrature() {
    let arc = Arc::new();
    let mut worst = (0.0f64, 0.0f64);
    for n in [1usize, 7, 64] {
        let mut w = workspace(n, full_mass(), 1);
        for (a, ad, add) in CASES {
            let (a, ad, add) = (V2::from(a), V2::from(ad), V2::from(add));
            let cf = w.compute_arc(&arc, &a, &ad, &add).unwrap().to_vec();
            // the closed form's own module jets equal the backbone's exact point_rates
            for (i, j) in w.module_rates().iter().enumerate() {
                let e = arc.point_rates(i as f64 / n as f64, &a, &ad, &add);
                let d = (j.position - e.position).norm()
                    + (j.velocity - e.velocity).norm()
                    + (j.acceleration - e.acceleration).norm()
                    + (j.theta.v - e.theta.v).abs()
                    + (j.theta.dd - e.theta.dd).abs();
                assert!(
                    d < 1e-13 * (1.0 + e.acceleration.norm()),
                    "jet {i}: {j:?} vs {e:?}"
                );
            }
            let q = w.compute(&arc, &a, &ad, &add).unwrap().to_vec();
            let (sf, sm) = scale(&q);
            let (df, dm) = max_dev(&cf, &q);
            worst = (worst.0.max(df / sf), worst.1.max(dm / sm));
            assert!(
                df < 1e-12 * sf && dm < 1e-12 * sm,
                "n {n} a {a:?}: ΔF {df:e} (scale {sf}), ΔM {dm:e} (scale {sm})"
            );
        }
    }
    println!(
        "closed form vs quadrature: max relative ΔF {:.2e}, ΔM {:.2e}",
        worst.0, worst.1
    );
}

/// Momentum and angular momentum of the distal part, p = ∫_σ^1 ρ ẋ ds and H = ∫ (x − c) × ρ ẋ ds about the
/// fixed point c = x(σ, t0), differentiated in time by central differences along a(t) = a + ȧt + ät²/2, equal
/// the closed-form inertial F and M (paper 000 Eq 27-28; no gravity, no payload, no rotary inertia).
#[test]
fn closed_form_equals_time_derivative_of_the_momenta() {
    let arc = Arc::new();
    let rho = 1.7;
    let mass = MassModel::uniform(rho, Vec2::zeros()).unwrap();
    let n = 5;
    let mut w = workspace(n, mass, 1);
    let quad = Quadrature::new(64, 8).unwrap();
    for (a, ad, add) in CASES {
        let (a, ad, add) = (V2::from(a), V2::from(ad), V2::from(add));
        let cuts = w.compute_arc(&arc, &a, &ad, &add).unwrap().to_vec();
        let h = 1e-4;
        for (i, cut) in cuts.iter().enumerate() {
            let sigma = i as f64 / n as f64;
            let c = arc.point(sigma, &a);
            let mom = |t: f64| {
                let at = a + ad * t + add * (0.5 * t * t);
                let adt = ad + add * t;
                let (mut p, mut hh) = (Vec2::zeros(), 0.0);
                quad.for_each(sigma, 1.0, |s, wt| {
                    let j = arc.point_rates(s, &at, &adt, &V2::zeros());
                    p += j.velocity * (rho * wt);
                    hh += cross(&(j.position - c), &j.velocity) * rho * wt;
                });
                (p, hh)
            };
            let ((pp, hp), (pm, hm)) = (mom(h), mom(-h));
            let f = (pp - pm) / (2.0 * h);
            let m = (hp - hm) / (2.0 * h);
            let sc = 1.0 + cut.force.norm();
            assert!(
                (f - cut.force).norm() < 1e-6 * sc,
                "cut {i}: dp/dt {f:?} vs F {:?}",
                cut.force
            );
            assert!(
                (m - cut.moment).abs() < 1e-6 * (1.0 + cut.moment.abs()),
                "cut {i}: dH/dt {m} vs M {}",
                cut.moment
            );
        }
    }
}

/// Statics: every model equals the exact loads of its own mass model. The continuum (closed form and
/// quadrature): F_i = −(m_distal) g with m_distal = ρ(1 − σ) + m_p, M_i = −[(c − x_σ) × ρ(1 − σ) g +
/// (x(1) − x_σ) × m_p g], c the classical centroid of a circular arc (centre O + R sin(Δ/2)/(Δ/2) along the
/// bisector). The chain: the direct sums −Σ_{k>i} m_k g and −Σ (x_k − x_i) × m_k g.
#[test]
fn statics_equal_the_exact_weight_and_its_moment() {
    let arc = Arc::new();
    let (rho, mp) = (2.0, 0.25);
    let mut mass = MassModel::uniform(rho, G).unwrap();
    mass.payload.mass = mp;
    let n = 12;
    let mut w = workspace(n, mass, 1);
    let z = V2::zeros();
    let mut worst = [0.0f64; 3];
    for a in [V2::new(1.4, 1.2), V2::new(-0.6, 0.9), V2::new(3.5, 1.0)] {
        let (a1, a2) = (a[0], a[1]);
        let r = a2 / a1;
        let o = Vec2::new(0.0, r);
        let tip = arc.point(1.0, &a);
        let cf = w.compute_arc(&arc, &a, &z, &z).unwrap().to_vec();
        let q = w.compute(&arc, &a, &z, &z).unwrap().to_vec();
        let ne = w.compute_newton_euler(&arc, &a, &z, &z).unwrap().to_vec();
        let frames: Vec<Vec2> = (0..=n)
            .map(|k| arc.point(k as f64 / n as f64, &a))
            .collect();
        for i in 0..n {
            let sigma = i as f64 / n as f64;
            let xs = arc.point(sigma, &a);
            let (p0, p1) = (a1 * sigma, a1);
            let (pm, half) = (0.5 * (p0 + p1), 0.5 * (p1 - p0));
            let c = o + Vec2::new(pm.sin(), -pm.cos()) * (r * half.sin() / half);
            let md = rho * (1.0 - sigma);
            let f = -G * (md + mp);
            let m = -(cross(&(c - xs), &(G * md)) + cross(&(tip - xs), &(G * mp)));
            for (k, model) in [&cf, &q].iter().enumerate() {
                let e = ((model[i].force - f).norm()).max((model[i].moment - m).abs());
                worst[k] = worst[k].max(e);
                assert!(
                    e < 1e-12,
                    "model {k} cut {i}: {:?} vs F {f:?} M {m}",
                    model[i]
                );
            }
            // the chain's own mass model: plate k at x(k/n) with mass ρ/n (+ m_p on plate n)
            let mut fe = Vec2::zeros();
            let mut me = 0.0;
            for k in i + 1..=n {
                let mk = rho / n as f64 + if k == n { mp } else { 0.0 };
                fe -= G * mk;
                me -= cross(&(frames[k] - frames[i]), &(G * mk));
            }
            let e = ((ne[i].force - fe).norm()).max((ne[i].moment - me).abs());
            worst[2] = worst[2].max(e);
            assert!(e < 1e-12, "chain cut {i}: {:?} vs {fe:?} {me}", ne[i]);
        }
    }
    println!(
        "statics max abs error: closed form {:.2e}, quadrature {:.2e}, chain {:.2e}",
        worst[0], worst[1], worst[2]
    );
}

/// Quadrature with a piecewise density on a Bessel backbone, statics: F_i = −(∫_σ^1 ρ) g exactly, M_i against a
/// brute-force midpoint sum of −(x − x_σ) × ρ g over 20000 cells per unit s (points from `point`, an independent
/// integration from the base).
#[test]
fn quadrature_statics_piecewise_density_bessel() {
    let b = Bessel::new();
    let dens = Density::piecewise(&[(0.3, 3.0), (0.75, 1.0), (1.0, 2.0)]).unwrap();
    let mass = MassModel {
        density: dens,
        rotary_inertia: 0.0,
        payload: Payload::default(),
        gravity: G,
        external_load: Vec2::zeros(),
    };
    let n = 8;
    let mut w = workspace(n, mass, 1);
    let a = V2::new(0.8, 0.5);
    let z = V2::zeros();
    let cuts = w.compute(&b, &a, &z, &z).unwrap().to_vec();
    let cells = 20_000;
    let pts: Vec<Vec2> = (0..cells)
        .map(|k| b.point((k as f64 + 0.5) / cells as f64, &a))
        .collect();
    for (i, cut) in cuts.iter().enumerate() {
        let sigma = i as f64 / n as f64;
        let f = -G * dens.mass(sigma, 1.0);
        assert!(
            (cut.force - f).norm() < 1e-12,
            "cut {i}: {:?} vs {f:?}",
            cut.force
        );
        let xs = b.point(sigma, &a);
        let mut m = 0.0;
        for (k, p) in pts.iter().enumerate() {
            let s = (k as f64 + 0.5) / cells as f64;
            if s > sigma {
                m -= cross(&(p - xs), &(G * dens.at(s))) / cells as f64;
            }
        }
        // midpoint rule: O(1/cells²) plus the cells straddling σ and breakpoints: O(1/cells)
        assert!(
            (cut.moment - m).abs() < 2e-4,
            "cut {i}: {} vs {m}",
            cut.moment
        );
    }
}

/// The continuum approaches the Newton–Euler chain as n grows, at the rate 1/n (lumping each module's mass at
/// its distal face). Measured on a dynamic arc with gravity, payload, rotary inertia and external load.
#[test]
fn continuum_minus_newton_euler_shrinks_like_one_over_n() {
    let arc = Arc::new();
    let (a, ad, add) = (V2::new(1.3, 1.1), V2::new(0.7, -0.4), V2::new(2.0, 1.5));
    let mut errs = vec![];
    for n in [10usize, 20, 40, 80, 160, 320] {
        let mut w = workspace(n, full_mass(), 1);
        let c = w.compute_arc(&arc, &a, &ad, &add).unwrap().to_vec();
        let ne = w
            .compute_newton_euler(&arc, &a, &ad, &add)
            .unwrap()
            .to_vec();
        let (sf, sm) = scale(&ne);
        let (df, dm) = max_dev(&c, &ne);
        errs.push((n, df / sf, dm / sm));
    }
    for w in errs.windows(2) {
        let (rf, rm) = ((w[0].1 / w[1].1).log2(), (w[0].2 / w[1].2).log2());
        println!(
            "n {:>4}: rel ΔF {:.3e} ΔM {:.3e}; order to n = {}: F {rf:.3} M {rm:.3}",
            w[0].0, w[0].1, w[0].2, w[1].0
        );
        assert!(
            (0.9..1.1).contains(&rf) && (0.9..1.1).contains(&rm),
            "orders {rf} {rm}"
        );
    }
}

fn jet(p: Vec2, th: f64) -> FrameJet {
    FrameJet {
        position: p,
        velocity: Vec2::zeros(),
        acceleration: Vec2::zeros(),
        theta: Jet2::constant(th),
    }
}

/// Virtual work of the truss projection: a small rigid motion (δx at x(σ), δθ) of the top face about x(σ)
/// changes the leg lengths (from fit::truss_module_legs, by central differences) by δl; Σ f_k δl_k must equal
/// F·δx + M δθ for the projected f (power balance at the cut).
#[test]
fn truss_projection_satisfies_virtual_work() {
    let arc = Arc::new();
    let wdt = 0.08;
    let mut w = workspace(6, full_mass(), 1);
    let (a, ad, add) = (V2::new(1.3, 1.1), V2::new(0.7, -0.4), V2::new(2.0, 1.5));
    w.compute_arc(&arc, &a, &ad, &add).unwrap();
    let (cuts, legs, rates) = (
        w.wrenches().to_vec(),
        w.member_forces().to_vec(),
        w.module_rates().to_vec(),
    );
    assert!(w.status().iter().all(|s| !s.singular && !s.saturated));
    for i in 0..6 {
        let (x0, x1) = (rates[i].position, rates[i + 1].position);
        let h0 = Isometry2::new(x0, rates[i].theta.v);
        for (dx, dth) in [
            (Vec2::new(1.0, 0.0), 0.0),
            (Vec2::new(0.0, 1.0), 0.0),
            (Vec2::zeros(), 1.0),
            (Vec2::new(0.3, -0.7), 0.4),
        ] {
            let moved = |e: f64| {
                let rot = nalgebra::Rotation2::new(e * dth);
                let p = x0 + rot * (x1 - x0) + dx * e;
                truss_module_legs(&h0, &Isometry2::new(p, rates[i + 1].theta.v + e * dth), wdt)
            };
            let eps = 1e-6;
            let dl = (moved(eps) - moved(-eps)) / (2.0 * eps);
            let work: f64 = (0..3).map(|k| legs[3 * i + k] * dl[k]).sum();
            let expect = cuts[i].force.dot(&dx) + cuts[i].moment * dth;
            let sc = legs[3 * i..3 * i + 3].iter().map(|f| f.abs()).sum::<f64>();
            assert!(
                (work - expect).abs() < 1e-7 * sc,
                "cut {i}: Σ f δl {work} vs F·δx + M δθ {expect}"
            );
        }
    }
}

/// A singular truss (legs 3i−1 and 3i collinear: B(i−1), B(i), A(i) on one line) and a degenerate one (zero
/// module length, legs of zero length) are flagged, their forces finite and within ±force_limit; a regular
/// module is not flagged.
#[test]
fn singular_truss_is_flagged_and_saturated_never_nan() {
    let cfg = TrussConfig {
        width: 0.1,
        force_limit: 500.0,
        min_conditioning: 1e-6,
    };
    let (w, l) = (0.1, 0.12);
    let a1 = Vec2::new(l, 0.5 * w);
    let b0 = Vec2::new(0.0, -0.5 * w);
    let nrm = (a1 - b0).normalize();
    let th = (-nrm.x).atan2(nrm.y);
    let top = jet(a1 - nrm * (0.5 * w), th);
    let base = jet(Vec2::zeros(), 0.0);
    let cut = CutWrench {
        force: Vec2::new(3.0, -40.0),
        moment: 2.0,
    };
    let (f, st) = cfg.project(&base, &top, &cut);
    assert!(st.singular && st.conditioning < 1e-12, "{st:?}");
    assert!(f.iter().all(|v| v.is_finite() && v.abs() <= 500.0), "{f:?}");
    let (f, st) = cfg.project(&base, &base, &cut);
    assert!(
        st.singular && f.iter().all(|v| v.is_finite() && v.abs() <= 500.0),
        "{f:?} {st:?}"
    );
    let (f, st) = cfg.project(&base, &jet(Vec2::new(l, 0.0), 0.1), &cut);
    assert!(
        !st.singular && st.conditioning > 0.1 && f.iter().all(|v| v.is_finite()),
        "{st:?}"
    );
    // huge load on a regular module: clamped and flagged
    let big = CutWrench {
        force: Vec2::new(1e9, 0.0),
        moment: 0.0,
    };
    let (f, st) = cfg.project(&base, &jet(Vec2::new(l, 0.0), 0.0), &big);
    assert!(
        st.saturated && !st.singular && f.iter().all(|v| v.abs() <= 500.0),
        "{f:?}"
    );
}

/// Parallel (a persistent pool of 2 and of 3 threads) equals serial bit for bit, for the closed form, the
/// quadrature and the projection.
#[test]
fn parallel_is_bitwise_identical_to_serial() {
    let arc = Arc::new();
    let b = Bessel::new();
    let (a, ad, add) = (V2::new(1.3, 1.1), V2::new(0.7, -0.4), V2::new(2.0, 1.5));
    for n in [1usize, 3, 1001, 5003] {
        let mut s = workspace(n, full_mass(), 1);
        for threads in [2usize, 3] {
            let mut p = workspace(n, full_mass(), threads);
            for _ in 0..3 {
                assert_eq!(
                    s.compute_arc(&arc, &a, &ad, &add).unwrap(),
                    p.compute_arc(&arc, &a, &ad, &add).unwrap()
                );
                assert_eq!(s.member_forces(), p.member_forces());
                assert_eq!(
                    s.compute(&b, &a, &ad, &add).unwrap(),
                    p.compute(&b, &a, &ad, &add).unwrap()
                );
                assert_eq!(s.member_forces(), p.member_forces());
            }
        }
    }
}

fn spatial_cfg(n: usize, g: Vector3<f64>) -> SpatialDynamicsConfig {
    SpatialDynamicsConfig {
        modules: n,
        mass: SpatialMassModel {
            density: Density::uniform(2.0).unwrap(),
            payload_mass: 0.2,
            gravity: g,
            external_load: Vector3::new(0.1, 0.3, 0.0),
        },
        stewart: StewartConfig::default(),
        quadrature: Quadrature::new(8, 8).unwrap(),
        fd_step: 2e-3,
    }
}

/// A spatial backbone bending only about z (ω = (0, 0, κ), same Legendre modes as a planar Modal) gives the
/// planar cut wrenches: (F_x, F_y, N_z) = (F, M) and F_z = N_x = N_y = 0, in statics and in motion.
#[test]
fn planar_embedded_spatial_equals_planar() {
    let n = 6;
    let planar = Modal::<4>::new(
        ModeFamily::Legendre,
        2,
        ModeFamily::Legendre,
        Quadrature::new(16, 8).unwrap(),
    )
    .unwrap();
    let spatial =
        SpatialModal::<8>::new(ModeFamily::Legendre, 2, ModeFamily::Legendre, 512).unwrap();
    let mut pm = MassModel::uniform(2.0, G).unwrap();
    pm.payload.mass = 0.2;
    pm.external_load = Vec2::new(0.1, 0.3);
    let mut pw = workspace(n, pm, 1);
    let mut sw = SpatialDynamics::<8>::new(spatial_cfg(n, Vector3::new(0.0, -9.81, 0.0))).unwrap();
    let (a, ad, add) = (
        SVector::<f64, 4>::new(1.1, -0.6, 0.1, 0.05),
        SVector::<f64, 4>::new(0.5, 0.8, -0.2, 0.1),
        SVector::<f64, 4>::new(-1.0, 2.0, 0.3, -0.4),
    );
    let emb = |v: &SVector<f64, 4>| {
        SVector::<f64, 8>::from_column_slice(&[0.0, 0.0, 0.0, 0.0, v[0], v[1], v[2], v[3]])
    };
    let mut worst = [0.0f64; 2];
    for (k, (d, dd)) in [
        (SVector::<f64, 4>::zeros(), SVector::<f64, 4>::zeros()),
        (ad, add),
    ]
    .iter()
    .enumerate()
    {
        let p = pw.compute(&planar, &a, d, dd).unwrap().to_vec();
        let s = sw
            .compute(&spatial, &emb(&a), &emb(d), &emb(dd))
            .unwrap()
            .to_vec();
        let (sf, sm) = scale(&p);
        for (c, q) in p.iter().zip(&s) {
            let ef = (Vec2::new(q.force.x, q.force.y) - c.force)
                .norm()
                .max(q.force.z.abs())
                / sf;
            let em = (q.moment.z - c.moment)
                .abs()
                .max(q.moment.x.abs())
                .max(q.moment.y.abs())
                / sm;
            worst[k] = worst[k].max(ef.max(em));
        }
    }
    println!(
        "planar-embedded spatial vs planar: statics {:.2e}, dynamics {:.2e} (relative)",
        worst[0], worst[1]
    );
    assert!(worst[0] < 1e-9 && worst[1] < 1e-6, "{worst:?}");
}

/// Virtual work of the Stewart projection: small rigid motions of the top face about x(σ) (translation δx,
/// rotation δφ) change the six leg lengths by δl; Σ f δl = F·δx + N·δφ.
#[test]
fn stewart_projection_satisfies_virtual_work() {
    let st = StewartConfig::default();
    let base = SpatialFrame {
        rotation: *Rotation3::from_euler_angles(0.2, -0.1, 0.3).matrix(),
        position: Vector3::new(0.1, 0.2, -0.05),
    };
    let rel = SpatialFrame {
        rotation: *Rotation3::from_euler_angles(0.05, 0.1, -0.08).matrix(),
        position: Vector3::new(0.1, 0.01, -0.02),
    };
    let top = base.compose(&rel);
    let cut = SpatialCutWrench {
        force: Vector3::new(3.0, -20.0, 5.0),
        moment: Vector3::new(0.4, -0.2, 1.1),
    };
    let (f, status) = st.project(&base, &top, &cut);
    assert!(!status.singular && !status.saturated, "{status:?}");
    let lens =
        |t: &SpatialFrame| -> [f64; 6] { std::array::from_fn(|k| st.legs(&base, t)[k].0.norm()) };
    for (dx, dphi) in [
        (Vector3::x(), Vector3::zeros()),
        (Vector3::new(0.2, -0.5, 0.9), Vector3::zeros()),
        (Vector3::zeros(), Vector3::z()),
        (Vector3::new(0.1, 0.2, 0.3), Vector3::new(-0.4, 0.7, 0.2)),
    ] {
        let eps = 1e-6;
        let moved = |e: f64| {
            let r = *Rotation3::new(dphi * e).matrix();
            SpatialFrame {
                rotation: r * top.rotation,
                position: base.position + r * (top.position - base.position) + dx * e,
            }
        };
        let (lp, lm) = (lens(&moved(eps)), lens(&moved(-eps)));
        let work: f64 = (0..6).map(|k| f[k] * (lp[k] - lm[k]) / (2.0 * eps)).sum();
        let expect = cut.force.dot(&dx) + cut.moment.dot(&dphi);
        let sc: f64 = f.iter().map(|v| v.abs()).sum();
        assert!((work - expect).abs() < 1e-7 * sc, "{work} vs {expect}");
    }
    // a flat module (top face in the base plane, zero length): singular, finite, bounded
    let (f, status) = st.project(&base, &base, &cut);
    assert!(
        status.singular && f.iter().all(|v| v.is_finite() && v.abs() <= st.force_limit),
        "{f:?}"
    );
}

#[test]
fn bad_configuration_names_the_field_and_range() {
    let mut cfg = DynamicsConfig::new(10, MassModel::uniform(1.0, G).unwrap());
    cfg.truss.width = -1.0;
    let e = PlanarDynamics::new(cfg).unwrap_err();
    assert!(
        matches!(
            e,
            DynamicsError::Range {
                field: "truss.width",
                ..
            }
        ),
        "{e}"
    );
    assert!(
        e.to_string().contains("truss.width = -1") && e.to_string().contains("> 0"),
        "{e}"
    );
    let e = Density::uniform(-2.0).unwrap_err();
    assert!(e.to_string().contains("density.rho"), "{e}");
    let mut w = workspace(4, MassModel::uniform(1.0, G).unwrap(), 1);
    let e = w
        .compute_arc(
            &Arc::new(),
            &V2::new(f64::NAN, 1.0),
            &V2::zeros(),
            &V2::zeros(),
        )
        .unwrap_err();
    assert!(e.to_string().contains("a = NaN"), "{e}");
    let mut pw = workspace(
        4,
        MassModel {
            density: Density::piecewise(&[(0.5, 1.0), (1.0, 2.0)]).unwrap(),
            ..MassModel::uniform(1.0, G).unwrap()
        },
        1,
    );
    assert!(matches!(
        pw.compute_arc(&Arc::new(), &V2::new(1.0, 1.0), &V2::zeros(), &V2::zeros()),
        Err(DynamicsError::NonUniformDensity { .. })
    ));
}

/// The exact-jet spatial dynamics equal the previous finite-difference version (Richardson central differences
/// of five Magnus passes) within the FD error, on a fully spatial, extensible backbone in motion.
#[test]
fn spatial_exact_jets_equal_finite_difference_dynamics() {
    let n = 12;
    let spatial =
        SpatialModal::<8>::new(ModeFamily::Legendre, 2, ModeFamily::Legendre, 64).unwrap();
    let mut sw = SpatialDynamics::<8>::new(spatial_cfg(n, Vector3::new(0.0, -9.81, 0.0))).unwrap();
    let a = SVector::<f64, 8>::from_column_slice(&[0.8, -0.4, 1.1, 0.3, -0.9, 0.5, 0.05, -0.03]);
    let ad = SVector::<f64, 8>::from_column_slice(&[1.8, 2.7, -3.6, 1.2, 2.1, -1.5, 0.3, 0.15]);
    let add =
        SVector::<f64, 8>::from_column_slice(&[-20.0, 15.0, 30.0, -10.0, 8.0, 22.0, -2.0, 3.0]);
    let exact = sw.compute(&spatial, &a, &ad, &add).unwrap().to_vec();
    let legs_exact = sw.member_forces().to_vec();
    let fd = sw
        .compute_finite_difference(&spatial, &a, &ad, &add)
        .unwrap()
        .to_vec();
    let legs_fd = sw.member_forces().to_vec();
    let sf = fd.iter().map(|c| c.force.norm()).fold(0.0, f64::max);
    let sm = fd.iter().map(|c| c.moment.norm()).fold(0.0, f64::max);
    let (mut ef, mut em) = (0.0f64, 0.0f64);
    for (x, y) in exact.iter().zip(&fd) {
        ef = ef.max((x.force - y.force).norm() / sf);
        em = em.max((x.moment - y.moment).norm() / sm);
    }
    let sl = legs_fd.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let el = legs_exact
        .iter()
        .zip(&legs_fd)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
        / sl;
    println!("spatial exact vs FD dynamics (relative): F {ef:.2e}, N {em:.2e}, legs {el:.2e}");
    // the inertial part must matter, else the comparison says nothing about ẍ
    let statics = sw
        .compute(&spatial, &a, &SVector::zeros(), &SVector::zeros())
        .unwrap()
        .to_vec();
    let dyn_part = exact
        .iter()
        .zip(&statics)
        .map(|(x, y)| (x.force - y.force).norm())
        .fold(0.0, f64::max);
    println!("inertial share of |F|: {:.2}", dyn_part / sf);
    assert!(dyn_part > 0.3 * sf, "inertial part {dyn_part} vs {sf}");
    assert!(ef < 1e-7 && em < 1e-7 && el < 1e-6, "{ef:e} {em:e} {el:e}");
}

/// The closed form projects every cut with one matrix per cycle (`truss::CongruentProjector`: the arc's modules
/// are congruent). Its leg forces and flags must equal the general per-cut projection of the same cut wrench
/// between the same two module frames (`TrussConfig::project`), in both branches (regular; damped least squares
/// when `min_conditioning` declares every module singular) and with saturation.
#[test]
fn congruent_projection_equals_the_per_cut_projection() {
    let arc = Arc::new();
    let cases = [
        (V2::new(1.3, 1.1), 7, 1e-6, 1e6),
        (V2::new(-2.5, 0.6), 5, 1e-6, 1e6),
        (V2::new(0.0, 1.0), 3, 1e-6, 1e6),
        (V2::new(4.0, 0.9), 40, 1e-6, 1e6),
        (V2::new(1.3, 1.1), 7, 0.99, 1e6),
        (V2::new(1.3, 1.1), 7, 1e-6, 2.0),
    ];
    for (a, n, min_cond, limit) in cases {
        let mut w = workspace(n, full_mass(), 1);
        let cfg = TrussConfig {
            width: 0.08,
            force_limit: limit,
            min_conditioning: min_cond,
        };
        let mut dc = *w.config();
        dc.truss = cfg;
        w = PlanarDynamics::new(dc).unwrap();
        let (ad, add) = (V2::new(0.7, -0.4), V2::new(2.0, 1.5));
        w.compute_arc(&arc, &a, &ad, &add).unwrap();
        let (cuts, rates) = (w.wrenches().to_vec(), w.module_rates().to_vec());
        let scale = w
            .member_forces()
            .iter()
            .fold(1e-300f64, |m, f| m.max(f.abs()));
        for i in 0..n {
            let (f, st) = cfg.project(&rates[i], &rates[i + 1], &cuts[i]);
            let got = &w.member_forces()[3 * i..3 * i + 3];
            for k in 0..3 {
                assert!(
                    (f[k] - got[k]).abs() <= 1e-12 * scale,
                    "a {a:?} n {n} cut {i} leg {k}: {} vs per-cut {}",
                    got[k],
                    f[k]
                );
            }
            let s = w.status()[i];
            assert_eq!(
                (s.singular, s.saturated),
                (st.singular, st.saturated),
                "a {a:?} n {n} cut {i}"
            );
            assert!((s.conditioning - st.conditioning).abs() < 1e-9);
        }
        if min_cond > 0.5 {
            assert!(w.status().iter().all(|s| s.singular));
        }
        if limit < 10.0 {
            assert!(w.status().iter().any(|s| s.saturated));
        }
    }
}

/// The closed form runs four cuts per step in vector lanes (`ArcPre::cut_block`): every cut wrench and module jet
/// must carry the bits of the scalar `ArcPre::cut_and_rates` at σ = i/n, whatever block the cut falls in
/// (n not a multiple of the lane count; u = a1σ on both sides of the series/closed-form switch at |u| = 1).
#[test]
fn lane_kernel_equals_the_scalar_closed_form_bitwise() {
    use continuum_control::model::dynamics::arc::ArcPre;
    let arc = Arc::new();
    for (a, n) in [
        (V2::new(1.3, 1.1), 1003),
        (V2::new(1.3, 1.1), 5003),
        (V2::new(-0.6, 0.9), 7),
        (V2::new(0.0, 1.0), 5),
    ] {
        for threads in [1, 3] {
            let mass = full_mass();
            let mut w = workspace(n, mass, threads);
            let (ad, add) = (V2::new(0.7, -0.4), V2::new(2.0, 1.5));
            w.compute_arc(&arc, &a, &ad, &add).unwrap();
            let pre = ArcPre::new(&arc, &a, &ad, &add, 2.5, &mass);
            for i in 0..n {
                let (cut, jet, _) = pre.cut_and_rates(i as f64 / n as f64);
                let got = (w.wrenches()[i], w.module_rates()[i]);
                let bits = |c: &CutWrench, j: &FrameJet| {
                    [
                        c.force.x,
                        c.force.y,
                        c.moment,
                        j.position.x,
                        j.position.y,
                        j.velocity.x,
                        j.velocity.y,
                        j.acceleration.x,
                        j.acceleration.y,
                        j.theta.v,
                        j.theta.d,
                        j.theta.dd,
                    ]
                    .map(f64::to_bits)
                };
                assert_eq!(
                    bits(&got.0, &got.1),
                    bits(&cut, &jet),
                    "a {a:?} n {n} cut {i}"
                );
            }
        }
    }
}

/// The spatial form on the pool (node transport, per-module integrals and Stewart projection in parallel; the
/// Magnus pass and the cumulative sweep serial) gives the bits of the serial run, for the exact jets and the
/// finite-difference reference.
#[test]
fn spatial_parallel_is_bitwise_identical_to_serial() {
    let sp = SpatialModal::<4>::new(ModeFamily::Legendre, 1, ModeFamily::Legendre, 64).unwrap();
    let v = |x: f64| SVector::<f64, 4>::new(0.3 * x, -0.2 * x, 0.5 * x, 0.05 * x);
    for n in [5usize, 301] {
        let g = Vector3::new(0.0, 0.0, -9.81);
        let mut s = SpatialDynamics::<4>::new(spatial_cfg(n, g)).unwrap();
        for threads in [2usize, 3] {
            let mut p = SpatialDynamics::<4>::new(spatial_cfg(n, g))
                .unwrap()
                .with_threads(threads)
                .unwrap();
            for k in 0..2 {
                let a = v(1.0 + 0.1 * k as f64);
                let cs = s.compute(&sp, &a, &v(0.7), &v(2.0)).unwrap().to_vec();
                let cp = p.compute(&sp, &a, &v(0.7), &v(2.0)).unwrap().to_vec();
                assert_eq!(cs, cp, "n {n} threads {threads}");
                assert_eq!(s.member_forces(), p.member_forces());
                let fs = s
                    .compute_finite_difference(&sp, &a, &v(0.7), &v(2.0))
                    .unwrap()
                    .to_vec();
                let fp = p
                    .compute_finite_difference(&sp, &a, &v(0.7), &v(2.0))
                    .unwrap()
                    .to_vec();
                assert_eq!(fs, fp);
            }
        }
    }
    assert!(SpatialDynamics::<4>::new(spatial_cfg(3, Vector3::zeros()))
        .unwrap()
        .with_threads(0)
        .is_err());
}
