//! Lagrangian dynamics of the hydraulic shoulder in the Euler-angle coordinates θ (paper 004, Eq 9-15):
//!
//! `M(θ) θ̈ + C(θ, θ̇) θ̇ + G(θ) = τ = Jᵀ f`  (Eq 13-14, with V(θ, θ̇) = C θ̇ and N = C θ̇ + G).
//!
//! The platform is one rigid body rotating about the fixed centre C with its centre of mass at the
//! platform centre P = R·c, `c = (0, 0, h)`; the legs' masses are neglected (see
//! [`super::ShoulderInertia`]).
//! - Kinetic energy (Eq 10): `T = ½ ω_Bᵀ I_C ω_B = ½ θ̇ᵀ M(θ) θ̇` with `ω_B = E_b(θ) θ̇` and
//!   `I_C = I_P + m(|c|² I − c cᵀ)` (parallel-axis theorem to C), so `M = E_bᵀ I_C E_b`.
//! - Potential (Eq 11): `U = −m g·(R c)`; `G_j = ∂U/∂θ_j = −m g·(E_j × R c)` (Eq 15) since
//!   `∂R/∂θ_j = [E_j]× R`.
//! - Coriolis/centrifugal matrix from the Christoffel symbols of the first kind (Eq 15 text):
//!   `C_kj = Σ_i ½(∂M_kj/∂θ_i + ∂M_ki/∂θ_j − ∂M_ij/∂θ_k) θ̇_i`, which makes `Ṁ − 2C` skew-symmetric.
//!
//! Generalized force of the legs (Eq 14), by virtual work: a leg force f_i > 0 (compression) acts on
//! the platform point along +s_i, so `δW = Σ f_i s_i·δ(R b_i) = Σ f_i δl_i = (Jᵀ f)·δθ`, i.e.
//! `τ = Jᵀ f` with `J = ∂l/∂θ`, and the power delivered by the legs is `fᵀ l̇ = τᵀ θ̇`.

use super::kinematics::{body_rate_map, body_rate_map_derivatives, rotation, spatial_rate_map};
use super::ShoulderModel;
use crate::math::{Mat3, Vec3};

/// Inertia about the rotation centre C in the platform frame, `I_C = I_P + m(|c|² I − c cᵀ)` [kg·m²].
pub fn inertia_about_centre(model: &ShoulderModel) -> Mat3 {
    let c = model.geometry.centre();
    let m = model.inertia.mass;
    model.inertia.inertia + (Mat3::identity() * c.norm_squared() - c * c.transpose()) * m
}

/// Inertia matrix `M(θ) = E_b(θ)ᵀ I_C E_b(θ)` [kg·m²/rad²] (paper Eq 10, 13), symmetric positive
/// definite for |θy| < π/2.
pub fn mass_matrix(model: &ShoulderModel, angles: &Vec3) -> Mat3 {
    let eb = body_rate_map(angles);
    eb.transpose() * inertia_about_centre(model) * eb
}

/// `∂M/∂θ_i`, i = x, y, z [kg·m²/rad³] (analytic, from ∂E_b/∂θ_i).
pub fn mass_matrix_derivatives(model: &ShoulderModel, angles: &Vec3) -> [Mat3; 3] {
    let ic = inertia_about_centre(model);
    let eb = body_rate_map(angles);
    let de = body_rate_map_derivatives(angles);
    let d = |k: usize| {
        let a = de[k].transpose() * ic * eb;
        a + a.transpose()
    };
    [d(0), d(1), d(2)]
}

/// Coriolis/centrifugal matrix from Christoffel symbols (see module docs) [kg·m²/(rad²·s)]; `V = C θ̇`.
pub fn coriolis_matrix_from(dm: &[Mat3; 3], rates: &Vec3) -> Mat3 {
    let mut c = Mat3::zeros();
    for k in 0..3 {
        for j in 0..3 {
            let mut s = 0.0;
            for i in 0..3 {
                s += 0.5 * (dm[i][(k, j)] + dm[j][(k, i)] - dm[k][(i, j)]) * rates[i];
            }
            c[(k, j)] = s;
        }
    }
    c
}

/// Coriolis/centrifugal matrix C(θ, θ̇) (Christoffel symbols, paper Eq 15 text).
pub fn coriolis_matrix(model: &ShoulderModel, angles: &Vec3, rates: &Vec3) -> Mat3 {
    coriolis_matrix_from(&mass_matrix_derivatives(model, angles), rates)
}

