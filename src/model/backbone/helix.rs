//! The helix: the spatial arc (paper 001 §2.2 with constant intrinsic twist; paper 002 §2.2), closed form.
//!
//! A constant body twist ξ = (v, w) = ((1 + ε) e1, ω) with coefficients a = (ω1, ω2, ω3, ε) (ω in rad per unit s,
//! body frame; ε unitless stretch − 1). Then R′ = R\[ω\]×, x′ = (1 + ε) R e1 (DESIGN.md spatial conventions) integrate
//! exactly to g(s) = exp(s ξ̂) = (R(s), x(s)) with base at the origin and home direction +x:
//! R(s) = I + A W + B W², x(s) = (I + B W + C W²) s v, W = s\[ω\]×, A = sin θ/θ, B = (1 − cos θ)/θ², C = (θ − sin θ)/θ³,
//! θ = s|ω| ([`se3_exp`], series near θ = 0, so the straight backbone ω = 0 is exact).
//!
//! * With ω = (0, 0, a1) and 1 + ε = a2 this is exactly the planar arc (a1, a2) of [`super::arc`] (paper 000
//!   Eq 20-21) in the x–y plane: x(s) = a2 s (sinc a1 s, (a1 s/2) sinc²(a1 s/2), 0), R = Rz(a1 s).
//! * Modules are congruent: g(σ + Δ) = g(σ)·exp(Δ ξ̂) (one-parameter subgroup), used by the closed-form dynamics
//!   ([`crate::model::dynamics::helix`]).
//! * Exact time jets along a(t) ([`Helix::frame_jet`]): ξ is linear in a, so (s v, s w) carry the jets of a
//!   exactly and [`se3_exp_jet`] pushes them through the Rodrigues coefficients (ẍ = ∂x/∂a·ä + ȧᵀ∂²x/∂a²ȧ with
//!   nothing differenced).
//! * Tip IK: 3 equations, 4 coefficients — damped least squares toward a reference shape ([`Helix::ik_tip`],
//!   paper 002 §2.2 as for [`super::spatial::SpatialModal::ik_tip`]); with a tip direction too, 5 equations, solved
//!   by Levenberg–Marquardt in least squares and accepted only if the residual vanishes
//!   ([`Helix::ik_tip_direction`]).
//! * Coefficient jets from a tip jet ([`Helix::coeffs_from_tip`]): a = IK(p), ȧ = J⁺ṗ, ä = J⁺(p̈ − ȧᵀ∂²x(1)/∂a²ȧ)
//!   with the minimum-norm right inverse J⁺ = Jᵀ(JJᵀ)⁻¹ (the tip moves exactly as asked; the redundant direction
//!   gets no rate).

use nalgebra::{Matrix3, Matrix4, SMatrix, SVector, Vector4};

use super::ik::{dls, solve_small};
use super::spatial::{se3_exp, se3_exp_jet, SpatialFrame, SpatialFrameJet, TimeJet};
use super::trajectory::MIN_TIP_CONDITIONING;
use super::{check_finite, check_target, module_count, BackboneError, DlsOptions, IkSolution};
use crate::math::Vec3;

/// Helix coefficients a = (ω1, ω2, ω3, ε): body curvature-torsion vector ω (rad per unit s) and stretch ε (l = 1 + ε).
pub type HelixCoeffs = SVector<f64, 4>;

/// The helix backbone (module docs). Stateless; every evaluation is closed form.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Helix;

/// A tip position with its first and second time derivatives (m, m/s, m/s²; base frame).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct TipJet3 {
    /// x(1) (m).
    pub p: Vec3,
    /// ẋ(1) (m/s).
    pub v: Vec3,
    /// ẍ(1) (m/s²).
    pub a: Vec3,
}

/// (a, ȧ, ä) of the helix (units of a, per s, per s²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HelixJet {
    /// a.
    pub a: HelixCoeffs,
    /// ȧ.
    pub ad: HelixCoeffs,
    /// ä.
    pub add: HelixCoeffs,
}

