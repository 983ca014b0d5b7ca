//! Fake hardware for the hydraulic shoulder: the "true" plant the controller is tested against.
//!
//! Dynamics (paper 004, Eq 13-14) with the plant's own parameters:
//! `M(θ) θ̈ + C(θ, θ̇) θ̇ + G(θ) = Jᵀ f − Jᵀ c_l J θ̇`, first-order hydraulic force loops
//! `ḟ = (f_cmd − f)/τ_f`, optional viscous leg damping `c_l` [N·s/m], integrated by classic RK4 with a
//! fixed internal step (default 0.1 ms) inside each published period. LVDT lengths, leg rates and
//! Hall-effect forces are measured with Gaussian noise from a seeded SplitMix64 generator, plus an
//! optional constant per-leg length offset (a faulty LVDT, as in ros2_control's mock hardware).
//!
//! Guards: non-finite commands are replaced by the last finite command; commands are clipped to
//! ±`force_limit`; each angle is held inside ±`hard_stop` by an inelastic mechanical stop (angle
//! clamped, that rate component zeroed); a non-finite integration step is rejected (state kept, rates
//! zeroed). The state therefore never becomes NaN.

use crate::control::shoulder::ShoulderMeasurement;
use crate::math::{Vec3, Vec4};
use crate::model::shoulder::{
    check_range, dynamics_terms, kinetic_energy, lengths_and_jacobian, potential_energy,
    ShoulderModel, ShoulderModelError, ANGLE_LIMIT,
};

/// Plant parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShoulderPlantConfig {
    /// The plant's model before `mass_scale` is applied (defaults to the nominal model).
    pub model: ShoulderModel,
    /// Factor on the platform mass and inertia (model mismatch vs the controller's nominal, e.g. 1.2).
    pub mass_scale: f64,
    /// Hydraulic force-loop time constant τ_f [s]; 0 = ideal force source.
    pub force_time_constant: f64,
    /// Viscous damping of each leg [N·s/m] (not in the nominal model).
    pub leg_damping: f64,
    /// LVDT length noise σ [m].
    pub length_noise: f64,
    /// Leg-rate noise σ [m/s].
    pub rate_noise: f64,
    /// Force-sensor noise σ [N].
    pub force_noise: f64,
    /// Constant LVDT offset per leg [m] (fault injection).
    pub length_offset: Vec4,
    /// Actuator capability: commands clipped to ±force_limit [N].
    pub force_limit: f64,
    /// Mechanical stop on each Euler angle [rad] (> π/6).
    pub hard_stop: f64,
    /// Internal RK4 step [s].
    pub step: f64,
    /// PRNG seed for the sensor noise.
    pub seed: u64,
    /// Initial orientation [rad] (at rest, forces at zero).
    pub initial_angles: Vec3,
}

impl Default for ShoulderPlantConfig {
    /// Nominal model, no mismatch, τ_f = 2 ms (≈ 80 Hz force bandwidth, typical of servo-valve force
    /// loops), no damping, σ_l = 5 µm (LVDT + 16-bit ADC), σ_l̇ = 0.5 mm/s (filtered derivative),
    /// σ_f = 2 N, no offset, ±3000 N, stops at π/6 + 0.15 rad, 0.1 ms RK4 step, seed 1.
    fn default() -> Self {
        Self {
            model: ShoulderModel::default(),
            mass_scale: 1.0,
            force_time_constant: 2e-3,
            leg_damping: 0.0,
            length_noise: 5e-6,
            rate_noise: 5e-4,
            force_noise: 2.0,
            length_offset: Vec4::zeros(),
            force_limit: 3000.0,
            hard_stop: ANGLE_LIMIT + 0.15,
            step: 1e-4,
            seed: 1,
            initial_angles: Vec3::zeros(),
        }
    }
}