/// Potential energy `U(θ) = −m g·(R c)` [J] (paper Eq 11), zero when P is at C's height.
pub fn potential_energy(model: &ShoulderModel, angles: &Vec3) -> f64 {
    let p = rotation(angles) * model.geometry.centre();
    -model.inertia.mass * model.inertia.gravity.dot(&p)
}

/// Kinetic energy `T = ½ θ̇ᵀ M(θ) θ̇` [J] (paper Eq 10).
pub fn kinetic_energy(model: &ShoulderModel, angles: &Vec3, rates: &Vec3) -> f64 {
    0.5 * rates.dot(&(mass_matrix(model, angles) * rates))
}

/// Gravity torque `G(θ) = ∂U/∂θ`, `G_j = −m g·(E_j × R c)` [N·m] (paper Eq 15).
pub fn gravity_torque(model: &ShoulderModel, angles: &Vec3) -> Vec3 {
    let p = rotation(angles) * model.geometry.centre();
    let e = spatial_rate_map(angles);
    let mg = model.inertia.gravity * model.inertia.mass;
    Vec3::new(
        -mg.dot(&e.column(0).cross(&p)),
        -mg.dot(&e.column(1).cross(&p)),
        -mg.dot(&e.column(2).cross(&p)),
    )
}

/// All dynamic terms at one state, computed once (for the controller's hot path).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DynamicsTerms {
    /// Inertia matrix M(θ) [kg·m²].
    pub m: Mat3,
    /// Coriolis matrix C(θ, θ̇) [kg·m²/s].
    pub c: Mat3,
    /// Gravity torque G(θ) [N·m].
    pub g: Vec3,
    /// Nonlinear effects N(θ, θ̇) = C θ̇ + G [N·m].
    pub n: Vec3,
}

/// M, C, G and N = C θ̇ + G at (θ, θ̇) (paper Eq 13, 19).
pub fn dynamics_terms(model: &ShoulderModel, angles: &Vec3, rates: &Vec3) -> DynamicsTerms {
    let m = mass_matrix(model, angles);
    let c = coriolis_matrix(model, angles, rates);
    let g = gravity_torque(model, angles);
    DynamicsTerms {
        m,
        c,
        g,
        n: c * rates + g,
    }
}

/// Inverse dynamics `τ = M θ̈ + C θ̇ + G` [N·m] (paper Eq 13).
pub fn inverse_dynamics(model: &ShoulderModel, angles: &Vec3, rates: &Vec3, acc: &Vec3) -> Vec3 {
    let d = dynamics_terms(model, angles, rates);
    d.m * acc + d.n
}