fn jet(
    a: &HelixCoeffs,
    ad: &HelixCoeffs,
    add: &HelixCoeffs,
    s: f64,
) -> (TimeJet<Vec3>, TimeJet<Vec3>) {
    let w = |c: &HelixCoeffs| Vec3::new(c[0], c[1], c[2]) * s;
    let v = |c: &HelixCoeffs, one: f64| Vec3::new((one + c[3]) * s, 0.0, 0.0);
    (
        TimeJet::new(v(a, 1.0), v(ad, 0.0), v(add, 0.0)),
        TimeJet::new(w(a), w(ad), w(add)),
    )
}

impl Helix {
    /// A helix model.
    pub fn new() -> Self {
        Self
    }

    /// The coefficients of the planar arc (a1, a2) (paper 000 Eq 20): ω = (0, 0, a1), ε = a2 − 1.
    pub fn from_arc(a1: f64, a2: f64) -> HelixCoeffs {
        Vector4::new(0.0, 0.0, a1, a2 - 1.0)
    }

    /// The body twist ξ = (v, w) = ((1 + ε) e1, ω) (per unit s; m and rad).
    pub fn twist(a: &HelixCoeffs) -> (Vec3, Vec3) {
        (Vec3::new(1.0 + a[3], 0.0, 0.0), Vec3::new(a[0], a[1], a[2]))
    }

    /// Finite coefficients and l = 1 + ε > 0.
    pub fn validate(&self, a: &HelixCoeffs) -> Result<(), BackboneError> {
        check_finite(a)?;
        let l = 1.0 + a[3];
        if l.is_nan() || l <= 0.0 {
            return Err(BackboneError::NonPositiveExtension { s: 0.0, value: l });
        }
        Ok(())
    }

    /// g(s) = exp(s ξ̂) (closed form, [`se3_exp`]).
    pub fn frame(&self, s: f64, a: &HelixCoeffs) -> SpatialFrame {
        let (v, w) = Self::twist(a);
        se3_exp(&(v * s), &(w * s))
    }

    /// x(s) (m, base frame).
    pub fn point(&self, s: f64, a: &HelixCoeffs) -> Vec3 {
        self.frame(s, a).position
    }

    /// x(1).
    pub fn tip(&self, a: &HelixCoeffs) -> Vec3 {
        self.point(1.0, a)
    }

    /// Frames at s = i/n, i = 0..n, each in closed form (no accumulation), into `out` (n = out.len() − 1).
    pub fn module_frames(
        &self,
        a: &HelixCoeffs,
        out: &mut [SpatialFrame],
    ) -> Result<(), BackboneError> {
        let n = module_count(out.len())?;
        for (i, f) in out.iter_mut().enumerate() {
            *f = self.frame(i as f64 / n as f64, a);
        }
        Ok(())
    }

    /// g(s) along a(t) with its exact first and second time derivatives (values bitwise [`frame`](Self::frame)).
    pub fn frame_jet(
        &self,
        s: f64,
        a: &HelixCoeffs,
        ad: &HelixCoeffs,
        add: &HelixCoeffs,
    ) -> SpatialFrameJet {
        let (v, w) = jet(a, ad, add, s);
        se3_exp_jet(&v, &w)
    }

    /// [`frame_jet`](Self::frame_jet) at the n + 1 module boundaries into `out`.
    pub fn module_frame_jets(
        &self,
        a: &HelixCoeffs,
        ad: &HelixCoeffs,
        add: &HelixCoeffs,
        out: &mut [SpatialFrameJet],
    ) -> Result<(), BackboneError> {
        let n = module_count(out.len())?;
        for (i, f) in out.iter_mut().enumerate() {
            *f = self.frame_jet(i as f64 / n as f64, a, ad, add);
        }
        Ok(())
    }