impl ShoulderPlantConfig {
    /// Validate every field (names the field, value and allowed range on error).
    pub fn validate(&self) -> Result<(), ShoulderModelError> {
        self.model.validate()?;
        check_range("mass_scale", self.mass_scale, 0.1, 10.0)?;
        check_range("force_time_constant", self.force_time_constant, 0.0, 1.0)?;
        check_range("leg_damping", self.leg_damping, 0.0, 1e6)?;
        check_range("length_noise", self.length_noise, 0.0, 1e-2)?;
        check_range("rate_noise", self.rate_noise, 0.0, 1.0)?;
        check_range("force_noise", self.force_noise, 0.0, 1e4)?;
        for i in 0..4 {
            check_range("length_offset", self.length_offset[i], -0.1, 0.1)?;
        }
        check_range("force_limit", self.force_limit, 0.0, 1e6)?;
        check_range("hard_stop", self.hard_stop, ANGLE_LIMIT, 1.2)?;
        check_range("step", self.step, 1e-7, 1e-2)?;
        for i in 0..3 {
            check_range(
                "initial_angles",
                self.initial_angles[i],
                -self.hard_stop,
                self.hard_stop,
            )?;
        }
        Ok(())
    }
}

/// SplitMix64 generator with Box–Muller normals: tiny, deterministic, no crate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplitMix64 {
    state: u64,
    spare: Option<f64>,
}

impl SplitMix64 {
    /// Seeded generator.
    pub fn new(seed: u64) -> Self {
        Self {
            state: seed,
            spare: None,
        }
    }
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in (0, 1].
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }
    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let r = (-2.0 * self.uniform().ln()).sqrt();
        let (s, c) = (2.0 * std::f64::consts::PI * self.uniform()).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct State {
    q: Vec3,
    qd: Vec3,
    f: Vec4,
}

/// The simulated shoulder. `Copy`, deterministic for a given seed, no allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShoulderPlant {
    cfg: ShoulderPlantConfig,
    model: ShoulderModel,
    s: State,
    cmd: Vec4,
    time: f64,
    rng: SplitMix64,
}

impl ShoulderPlant {
    /// Build the plant: validates `cfg` and applies `mass_scale` to the model.
    pub fn new(cfg: ShoulderPlantConfig) -> Result<Self, ShoulderModelError> {
        cfg.validate()?;
        let mut model = cfg.model;
        model.inertia = model.inertia.scaled(cfg.mass_scale);
        Ok(Self {
            cfg,
            model,
            s: State {
                q: cfg.initial_angles,
                qd: Vec3::zeros(),
                f: Vec4::zeros(),
            },
            cmd: Vec4::zeros(),
            time: 0.0,
            rng: SplitMix64::new(cfg.seed),
        })
    }