/// Forward dynamics `θ̈ = M⁻¹(τ − C θ̇ − G)` [rad/s²] (Cholesky of the SPD M; `None` if M is not
/// positive definite, which cannot happen for |θy| < π/2 with a valid inertia).
pub fn forward_dynamics(
    model: &ShoulderModel,
    angles: &Vec3,
    rates: &Vec3,
    torque: &Vec3,
) -> Option<Vec3> {
    let d = dynamics_terms(model, angles, rates);
    d.m.cholesky().map(|ch| ch.solve(&(torque - d.n)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::shoulder::{ShoulderInertia, ANGLE_LIMIT};

    fn grid(n: usize) -> impl Iterator<Item = Vec3> {
        let lim = ANGLE_LIMIT;
        let v = move |k: usize| -lim + 2.0 * lim * k as f64 / (n - 1) as f64;
        (0..n).flat_map(move |i| {
            (0..n).flat_map(move |j| (0..n).map(move |k| Vec3::new(v(i), v(j), v(k))))
        })
    }

    /// An asymmetric, full inertia tensor so that off-diagonal terms are exercised.
    fn test_model() -> ShoulderModel {
        ShoulderModel {
            geometry: Default::default(),
            inertia: ShoulderInertia {
                mass: 4.0,
                inertia: Mat3::new(0.03, 0.004, -0.002, 0.004, 0.02, 0.003, -0.002, 0.003, 0.05),
                gravity: Vec3::new(0.5, -0.3, -9.81),
            },
        }
    }

    fn rate_of(k: usize) -> Vec3 {
        // Deterministic rate samples [rad/s].
        let t = k as f64;
        Vec3::new(
            (1.3 * t).sin() * 2.0,
            (0.7 * t + 1.0).cos() * 1.5,
            (2.1 * t).sin() - 0.3,
        )
    }

    #[test]
    fn mass_matrix_symmetric_positive_definite_over_grid() {
        for model in [ShoulderModel::default(), test_model()] {
            for th in grid(9) {
                let m = mass_matrix(&model, &th);
                assert!((m - m.transpose()).norm() < 1e-15);
                let ev = m.symmetric_eigenvalues();
                assert!(ev.min() > 0.0, "M not PD at {th:?}: {ev:?}");
            }
        }
    }

    #[test]
    fn mass_matrix_derivatives_match_finite_differences() {
        let model = test_model();
        let h = 1e-6;
        for th in grid(5) {
            let dm = mass_matrix_derivatives(&model, &th);
            for i in 0..3 {
                let mut d = Vec3::zeros();
                d[i] = h;
                let fd =
                    (mass_matrix(&model, &(th + d)) - mass_matrix(&model, &(th - d))) / (2.0 * h);
                assert!((fd - dm[i]).norm() < 1e-9);
            }
        }
    }

    #[test]
    fn mdot_minus_two_c_is_skew() {
        let model = test_model();
        let h = 1e-6;
        for (k, th) in grid(7).enumerate() {
            let qd = rate_of(k);
            // Ṁ along θ̇ by central differences of M (independent of the analytic ∂M).
            let mdot = (mass_matrix(&model, &(th + qd * h)) - mass_matrix(&model, &(th - qd * h)))
                / (2.0 * h);
            let c = coriolis_matrix(&model, &th, &qd);
            let s = mdot - 2.0 * c;
            assert!((s + s.transpose()).norm() < 1e-8, "not skew at {th:?}: {s}");
            // And C is not trivially zero.
            if qd.norm() > 0.5 && th.y.abs() + th.z.abs() > 0.1 {
                assert!(c.norm() > 1e-4);
            }
        }
    }

    #[test]
    fn gravity_is_gradient_of_potential() {
        let model = test_model();
        let h = 1e-6;
        for th in grid(7) {
            let g = gravity_torque(&model, &th);
            for j in 0..3 {
                let mut d = Vec3::zeros();
                d[j] = h;
                let fd = (potential_energy(&model, &(th + d))
                    - potential_energy(&model, &(th - d)))
                    / (2.0 * h);
                assert!((fd - g[j]).abs() < 1e-8, "G[{j}] {} vs {fd}", g[j]);
            }
        }
    }

    /// ∂R/∂θ_j by central differences of the rotation matrix alone.
    fn rotation_partials(q: &Vec3) -> [Mat3; 3] {
        let h = 1e-5;
        let d = |j: usize| {
            let mut e = Vec3::zeros();
            e[j] = h;
            (rotation(&(q + e)) - rotation(&(q - e))) / (2.0 * h)
        };
        [d(0), d(1), d(2)]
    }

    fn vee(w: &Mat3) -> Vec3 {
        Vec3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)])
    }

    /// Lagrangian written independently of M, E_b and the parallel-axis theorem: translational energy of
    /// P plus rotational energy about P, with Ṙ = Σ ∂R/∂θ_j θ̇_j from finite differences of R and
    /// ω_B = vee(Rᵀ Ṙ).
    fn lagrangian_independent(model: &ShoulderModel, q: &Vec3, qd: &Vec3) -> f64 {
        let r = rotation(q);
        let dr = rotation_partials(q);
        let rdot = dr[0] * qd.x + dr[1] * qd.y + dr[2] * qd.z;
        let wb = vee(&(r.transpose() * rdot));
        let c = model.geometry.centre();
        let vp = rdot * c;
        let m = model.inertia.mass;
        let t = 0.5 * m * vp.norm_squared() + 0.5 * wb.dot(&(model.inertia.inertia * wb));
        let u = -m * model.inertia.gravity.dot(&(r * c));
        t - u
    }

    /// ∂L/∂θ̇ of the independent Lagrangian, differentiated by hand (L is quadratic in θ̇):
    /// `m (Ṙc)·(∂_jR c) + ω_Bᵀ I_P vee(Rᵀ ∂_jR)`.
    fn momentum_independent(model: &ShoulderModel, q: &Vec3, qd: &Vec3) -> Vec3 {
        let r = rotation(q);
        let dr = rotation_partials(q);
        let rdot = dr[0] * qd.x + dr[1] * qd.y + dr[2] * qd.z;
        let wb = vee(&(r.transpose() * rdot));
        let c = model.geometry.centre();
        let m = model.inertia.mass;
        let mut p = Vec3::zeros();
        for j in 0..3 {
            let wj = vee(&(r.transpose() * dr[j]));
            p[j] = m * (rdot * c).dot(&(dr[j] * c)) + wb.dot(&(model.inertia.inertia * wj));
        }
        p
    }

    #[test]
    fn euler_lagrange_of_independent_lagrangian_matches_inverse_dynamics() {
        let model = test_model();
        // A smooth trajectory θ(t); Euler–Lagrange d/dt(∂L/∂θ̇) − ∂L/∂θ evaluated by finite differences.
        let q = |t: f64| {
            Vec3::new(
                0.4 * (1.1 * t).sin(),
                0.35 * (0.8 * t + 0.4).cos(),
                0.45 * (1.7 * t).sin(),
            )
        };
        let qd = |t: f64| {
            Vec3::new(
                0.44 * (1.1 * t).cos(),
                -0.28 * (0.8 * t + 0.4).sin(),
                0.765 * (1.7 * t).cos(),
            )
        };
        let qdd = |t: f64| {
            Vec3::new(
                -0.484 * (1.1 * t).sin(),
                -0.224 * (0.8 * t + 0.4).cos(),
                -1.3005 * (1.7 * t).sin(),
            )
        };
        let dl_dqd = |t: f64| momentum_independent(&model, &q(t), &qd(t));
        for k in 0..20 {
            let t = 0.37 * k as f64;
            let ht = 1e-4;
            let ddt = (dl_dqd(t + ht) - dl_dqd(t - ht)) / (2.0 * ht);
            let mut dl_dq = Vec3::zeros();
            let h = 1e-5;
            for j in 0..3 {
                let mut d = Vec3::zeros();
                d[j] = h;
                dl_dq[j] = (lagrangian_independent(&model, &(q(t) + d), &qd(t))
                    - lagrangian_independent(&model, &(q(t) - d), &qd(t)))
                    / (2.0 * h);
            }
            let tau_el = ddt - dl_dq;
            let tau = inverse_dynamics(&model, &q(t), &qd(t), &qdd(t));
            let err = (tau_el - tau).norm();
            assert!(
                err < 1e-6 * (1.0 + tau.norm()),
                "t = {t}: EL {tau_el:?} vs model {tau:?}"
            );
        }
    }

    #[test]
    fn forward_dynamics_inverts_inverse_dynamics() {
        let model = test_model();
        for (k, th) in grid(5).enumerate() {
            let qd = rate_of(k);
            let acc = rate_of(k + 100) * 3.0;
            let tau = inverse_dynamics(&model, &th, &qd, &acc);
            let back = forward_dynamics(&model, &th, &qd, &tau).unwrap();
            assert!((back - acc).norm() < 1e-9);
        }
    }

    #[test]
    fn home_mass_matrix_and_gravity_by_hand() {
        // θ = 0: E_b = I so M = I_C = diag(Ixx + m h², Iyy + m h², Izz); G = 0 (P above C).
        let model = ShoulderModel::default();
        let m = mass_matrix(&model, &Vec3::zeros());
        let i = model.inertia.inertia;
        let mh2 = 5.0 * 0.15 * 0.15;
        let expected = Mat3::from_diagonal(&Vec3::new(i[(0, 0)] + mh2, i[(1, 1)] + mh2, i[(2, 2)]));
        assert!((m - expected).norm() < 1e-15);
        assert!(gravity_torque(&model, &Vec3::zeros()).norm() < 1e-15);
        // Tilting about x by +θ moves P towards −y, height h cos θ: U = m g h cos θ, G_x = −m g h sin θ
        // (gravity pulls it further over: inverted pendulum).
        let th = 0.3;
        let g = gravity_torque(&model, &Vec3::new(th, 0.0, 0.0));
        assert!((g.x + 5.0 * 9.81 * 0.15 * th.sin()).abs() < 1e-12);
    }
}