    /// (x(1), ∂x(1)/∂a, t(1), ∂t(1)/∂a), t = R e1 the tip tangent: column k is the first time derivative of the
    /// jet along ȧ = e_k (exact).
    #[allow(clippy::type_complexity)]
    pub fn tip_pose_and_jacobian(
        &self,
        a: &HelixCoeffs,
    ) -> (Vec3, SMatrix<f64, 3, 4>, Vec3, SMatrix<f64, 3, 4>) {
        let z = HelixCoeffs::zeros();
        let mut jx = SMatrix::<f64, 3, 4>::zeros();
        let mut jt = SMatrix::<f64, 3, 4>::zeros();
        let mut g = SpatialFrame::identity();
        for k in 0..4 {
            let mut e = z;
            e[k] = 1.0;
            let f = self.frame_jet(1.0, a, &e, &z);
            jx.set_column(k, &f.position.d);
            jt.set_column(k, &f.rotation.d.column(0).into_owned());
            g = f.frame();
        }
        (g.position, jx, g.rotation.column(0).into_owned(), jt)
    }

    /// (x(1), ∂x(1)/∂a).
    pub fn tip_and_jacobian(&self, a: &HelixCoeffs) -> (Vec3, SMatrix<f64, 3, 4>) {
        let (x, j, _, _) = self.tip_pose_and_jacobian(a);
        (x, j)
    }

    /// Tip IK by damped least squares toward `reference` from `start` ([`dls`], paper 002 §2.2): the helix nearest
    /// the reference (to first order) whose tip is `target`. Non-convergence is an error.
    pub fn ik_tip(
        &self,
        target: &Vec3,
        start: &HelixCoeffs,
        reference: &HelixCoeffs,
        opts: &DlsOptions,
    ) -> Result<IkSolution<4>, BackboneError> {
        check_target(target.as_slice())?;
        dls(target, start, reference, opts, |a| {
            self.validate(a)?;
            Ok(self.tip_and_jacobian(a))
        })
    }

    /// Tip position and tip tangent direction (normalised here; 5 conditions on 4 coefficients): Levenberg–Marquardt
    /// on r = (x(1) − target, t(1) − d), normal equations (JᵀJ + μI)Δ = −Jᵀr. Succeeds only when |r| < tolerance,
    /// i.e. some helix has that tip and tangent; otherwise [`BackboneError::NotConverged`] with the least-squares
    /// residual.
    pub fn ik_tip_direction(
        &self,
        target: &Vec3,
        direction: &Vec3,
        start: &HelixCoeffs,
        opts: &DlsOptions,
    ) -> Result<IkSolution<4>, BackboneError> {
        check_target(target.as_slice())?;
        check_target(direction.as_slice())?;
        let dn = direction.norm();
        if dn == 0.0 {
            return Err(BackboneError::Config {
                field: "direction",
                value: dn,
                allowed: "a non-zero vector",
            });
        }
        let d = direction / dn;
        self.validate(start)?;
        let eval = |a: &HelixCoeffs| {
            let (x, jx, t, jt) = self.tip_pose_and_jacobian(a);
            let mut r = SVector::<f64, 6>::zeros();
            let mut j = SMatrix::<f64, 6, 4>::zeros();
            for i in 0..3 {
                r[i] = x[i] - target[i];
                r[3 + i] = t[i] - d[i];
                for k in 0..4 {
                    j[(i, k)] = jx[(i, k)];
                    j[(3 + i, k)] = jt[(i, k)];
                }
            }
            (r, j)
        };
        let mut a = *start;
        let (mut r, mut j) = eval(&a);
        let mut mu = opts.damping * opts.damping;
        for it in 0..opts.max_iterations {
            let rn = r.norm();
            if rn < opts.tolerance {
                return Ok(IkSolution {
                    coeffs: a,
                    residual: rn,
                    iterations: it,
                });
            }
            let jtj: Matrix4<f64> = j.transpose() * j;
            let g: Vector4<f64> = j.transpose() * r;
            let mut accepted = false;
            for _ in 0..40 {
                let Some(mut step) = solve_small(jtj + Matrix4::identity() * mu, -g) else {
                    break;
                };
                let sn = step.norm();
                if sn > opts.max_step {
                    step *= opts.max_step / sn;
                }
                let cand = a + step;
                if self.validate(&cand).is_ok() {
                    let (rc, jc) = eval(&cand);
                    if rc.norm() < rn {
                        a = cand;
                        r = rc;
                        j = jc;
                        mu = (mu * 0.3).max(1e-15);
                        accepted = true;
                        break;
                    }
                }
                mu *= 4.0;
            }
            if !accepted {
                break;
            }
        }
        let rn = r.norm();
        if rn < opts.tolerance {
            return Ok(IkSolution {
                coeffs: a,
                residual: rn,
                iterations: opts.max_iterations,
            });
        }
        Err(BackboneError::NotConverged {
            residual: rn,
            iterations: opts.max_iterations,
            tolerance: opts.tolerance,
        })
    }