    /// The plant's true model (after `mass_scale`).
    pub fn model(&self) -> &ShoulderModel {
        &self.model
    }
    /// True orientation θ [rad].
    pub fn angles(&self) -> Vec3 {
        self.s.q
    }
    /// True rates θ̇ [rad/s].
    pub fn rates(&self) -> Vec3 {
        self.s.qd
    }
    /// Actual (lagged) leg forces f [N], positive in compression.
    pub fn forces(&self) -> Vec4 {
        self.s.f
    }
    /// Simulated time [s].
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Set the state (tests, resets): angles [rad], rates [rad/s], actual forces [N] (also the held
    /// command).
    pub fn set_state(&mut self, angles: Vec3, rates: Vec3, forces: Vec4) {
        self.s = State {
            q: angles,
            qd: rates,
            f: forces,
        };
        self.cmd = forces;
        self.guard();
    }
    /// Inject or clear a per-leg LVDT offset [m].
    pub fn set_length_offset(&mut self, offset: Vec4) {
        self.cfg.length_offset = offset;
    }

    /// Total mechanical energy `T + U` of the true model [J] (paper Eq 10-11).
    pub fn energy(&self) -> f64 {
        kinetic_energy(&self.model, &self.s.q, &self.s.qd)
            + potential_energy(&self.model, &self.s.q)
    }

    fn deriv(&self, s: &State) -> State {
        let (_, j) = lengths_and_jacobian(&self.model, &s.q);
        let d = dynamics_terms(&self.model, &s.q, &s.qd);
        let ld = j * s.qd;
        let tau = j.transpose() * (s.f - ld * self.cfg.leg_damping);
        let qdd =
            d.m.cholesky()
                .map(|ch| ch.solve(&(tau - d.n)))
                .unwrap_or_else(Vec3::zeros);
        let fd = if self.cfg.force_time_constant > 0.0 {
            (self.cmd - s.f) / self.cfg.force_time_constant
        } else {
            Vec4::zeros()
        };
        State {
            q: s.qd,
            qd: qdd,
            f: fd,
        }
    }

    fn guard(&mut self) {
        let lim = self.cfg.hard_stop;
        for i in 0..3 {
            if !self.s.q[i].is_finite() {
                self.s.q[i] = 0.0;
                self.s.qd[i] = 0.0;
            }
            if !self.s.qd[i].is_finite() {
                self.s.qd[i] = 0.0;
            }
            if self.s.q[i] > lim {
                self.s.q[i] = lim;
                self.s.qd[i] = self.s.qd[i].min(0.0);
            } else if self.s.q[i] < -lim {
                self.s.q[i] = -lim;
                self.s.qd[i] = self.s.qd[i].max(0.0);
            }
        }
        for i in 0..4 {
            if !self.s.f[i].is_finite() {
                self.s.f[i] = self.cmd[i];
            }
        }
    }

    fn rk4(&mut self, h: f64) {
        let s = self.s;
        let add = |a: &State, k: &State, c: f64| State {
            q: a.q + k.q * c,
            qd: a.qd + k.qd * c,
            f: a.f + k.f * c,
        };
        let k1 = self.deriv(&s);
        let k2 = self.deriv(&add(&s, &k1, 0.5 * h));
        let k3 = self.deriv(&add(&s, &k2, 0.5 * h));
        let k4 = self.deriv(&add(&s, &k3, h));
        let mut n = State {
            q: s.q + (k1.q + (k2.q + k3.q) * 2.0 + k4.q) * (h / 6.0),
            qd: s.qd + (k1.qd + (k2.qd + k3.qd) * 2.0 + k4.qd) * (h / 6.0),
            f: s.f + (k1.f + (k2.f + k3.f) * 2.0 + k4.f) * (h / 6.0),
        };
        if self.cfg.force_time_constant <= 0.0 {
            n.f = self.cmd;
        }
        let finite =
            n.q.iter()
                .chain(n.qd.iter())
                .chain(n.f.iter())
                .all(|x| x.is_finite());
        if finite {
            self.s = n;
        } else {
            self.s.qd = Vec3::zeros();
        }
        self.guard();
    }

    /// Advance by `period` [s] holding `commanded_forces` [N] (zero-order hold), in
    /// `ceil(period / step)` equal RK4 substeps. Non-finite or non-positive periods do nothing.
    pub fn step(&mut self, period: f64, commanded_forces: &Vec4) {
        if !(period.is_finite() && period > 0.0) {
            return;
        }
        let lim = self.cfg.force_limit;
        for i in 0..4 {
            let c = commanded_forces[i];
            if c.is_finite() {
                self.cmd[i] = c.clamp(-lim, lim);
            }
        }
        if self.cfg.force_time_constant <= 0.0 {
            self.s.f = self.cmd;
        }
        let n = (period / self.cfg.step).ceil().clamp(1.0, 1e7) as usize;
        let h = period / n as f64;
        for _ in 0..n {
            self.rk4(h);
        }
        self.time += period;
    }

    /// Sample the sensors: LVDT lengths (+ offset + noise), leg rates `J θ̇` (+ noise) and actual forces
    /// (+ noise), all per leg.
    pub fn measure(&mut self) -> ShoulderMeasurement {
        let (l, j) = lengths_and_jacobian(&self.model, &self.s.q);
        let ld = j * self.s.qd;
        let mut m = ShoulderMeasurement {
            lengths: l + self.cfg.length_offset,
            rates: ld,
            forces: self.s.f,
        };
        for i in 0..4 {
            m.lengths[i] += self.cfg.length_noise * self.rng.normal();
            m.rates[i] += self.cfg.rate_noise * self.rng.normal();
            m.forces[i] += self.cfg.force_noise * self.rng.normal();
        }
        m
    }
}

impl crate::sim::Plant for ShoulderPlant {
    type Command = Vec4;
    type Measurement = ShoulderMeasurement;
    fn update(
        &mut self,
        _t: f64,
        dt: f64,
        cmd: Option<&Vec4>,
        out: &mut ShoulderMeasurement,
    ) -> Result<(), crate::sim::PlantError> {
        if dt > 0.0 {
            self.step(dt, &cmd.copied().unwrap_or_else(Vec4::zeros));
        }
        *out = self.measure();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::shoulder::jacobian;

    fn quiet(cfg: ShoulderPlantConfig) -> ShoulderPlantConfig {
        ShoulderPlantConfig {
            length_noise: 0.0,
            rate_noise: 0.0,
            force_noise: 0.0,
            ..cfg
        }
    }

    #[test]
    fn free_motion_conserves_energy_zero_gravity() {
        let mut cfg = quiet(ShoulderPlantConfig::default());
        cfg.model.inertia.gravity = Vec3::zeros();
        cfg.force_time_constant = 0.0;
        let mut p = ShoulderPlant::new(cfg).unwrap();
        p.set_state(
            Vec3::new(0.1, -0.2, 0.05),
            Vec3::new(0.05, -0.04, 0.08),
            Vec4::zeros(),
        );
        let e0 = p.energy();
        let mut max_drift: f64 = 0.0;
        for _ in 0..5000 {
            p.step(1e-3, &Vec4::zeros());
            max_drift = max_drift.max((p.energy() - e0).abs());
        }
        assert!(
            p.angles().amax() < ANGLE_LIMIT,
            "left the workspace: {:?}",
            p.angles()
        );
        eprintln!(
            "zero-g energy drift over 5 s: {:e} J of {e0:e} J",
            max_drift
        );
        assert!(max_drift < 1e-10 * e0.max(1e-12) + 1e-15);
    }

    #[test]
    fn hanging_pendulum_conserves_energy() {
        // Shoulder mounted upside down (gravity along +z of {A}): θ = 0 is a stable equilibrium and the
        // platform swings with gravity, inertia and Coriolis coupling for 5 s.
        let mut cfg = quiet(ShoulderPlantConfig::default());
        cfg.model.inertia.gravity = Vec3::new(0.0, 0.0, 9.81);
        cfg.force_time_constant = 0.0;
        let mut p = ShoulderPlant::new(cfg).unwrap();
        p.set_state(
            Vec3::new(0.3, -0.25, 0.1),
            Vec3::new(0.0, 0.5, 0.0),
            Vec4::zeros(),
        );
        let e0 = p.energy();
        let mut max_drift: f64 = 0.0;
        let mut max_angle: f64 = 0.0;
        for _ in 0..5000 {
            p.step(1e-3, &Vec4::zeros());
            max_drift = max_drift.max((p.energy() - e0).abs());
            max_angle = max_angle.max(p.angles().amax());
        }
        eprintln!(
            "pendulum energy drift over 5 s: {max_drift:e} J (E0 = {e0} J), max |θ| {max_angle}"
        );
        assert!(max_angle < cfg.hard_stop, "hit the stop, test invalid");
        assert!(max_drift < 1e-9 * e0.abs().max(1.0));
    }

    #[test]
    fn energy_rate_equals_leg_power() {
        // With forces and damping: E(t) − E(0) = ∫ (fᵀ l̇ − c |l̇|²) dt, the power computed from the
        // model's Jacobian and the plant's state (trapezoid rule on 0.1 ms samples).
        // Hanging mount (gravity +z, stable) so the platform stays off the mechanical stops.
        let mut cfg = quiet(ShoulderPlantConfig::default());
        cfg.leg_damping = 20.0;
        cfg.model.inertia.gravity = Vec3::new(0.0, 0.0, 9.81);
        let mut p = ShoulderPlant::new(cfg).unwrap();
        let m = *p.model();
        let power = |p: &ShoulderPlant| {
            let ld = jacobian(&m, &p.angles()) * p.rates();
            p.forces().dot(&ld) - cfg.leg_damping * ld.norm_squared()
        };
        let e0 = p.energy();
        let mut work = 0.0;
        let mut pw = power(&p);
        let dt = 1e-4;
        let mut max_err: f64 = 0.0;
        for k in 0..5000 {
            let t = k as f64 * dt;
            // A varying torque plus a weak spring on θ (to stay off the stops) and a varying
            // squeeze; any forces will do for the energy identity.
            let j = jacobian(&m, &p.angles());
            let tau = Vec3::new((7.0 * t).sin(), (5.0 * t).cos(), 0.5 * (3.0 * t).sin()) * 1.5
                - p.angles() * 5.0;
            let squeeze = Vec4::repeat(50.0 + 20.0 * (11.0 * t).sin());
            let f = crate::model::shoulder::distribute_forces(&j, &tau, &squeeze).unwrap();
            p.step(dt, &f);
            let pn = power(&p);
            work += 0.5 * (pw + pn) * dt;
            pw = pn;
            max_err = max_err.max((p.energy() - e0 - work).abs());
        }
        eprintln!(
            "energy balance error {max_err:e} J, work {work} J, |θ| {:?}",
            p.angles()
        );
        assert!(
            p.angles().amax() < cfg.hard_stop - 0.05,
            "near the stop, test invalid"
        );
        assert!(work.abs() > 0.01, "test does no work");
        assert!(max_err < 1e-6 * work.abs().max(1.0));
    }

    #[test]
    fn force_lag_is_first_order() {
        let cfg = quiet(ShoulderPlantConfig::default());
        let mut p = ShoulderPlant::new(cfg).unwrap();
        // Hold the platform by setting rates zero each step is not needed: measure f after τ_f.
        let cmd = Vec4::new(100.0, 100.0, 100.0, 100.0); // uniform squeeze: τ ≈ 0 at home
        p.step(cfg.force_time_constant, &cmd);
        let expected = 100.0 * (1.0 - (-1.0f64).exp());
        for i in 0..4 {
            assert!((p.forces()[i] - expected).abs() < 1e-5, "{:?}", p.forces());
        }
    }

    #[test]
    fn guards_keep_state_finite() {
        let cfg = ShoulderPlantConfig::default();
        let mut p = ShoulderPlant::new(cfg).unwrap();
        p.step(1e-3, &Vec4::new(f64::NAN, f64::INFINITY, -1e12, 1e12));
        for _ in 0..2000 {
            p.step(1e-3, &Vec4::new(3000.0, -3000.0, 3000.0, -3000.0));
        }
        p.step(f64::NAN, &Vec4::zeros());
        assert!(p
            .angles()
            .iter()
            .chain(p.rates().iter())
            .all(|x| x.is_finite()));
        assert!(p.angles().amax() <= cfg.hard_stop);
        let m = p.measure();
        assert!(m.lengths.iter().all(|x| x.is_finite()));
    }

    #[test]
    fn noise_is_deterministic_and_has_requested_sigma() {
        let mut a = SplitMix64::new(7);
        let mut b = SplitMix64::new(7);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let x = a.normal();
            assert_eq!(x.to_bits(), b.normal().to_bits());
            s += x;
            s2 += x * x;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(
            mean.abs() < 0.01 && (var - 1.0).abs() < 0.02,
            "mean {mean} var {var}"
        );
    }
}