    /// Coefficients and exact rates for a tip jet: a = [`ik_tip`](Self::ik_tip)(p) from `guess` toward
    /// `reference`, ȧ = J⁺ṗ, ä = J⁺(p̈ − c), c = ẍ(1) of the jet (a, ȧ, 0) (the ȧᵀ∂²x/∂a²ȧ term, exact), with
    /// J⁺ = Jᵀ(JJᵀ)⁻¹. Refused when σ_min/σ_max of J is below [`MIN_TIP_CONDITIONING`]
    /// ([`BackboneError::SingularJacobian`]).
    pub fn coeffs_from_tip(
        &self,
        tip: &TipJet3,
        guess: &HelixCoeffs,
        reference: &HelixCoeffs,
        opts: &DlsOptions,
    ) -> Result<HelixJet, BackboneError> {
        let a = self.ik_tip(&tip.p, guess, reference, opts)?.coeffs;
        let (_, j) = self.tip_and_jacobian(&a);
        let m: Matrix3<f64> = j * j.transpose();
        let eig = m.symmetric_eigenvalues();
        let (lo, hi) = (eig.min(), eig.max());
        if lo.is_nan() || lo < MIN_TIP_CONDITIONING * MIN_TIP_CONDITIONING * hi {
            return Err(BackboneError::SingularJacobian {
                det: m.determinant().abs().sqrt(),
            });
        }
        let mi = m
            .try_inverse()
            .ok_or(BackboneError::SingularJacobian { det: 0.0 })?;
        let ad = j.transpose() * (mi * tip.v);
        let curv = self
            .frame_jet(1.0, &a, &ad, &HelixCoeffs::zeros())
            .position
            .dd;
        let add = j.transpose() * (mi * (tip.a - curv));
        Ok(HelixJet { a, ad, add })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::backbone::arc::Arc;
    use crate::model::backbone::modal::ModeFamily;
    use crate::model::backbone::spatial::SpatialModal;
    use crate::model::backbone::PlanarBackbone;

    fn coeffs() -> [HelixCoeffs; 4] {
        [
            Vector4::new(0.7, -1.1, 2.3, 0.15),
            Vector4::new(0.0, 0.0, 0.0, -0.2),
            Vector4::new(1e-5, 2e-5, -3e-5, 0.0),
            Vector4::new(-3.0, 4.0, 5.5, 0.4),
        ]
    }

    /// ω = (0, 0, a1), 1 + ε = a2 is the planar arc: positions, angles and the exact jets (closed forms on both
    /// sides, independent code), to rounding.
    #[test]
    fn planar_coefficients_are_the_arc() {
        let arc = Arc::new();
        let mut worst = 0.0f64;
        for &(a1, a2, r1, r2, q1, q2) in &[
            (1.2, 1.1, 0.5, -0.3, 1.5, 2.0),
            (-2.9, 0.8, -1.0, 0.2, -0.4, 0.7),
            (0.0, 1.0, 0.3, 0.1, 0.0, -1.0),
            (1e-7, 1.3, 2.0, 0.0, 1.0, 0.5),
        ] {
            let a = Helix::from_arc(a1, a2);
            let ad = Vector4::new(0.0, 0.0, r1, r2);
            let add = Vector4::new(0.0, 0.0, q1, q2);
            for k in 0..=10 {
                let s = k as f64 / 10.0;
                let p = arc.point_rates(
                    s,
                    &nalgebra::Vector2::new(a1, a2),
                    &nalgebra::Vector2::new(r1, r2),
                    &nalgebra::Vector2::new(q1, q2),
                );
                let h = Helix.frame_jet(s, &a, &ad, &add);
                for (x, y) in [
                    (h.position.v, p.position),
                    (h.position.d, p.velocity),
                    (h.position.dd, p.acceleration),
                ] {
                    worst = worst.max((x.xy() - y).norm()).max(x.z.abs());
                }
                let (sn, cs) = p.theta.v.sin_cos();
                let rz = Matrix3::new(cs, -sn, 0.0, sn, cs, 0.0, 0.0, 0.0, 1.0);
                worst = worst.max((h.rotation.v - rz).amax());
                // θ̇ and θ̈: the angular velocity and acceleration about z
                worst = worst.max((h.angular_velocity() - Vec3::z() * p.theta.d).amax());
                worst = worst.max((h.angular_acceleration() - Vec3::z() * p.theta.dd).amax());
            }
        }
        println!("helix vs arc, worst {worst:e}");
        assert!(worst < 1e-13, "{worst}");
    }

    /// The closed form equals the order-4 Magnus integration of the same constant twist (SpatialModal with one
    /// constant mode per axis and one constant ε mode), values and exact jets, and the module congruence
    /// g(σ + Δ) = g(σ)·g(Δ) holds.
    #[test]
    fn closed_form_equals_magnus_and_modules_are_congruent() {
        let sp = SpatialModal::<4>::new(ModeFamily::Legendre, 1, ModeFamily::Legendre, 7).unwrap();
        let (ad, add) = (
            Vector4::new(0.4, -0.8, 0.3, 0.2),
            Vector4::new(-1.0, 0.5, 2.0, -0.3),
        );
        let mut worst = 0.0f64;
        for a in coeffs() {
            for k in 0..=8 {
                let s = k as f64 / 8.0;
                let h = Helix.frame_jet(s, &a, &ad, &add);
                let m = sp.frame_jet(s, &a, &ad, &add);
                let sc = 1.0 + a.amax() * a.amax();
                for (x, y) in [
                    (h.rotation.v, m.rotation.v),
                    (h.rotation.d, m.rotation.d),
                    (h.rotation.dd, m.rotation.dd),
                ] {
                    worst = worst.max((x - y).amax() / sc);
                }
                for (x, y) in [
                    (h.position.v, m.position.v),
                    (h.position.d, m.position.d),
                    (h.position.dd, m.position.dd),
                ] {
                    worst = worst.max((x - y).amax() / sc);
                }
                let g = Helix.frame(s * 0.6, &a).compose(&Helix.frame(s * 0.4, &a));
                let f = Helix.frame(s, &a);
                worst = worst
                    .max((g.rotation - f.rotation).amax())
                    .max((g.position - f.position).amax());
            }
        }
        println!("helix closed form vs Magnus, worst {worst:e}");
        assert!(worst < 1e-11, "{worst}");
    }

    /// The jets are the time derivatives: central differences along a(t) = a + ȧt + ät²/2, O(h²).
    #[test]
    fn jets_match_finite_differences() {
        let (ad, add) = (
            Vector4::new(0.4, -0.8, 0.3, 0.2),
            Vector4::new(-1.0, 0.5, 2.0, -0.3),
        );
        let h = 1e-4;
        let mut worst = 0.0f64;
        for a in coeffs() {
            let at = |t: f64| a + ad * t + add * (0.5 * t * t);
            for s in [0.3, 1.0] {
                let j = Helix.frame_jet(s, &a, &ad, &add);
                let (p, z, m) = (
                    Helix.frame(s, &at(h)),
                    Helix.frame(s, &at(0.0)),
                    Helix.frame(s, &at(-h)),
                );
                let dx = (p.position - m.position) / (2.0 * h);
                let ddx = (p.position - z.position * 2.0 + m.position) / (h * h);
                let dr = (p.rotation - m.rotation) / (2.0 * h);
                let ddr = (p.rotation - z.rotation * 2.0 + m.rotation) / (h * h);
                let sc = 1.0 + a.amax().powi(2) * 10.0;
                worst = worst
                    .max((dx - j.position.d).amax() / sc)
                    .max((ddx - j.position.dd).amax() / sc)
                    .max((dr - j.rotation.d).amax() / sc)
                    .max((ddr - j.rotation.dd).amax() / sc);
            }
        }
        println!("helix jets vs FD, worst {worst:e}");
        assert!(worst < 1e-5, "{worst}");
    }

    #[test]
    fn tip_ik_round_trips_and_coefficient_jets_move_the_tip_exactly() {
        let opts = DlsOptions::default();
        let a0 = Vector4::new(0.7, -1.1, 2.3, 0.15);
        let target = Helix.tip(&a0);
        let sol = Helix
            .ik_tip(&target, &HelixCoeffs::zeros(), &HelixCoeffs::zeros(), &opts)
            .unwrap();
        assert!((Helix.tip(&sol.coeffs) - target).norm() < 1e-11);
        // position + direction: 5 conditions, the generating helix is recovered
        let t = Helix.frame(1.0, &a0).rotation.column(0).into_owned();
        let sol = Helix
            .ik_tip_direction(
                &target,
                &(t * 3.0),
                &Vector4::new(0.5, -0.8, 2.0, 0.1),
                &opts,
            )
            .unwrap();
        assert!((sol.coeffs - a0).amax() < 1e-9, "{:?}", sol.coeffs);
        // an unreachable tangent (pointing back at the base along the chord from a straight tip) is refused
        let bad = Helix.ik_tip_direction(
            &Vec3::new(0.5, 0.0, 0.0),
            &Vec3::new(-1.0, 0.0, 0.0),
            &Vector4::new(0.1, 0.1, 0.1, 0.0),
            &opts,
        );
        assert!(
            matches!(bad, Err(BackboneError::NotConverged { .. })),
            "{bad:?}"
        );
        // coefficient jets
        let tip = TipJet3 {
            p: target,
            v: Vec3::new(0.2, -0.1, 0.3),
            a: Vec3::new(-0.5, 0.4, 1.0),
        };
        let cj = Helix.coeffs_from_tip(&tip, &a0, &a0, &opts).unwrap();
        let f = Helix.frame_jet(1.0, &cj.a, &cj.ad, &cj.add);
        let e = (f.position.v - tip.p)
            .norm()
            .max((f.position.d - tip.v).norm())
            .max((f.position.dd - tip.a).norm());
        assert!(e < 1e-10, "{e}");
        // a zero direction is refused
        assert!(Helix
            .ik_tip_direction(&target, &Vec3::zeros(), &a0, &opts)
            .is_err());
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        for a in coeffs() {
            let (_, j, _, jt) = Helix.tip_pose_and_jacobian(&a);
            for k in 0..4 {
                let h = 1e-6;
                let mut e = HelixCoeffs::zeros();
                e[k] = h;
                let (p, m) = (Helix.frame(1.0, &(a + e)), Helix.frame(1.0, &(a - e)));
                let dx = (p.position - m.position) / (2.0 * h);
                let dt = (p.rotation.column(0) - m.rotation.column(0)) / (2.0 * h);
                assert!((dx - j.column(k)).amax() < 1e-7, "{k}");
                assert!((dt - jt.column(k)).amax() < 1e-7, "{k}");
            }
        }
    }
}
