//! Position controller of the hydraulic shoulder (paper 004, §V-VII).
//!
//! Computed torque with minimum 2-norm force distribution (Eq 16-21):
//! `F = (Jᵀ)⁺ [M₀(θ̈d + Kv ė + Kp e) + N₀] + (I − (Jᵀ)⁺Jᵀ) f0`, with the paper's robust gain rule
//! (Theorem, Eq 42) `M₀ Kp = kp·I`, `M₀ Kv = kv·I`, i.e. `M₀(Kv ė + Kp e) = kv ė + kp e`: the scalar
//! gains `kp` [N·m/rad] and `kv` [N·m·s/rad] act in torque space and the nominal model only supplies
//! the feedforward `M₀(θ)θ̈d + N₀(θ, θ̇)`.
//!
//! The comparison "simple PD control with the same gains" (§VII) is read as the *linear* controller
//! `F = (Jᵀ)⁺ [kp e + kv ė] + (I − (Jᵀ)⁺Jᵀ) f0`: no gravity compensation and no feedforward (the paper
//! calls it "a simple linear controller"; gravity compensation would make it nonlinear and
//! model-based). The preload has no effect on τ in either mode.
//!
//! State estimate (no orientation sensor, §II): θ̂ from the four LVDT lengths by Gauss–Newton forward
//! kinematics warm-started at the last estimate, `θ̂̇ = J⁺ l̇` (least squares); the FK residual flags a
//! faulty LVDT. Everything is fixed-size: no allocation, no I/O.

use crate::math::{Vec3, Vec4};
use crate::model::shoulder::{
    dynamics_terms, forward_kinematics, gravity_torque, jacobian, normal_inverse,
    null_space_projector_with, transpose_pinv_with, FkOptions, ShoulderModel, ShoulderModelError,
    ANGLE_LIMIT,
};

/// Control law selector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum ShoulderMode {
    /// Robust computed torque (Eq 17-21 with the gain rule Eq 42).
    #[default]
    ComputedTorque,
    /// Linear PD in torque space with the same kp, kv, no gravity compensation (§VII comparison).
    Pd,
}

/// Errors of the shoulder controller.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ShoulderControlError {
    /// A configuration value is out of range (field, value and range named).
    #[error("invalid shoulder controller config: {0}")]
    Config(ShoulderModelError),
    /// A measurement or setpoint component is NaN/inf.
    #[error("{field} has a non-finite component")]
    NonFiniteInput {
        /// Input name, e.g. `measurement.lengths`.
        field: &'static str,
    },
    /// The state estimate failed (FK did not converge, left the workspace, or J singular).
    #[error("state estimation failed: {0}")]
    Estimation(ShoulderModelError),
}

/// A multi-sine term `A sin(2π f t + φ)`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SineTerm {
    /// Amplitude A [rad].
    pub amplitude: f64,
    /// Frequency f [Hz].
    pub frequency: f64,
    /// Phase φ [rad].
    pub phase: f64,
}

/// Smooth reference trajectory θd(t): per axis, a sum of two sines multiplied by a quintic ramp-in
/// `w(s) = 10s³ − 15s⁴ + 6s⁵`, `s = t / ramp` (so θd, θ̇d and θ̈d all start at 0 and the motion
/// starts from rest). Rates and accelerations are exact derivatives.
///
/// Default (used by the node when no setpoint topic is connected and by the closed-loop tests):
/// x: 0.25 sin(2π·0.4t) + 0.10 sin(2π·1.0t + 0.5); y: 0.25 sin(2π·0.3t + 1.0) + 0.10 sin(2π·0.9t);
/// z: 0.30 sin(2π·0.5t + 2.0) + 0.10 sin(2π·1.3t); ramp 1 s. Peak |θd| ≤ 0.40 rad < π/6, peak
/// |θ̈d| ≈ 6-9 rad/s²: a brisk but realistic motion where inertia, Coriolis and gravity (up to
/// ≈ 2.9 N·m) all matter, which is the regime where §VII's CT-vs-PD comparison is meaningful.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShoulderTrajectory {
    /// Two sine terms per axis (x, y, z).
    pub terms: [[SineTerm; 2]; 3],
    /// Ramp-in duration [s] (> 0).
    pub ramp: f64,
    /// Constant offset added to each axis [rad].
    pub offset: Vec3,
}

impl Default for ShoulderTrajectory {
    fn default() -> Self {
        let t = |amplitude, frequency, phase| SineTerm {
            amplitude,
            frequency,
            phase,
        };
        Self {
            terms: [
                [t(0.25, 0.4, 0.0), t(0.10, 1.0, 0.5)],
                [t(0.25, 0.3, 1.0), t(0.10, 0.9, 0.0)],
                [t(0.30, 0.5, 2.0), t(0.10, 1.3, 0.0)],
            ],
            ramp: 1.0,
            offset: Vec3::zeros(),
        }
    }
}

impl ShoulderTrajectory {
    /// Check that the peak |θd| bound `|offset| + Σ|A|` stays within ±π/6 per axis, frequencies in
    /// [0, 20] Hz and ramp in [1 ms, 100 s].
    pub fn validate(&self) -> Result<(), ShoulderModelError> {
        use crate::model::shoulder::check_range as check;
        check("trajectory.ramp", self.ramp, 1e-3, 100.0)?;
        for axis in 0..3 {
            let mut peak = self.offset[axis].abs();
            for term in &self.terms[axis] {
                check("trajectory.frequency", term.frequency, 0.0, 20.0)?;
                check("trajectory.phase", term.phase, -1e3, 1e3)?;
                peak += term.amplitude.abs();
            }
            check(
                "trajectory peak |offset| + Σ|amplitude|",
                peak,
                0.0,
                ANGLE_LIMIT,
            )?;
        }
        Ok(())
    }

    /// Sample θd, θ̇d, θ̈d at time t [s] (t < 0 gives the rest state at the offset).
    pub fn setpoint(&self, t: f64) -> ShoulderSetpoint {
        let (w, wd, wdd) = if t <= 0.0 {
            (0.0, 0.0, 0.0)
        } else if t >= self.ramp {
            (1.0, 0.0, 0.0)
        } else {
            let s = t / self.ramp;
            let r = self.ramp;
            (
                s * s * s * (10.0 + s * (-15.0 + 6.0 * s)),
                s * s * (30.0 + s * (-60.0 + 30.0 * s)) / r,
                s * (60.0 + s * (-180.0 + 120.0 * s)) / (r * r),
            )
        };
        let mut sp = ShoulderSetpoint {
            angles: self.offset,
            rates: Vec3::zeros(),
            accelerations: Vec3::zeros(),
        };
        for axis in 0..3 {
            let (mut q, mut qd, mut qdd) = (0.0, 0.0, 0.0);
            for term in &self.terms[axis] {
                let om = 2.0 * std::f64::consts::PI * term.frequency;
                let (s, c) = (om * t + term.phase).sin_cos();
                q += term.amplitude * s;
                qd += term.amplitude * om * c;
                qdd -= term.amplitude * om * om * s;
            }
            sp.angles[axis] += w * q;
            sp.rates[axis] = wd * q + w * qd;
            sp.accelerations[axis] = wdd * q + 2.0 * wd * qd + w * qdd;
        }
        sp
    }
}

/// Desired motion in the Euler-angle coordinates θ of the shoulder model.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ShoulderSetpoint {
    /// θd [rad].
    pub angles: Vec3,
    /// θ̇d [rad/s].
    pub rates: Vec3,
    /// θ̈d [rad/s²].
    pub accelerations: Vec3,
}

/// One sample from the legs' sensors.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ShoulderMeasurement {
    /// LVDT leg lengths l [m].
    pub lengths: Vec4,
    /// Leg rates l̇ [m/s] (filtered LVDT derivative).
    pub rates: Vec4,
    /// Hall-effect leg forces [N], positive in compression.
    pub forces: Vec4,
}

/// Controller output, written in place by [`ShoulderController::update`].
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ShoulderOutput {
    /// Commanded leg forces [N], positive in compression, within [force_min, force_max].
    pub forces: Vec4,
    /// Generalized torque requested before distribution and saturation [N·m].
    pub torque: Vec3,
    /// Estimated orientation θ̂ [rad].
    pub angles: Vec3,
    /// Estimated rates θ̂̇ = J⁺ l̇ [rad/s].
    pub rates: Vec3,
    /// Tracking error e = θd − θ̂ [rad].
    pub error: Vec3,
    /// Rate error ė = θ̇d − θ̂̇ [rad/s].
    pub error_rate: Vec3,
    /// Forward-kinematics residual |l(θ̂) − l_meas| [m].
    pub fk_residual: f64,
    /// Gauss–Newton iterations used.
    pub fk_iterations: u32,
    /// FK residual above `fk_fault_threshold`: an LVDT is inconsistent with the other three.
    pub lvdt_fault: bool,
    /// At least one leg force was clipped to its limits.
    pub saturated: bool,
    /// The forces are the [`ShoulderController::safe_command`] (no feedback).
    pub safe: bool,
    /// Measured minus previously commanded leg forces [N] (hydraulic force-loop tracking, diagnostic).
    pub force_error: Vec4,
}

/// Configuration of [`ShoulderController`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShoulderControllerConfig {
    /// Scalar position gain kp [N·m/rad] with M₀Kp = kp·I (Eq 42).
    pub kp: f64,
    /// Scalar velocity gain kv [N·m·s/rad] with M₀Kv = kv·I (Eq 42).
    pub kv: f64,
    /// Control law.
    pub mode: ShoulderMode,
    /// Leg preload f0 [N], projected onto the null space of Jᵀ (internal squeeze; τ unchanged).
    pub preload: Vec4,
    /// Lower leg-force limit [N] (negative = tension).
    pub force_min: f64,
    /// Upper leg-force limit [N].
    pub force_max: f64,
    /// FK residual above which `lvdt_fault` is raised [m].
    pub fk_fault_threshold: f64,
    /// Forward-kinematics options.
    pub fk: FkOptions,
    /// Nominal model M₀, N₀ used by the controller (its own, separate from the plant's).
    pub nominal: ShoulderModel,
    /// Internal default setpoint source (see [`ShoulderController::update_from_trajectory`]).
    pub trajectory: ShoulderTrajectory,
}

impl Default for ShoulderControllerConfig {
    /// kp = 40 N·m/rad, kv = 2.5 N·m·s/rad: with the default inertia (M(0) = diag(0.130, 0.130,
    /// 0.036) kg·m²) the nominal closed loop `ë + M₀⁻¹(kv ė + kp e) = 0` has ω_n = 17.5, 17.5,
    /// 33 rad/s and ζ = 0.54, 0.54, 1.03 — below the 1 kHz loop and the 2 ms force lag (≈ 500 rad/s)
    /// by more than a decade. Preload 100 N per leg (≈ 50 N uniform squeeze after projection, keeps the
    /// hydraulic legs in compression), limits [−500, 1500] N, fault threshold 0.5 mm (≈ 25 σ of the
    /// default LVDT noise residual, ≈ ¼ of a 2 mm LVDT offset near home).
    fn default() -> Self {
        Self {
            kp: 40.0,
            kv: 2.5,
            mode: ShoulderMode::ComputedTorque,
            preload: Vec4::repeat(100.0),
            force_min: -500.0,
            force_max: 1500.0,
            fk_fault_threshold: 5e-4,
            fk: FkOptions::default(),
            nominal: ShoulderModel::default(),
            trajectory: ShoulderTrajectory::default(),
        }
    }
}

impl ShoulderControllerConfig {
    /// Validate every field (names the field, value and allowed range on error).
    pub fn validate(&self) -> Result<(), ShoulderModelError> {
        use crate::model::shoulder::check_range as check;
        check("kp", self.kp, 0.0, 1e6)?;
        check("kv", self.kv, 0.0, 1e5)?;
        for i in 0..4 {
            check("preload", self.preload[i], -1e5, 1e5)?;
        }
        check("force_max", self.force_max, -1e6, 1e6)?;
        check("force_min", self.force_min, -1e6, self.force_max)?;
        check("fk_fault_threshold", self.fk_fault_threshold, 0.0, 1.0)?;
        check("fk.step_tolerance", self.fk.step_tolerance, 1e-16, 1e-3)?;
        check("fk.margin", self.fk.margin, 0.0, ANGLE_LIMIT)?;
        check(
            "fk.max_iterations",
            self.fk.max_iterations as f64,
            1.0,
            1000.0,
        )?;
        self.nominal.validate()?;
        self.trajectory.validate()
    }
}

/// The shoulder position controller: a plain `Copy` struct, no allocation, no I/O.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShoulderController {
    cfg: ShoulderControllerConfig,
    /// Last valid orientation estimate (FK warm start, safe-command hold point) [rad].
    estimate: Vec3,
    /// Last commanded forces [N].
    last_forces: Vec4,
}

fn finite3(v: &Vec3) -> bool {
    v.iter().all(|x| x.is_finite())
}
fn finite4(v: &Vec4) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl ShoulderController {
    /// Build a controller after validating `cfg`; the estimate starts at θ = 0.
    pub fn new(cfg: ShoulderControllerConfig) -> Result<Self, ShoulderControlError> {
        cfg.validate().map_err(ShoulderControlError::Config)?;
        let mut c = Self {
            cfg,
            estimate: Vec3::zeros(),
            last_forces: Vec4::zeros(),
        };
        c.reset(Vec3::zeros());
        Ok(c)
    }

    /// The configuration in use.
    pub fn config(&self) -> &ShoulderControllerConfig {
        &self.cfg
    }

    /// Last valid orientation estimate θ̂ [rad].
    pub fn estimate(&self) -> Vec3 {
        self.estimate
    }

    /// Change the scalar gains kp [N·m/rad], kv [N·m·s/rad] (Eq 42); rejected if out of range.
    pub fn set_gains(&mut self, kp: f64, kv: f64) -> Result<(), ShoulderControlError> {
        let mut c = self.cfg;
        c.kp = kp;
        c.kv = kv;
        c.validate().map_err(ShoulderControlError::Config)?;
        self.cfg = c;
        Ok(())
    }

    /// Switch between computed torque and PD.
    pub fn set_mode(&mut self, mode: ShoulderMode) {
        self.cfg.mode = mode;
    }

    /// Reset the estimate (FK warm start) to `initial_angles` [rad] (clamped to ±π/6; non-finite → 0)
    /// and the last command to the safe command there.
    pub fn reset(&mut self, initial_angles: Vec3) {
        self.estimate = if finite3(&initial_angles) {
            initial_angles.map(|x| x.clamp(-ANGLE_LIMIT, ANGLE_LIMIT))
        } else {
            Vec3::zeros()
        };
        let mut out = ShoulderOutput::default();
        self.safe_command(&mut out);
        self.last_forces = out.forces;
    }

    fn clamp_forces(&self, f: &Vec4) -> (Vec4, bool) {
        let mut out = *f;
        let mut sat = false;
        for x in out.iter_mut() {
            let c = if x.is_finite() { *x } else { 0.0 };
            let c = c.clamp(self.cfg.force_min, self.cfg.force_max);
            sat |= c != *x;
            *x = c;
        }
        (out, sat)
    }

    /// The command to send when the state input is stale, the estimate failed or the controller is
    /// disabled: hold the static gravity load at the last valid estimate plus the null-space preload,
    /// `F = (Jᵀ)⁺ G₀(θ̂_last) + (I − (Jᵀ)⁺Jᵀ) f0`, clamped to the limits, no feedback.
    ///
    /// Why: a hydraulic leg commanded to zero force lets the platform fall (with the platform above C,
    /// θ = 0 is an inverted-pendulum equilibrium), and any feedback on a stale estimate is unsafe. The
    /// gravity hold keeps the platform nearly static for the few periods of a dropout; it has no
    /// stiffness, so the gravity gradient makes it drift away over ~√(M/(m g h)) ≈ 0.13 s: prolonged
    /// loss of input must be handled by the hydraulic valve lock / e-stop, not by this command.
    /// The result is always finite and within [force_min, force_max] (forces are `force_min.max(0)`
    /// clipped if J is singular, which cannot happen within ±π/6).
    pub fn safe_command(&self, out: &mut ShoulderOutput) {
        let m = &self.cfg.nominal;
        let j = jacobian(m, &self.estimate);
        let g = gravity_torque(m, &self.estimate);
        let f = match normal_inverse(&j) {
            Ok(ninv) => {
                let tp = transpose_pinv_with(&j, &ninv);
                tp * g + null_space_projector_with(&tp, &j) * self.cfg.preload
            }
            Err(_) => Vec4::zeros(),
        };
        let (f, sat) = self.clamp_forces(&f);
        out.forces = f;
        out.torque = g;
        out.angles = self.estimate;
        out.saturated = sat;
        out.safe = true;
    }

    /// One control period with the internal trajectory sampled at time t [s].
    pub fn update_from_trajectory(
        &mut self,
        t: f64,
        meas: &ShoulderMeasurement,
        out: &mut ShoulderOutput,
    ) -> Result<(), ShoulderControlError> {
        let sp = self.cfg.trajectory.setpoint(t);
        self.update(&sp, meas, out)
    }

    /// One control period: estimate the state from `meas`, compute the control law for `sp`, distribute
    /// and saturate the leg forces into `out`.
    ///
    /// On error (non-finite input, FK failure) `out` holds [`Self::safe_command`] and the estimate is
    /// kept, so the caller can always send `out.forces`.
    pub fn update(
        &mut self,
        sp: &ShoulderSetpoint,
        meas: &ShoulderMeasurement,
        out: &mut ShoulderOutput,
    ) -> Result<(), ShoulderControlError> {
        let res = self.update_inner(sp, meas, out);
        if res.is_err() {
            self.safe_command(out);
            self.last_forces = out.forces;
        }
        res
    }

    fn update_inner(
        &mut self,
        sp: &ShoulderSetpoint,
        meas: &ShoulderMeasurement,
        out: &mut ShoulderOutput,
    ) -> Result<(), ShoulderControlError> {
        let bad = |field| Err(ShoulderControlError::NonFiniteInput { field });
        if !finite4(&meas.lengths) {
            return bad("measurement.lengths");
        }
        if !finite4(&meas.rates) {
            return bad("measurement.rates");
        }
        if !finite4(&meas.forces) {
            return bad("measurement.forces");
        }
        if !finite3(&sp.angles) {
            return bad("setpoint.angles");
        }
        if !finite3(&sp.rates) {
            return bad("setpoint.rates");
        }
        if !finite3(&sp.accelerations) {
            return bad("setpoint.accelerations");
        }
        let m0 = &self.cfg.nominal;
        let fk = forward_kinematics(m0, &meas.lengths, &self.estimate, &self.cfg.fk)
            .map_err(ShoulderControlError::Estimation)?;
        let theta = fk.angles;
        let j = fk.jacobian;
        // θ̂̇ = J⁺ l̇ = (JᵀJ)⁻¹ Jᵀ l̇.
        let rates = fk.normal_inverse * (j.transpose() * meas.rates);
        let e = sp.angles - theta;
        let ed = sp.rates - rates;
        let feedback = e * self.cfg.kp + ed * self.cfg.kv;
        let torque = match self.cfg.mode {
            ShoulderMode::ComputedTorque => {
                // M₀(θ̈d + Kv ė + Kp e) + N₀ with M₀Kp = kp I, M₀Kv = kv I (Eq 20, 42).
                let d = dynamics_terms(m0, &theta, &rates);
                d.m * sp.accelerations + feedback + d.n
            }
            ShoulderMode::Pd => feedback,
        };
        let tp = transpose_pinv_with(&j, &fk.normal_inverse);
        let f = tp * torque + null_space_projector_with(&tp, &j) * self.cfg.preload;
        let (f, sat) = self.clamp_forces(&f);
        *out = ShoulderOutput {
            forces: f,
            torque,
            angles: theta,
            rates,
            error: e,
            error_rate: ed,
            fk_residual: fk.residual,
            fk_iterations: fk.iterations,
            lvdt_fault: fk.residual > self.cfg.fk_fault_threshold,
            saturated: sat,
            safe: false,
            force_error: meas.forces - self.last_forces,
        };
        self.estimate = theta;
        self.last_forces = f;
        Ok(())
    }
}

/// What the shoulder loop did in a period (`ShoulderControllerState.mode`: DISABLED 0, COMPUTED_TORQUE 1, PD 2,
/// SAFE 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShoulderLoopMode {
    /// The safe command because the controller is disabled (or inactive).
    Disabled,
    /// Computed torque (Eq 17-21).
    ComputedTorque,
    /// Linear PD (§VII comparison).
    Pd,
    /// The safe command: state stale, or the estimate failed.
    Safe,
}

/// Where the tracked setpoint came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SetpointSource {
    /// The internal multi-sine trajectory.
    #[default]
    Internal,
    /// An outside setpoint (another node).
    External,
}

/// Everything the shoulder loop reads in one period.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ShoulderLoopInput {
    /// The legs' sensors.
    pub measurement: ShoulderMeasurement,
    /// An outside setpoint and whether it is fresh (age ≤ `setpoint_timeout`); `None` = the internal trajectory.
    /// A stale outside setpoint is held: its angles with zero rates and accelerations.
    pub external: Option<(ShoulderSetpoint, bool)>,
}

/// What the shoulder loop writes in one period.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ShoulderLoopOutput {
    /// The controller's output: leg forces (the command), estimate, errors, FK residual.
    pub control: ShoulderOutput,
    /// The setpoint the law tracked (blended after a (re-)entry into control).
    pub tracked: ShoulderSetpoint,
    /// The setpoint as commanded (the internal trajectory's, or the outside one), before blending.
    pub commanded: ShoulderSetpoint,
    /// Where `commanded` came from.
    pub source: SetpointSource,
}

/// Configuration of [`ShoulderLoop`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShoulderLoopConfig {
    /// The control law.
    pub controller: ShoulderControllerConfig,
    /// Speed of the internal trajectory (1 = its own; accelerations scale with the square).
    pub time_scale: f64,
    /// Blend time from the measured pose into the setpoint on every (re-)entry into control, s (0 = none).
    pub recovery_time: f64,
}

/// The shoulder's whole period (paper 004 §V-VII), pure: setpoint selection (internal trajectory or an outside
/// setpoint, held when stale), a blend from the measured pose on every (re-)entry into control ([`Blend`]: after
/// a watchdog trip the platform may have drifted far from the setpoint, and the law must not see that as a
/// step), then [`ShoulderController::update`]. The internal trajectory's clock only advances while the law runs,
/// so a run that starts in the safe state still starts the trajectory from rest.
#[derive(Debug, Clone, Copy)]
pub struct ShoulderLoop {
    ctl: ShoulderController,
    cfg: ShoulderLoopConfig,
    blend: crate::control::blend::Blend<3>,
    traj_t: f64,
    was_active: bool,
}

impl ShoulderLoop {
    /// Validates the configuration.
    pub fn new(cfg: ShoulderLoopConfig) -> Result<Self, ShoulderControlError> {
        Ok(ShoulderLoop {
            ctl: ShoulderController::new(cfg.controller)?,
            cfg,
            blend: crate::control::blend::Blend::idle(),
            traj_t: 0.0,
            was_active: false,
        })
    }

    /// A new configuration (gains, mode, model) keeping the state estimate (FK warm start), the trajectory time
    /// and the blend; an invalid one is refused and nothing changes.
    pub fn reconfigure(&mut self, cfg: ShoulderLoopConfig) -> Result<(), ShoulderControlError> {
        let mut c = ShoulderController::new(cfg.controller)?;
        c.reset(self.ctl.estimate());
        self.ctl = c;
        self.cfg = cfg;
        Ok(())
    }

    /// The controller.
    pub fn controller(&self) -> &ShoulderController {
        &self.ctl
    }

    /// The commanded setpoint of this period: the outside one (held still when stale) or the internal
    /// trajectory at its clock.
    fn commanded(&self, input: Option<&ShoulderLoopInput>) -> (ShoulderSetpoint, SetpointSource) {
        match input.and_then(|i| i.external) {
            Some((e, true)) => (e, SetpointSource::External),
            Some((e, false)) => (
                ShoulderSetpoint {
                    angles: e.angles,
                    ..ShoulderSetpoint::default()
                },
                SetpointSource::External,
            ),
            None => {
                let k = self.cfg.time_scale;
                let s = self.ctl.config().trajectory.setpoint(self.traj_t * k);
                (
                    ShoulderSetpoint {
                        angles: s.angles,
                        rates: s.rates * k,
                        accelerations: s.accelerations * (k * k),
                    },
                    SetpointSource::Internal,
                )
            }
        }
    }
}

impl crate::control::Controller for ShoulderLoop {
    type Input = ShoulderLoopInput;
    type Output = ShoulderLoopOutput;
    type Mode = ShoulderLoopMode;

    fn update(
        &mut self,
        _t: f64,
        dt: f64,
        input: &ShoulderLoopInput,
        out: &mut ShoulderLoopOutput,
    ) -> ShoulderLoopMode {
        let (sp, source) = self.commanded(Some(input));
        let meas = &input.measurement;
        if !self.was_active {
            // (re-)entering active control: start the setpoint at the pose the platform has now
            let c = self.ctl.config();
            let from = forward_kinematics(&c.nominal, &meas.lengths, &self.ctl.estimate(), &c.fk)
                .map(|fk| fk.angles)
                .unwrap_or_else(|_| self.ctl.estimate());
            self.ctl.reset(from);
            self.blend.start(from, self.cfg.recovery_time);
        }
        let (a, r, acc) = self
            .blend
            .apply((sp.angles, sp.rates, sp.accelerations), dt);
        let tracked = ShoulderSetpoint {
            angles: a,
            rates: r,
            accelerations: acc,
        };
        out.commanded = sp;
        out.source = source;
        out.tracked = tracked;
        let mode = match self.ctl.update(&tracked, meas, &mut out.control) {
            Ok(()) => {
                if source == SetpointSource::Internal {
                    self.traj_t += dt;
                }
                match self.ctl.config().mode {
                    ShoulderMode::Pd => ShoulderLoopMode::Pd,
                    ShoulderMode::ComputedTorque => ShoulderLoopMode::ComputedTorque,
                }
            }
            Err(_) => ShoulderLoopMode::Safe, // `out.control` already holds the safe command
        };
        self.was_active = mode != ShoulderLoopMode::Safe;
        mode
    }

    fn safe(
        &mut self,
        input: Option<&ShoulderLoopInput>,
        out: &mut ShoulderLoopOutput,
        reason: crate::control::SafeReason,
    ) -> ShoulderLoopMode {
        self.was_active = false;
        let (sp, source) = self.commanded(input);
        out.commanded = sp;
        out.tracked = sp;
        out.source = source;
        self.ctl.safe_command(&mut out.control);
        if reason == crate::control::SafeReason::Disabled {
            ShoulderLoopMode::Disabled
        } else {
            ShoulderLoopMode::Safe
        }
    }

    fn command(out: &mut ShoulderLoopOutput) -> &mut [f64] {
        out.control.forces.as_mut_slice()
    }

    fn limits(&self) -> (f64, f64) {
        (self.ctl.config().force_min, self.ctl.config().force_max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::shoulder::{inverse_dynamics, leg_lengths, lengths_and_jacobian};

    fn meas_at(m: &ShoulderModel, th: &Vec3, rates: &Vec3) -> ShoulderMeasurement {
        let (l, j) = lengths_and_jacobian(m, th);
        ShoulderMeasurement {
            lengths: l,
            rates: j * rates,
            forces: Vec4::zeros(),
        }
    }

    #[test]
    fn trajectory_derivatives_are_exact() {
        let tr = ShoulderTrajectory::default();
        tr.validate().unwrap();
        let h = 1e-5;
        for k in 0..200 {
            let t = 0.013 + 0.05 * k as f64;
            let sp = tr.setpoint(t);
            let fd_rate = (tr.setpoint(t + h).angles - tr.setpoint(t - h).angles) / (2.0 * h);
            let fd_acc = (tr.setpoint(t + h).rates - tr.setpoint(t - h).rates) / (2.0 * h);
            assert!((fd_rate - sp.rates).norm() < 1e-7, "t {t}");
            assert!((fd_acc - sp.accelerations).norm() < 1e-6, "t {t}");
            assert!(sp.angles.amax() <= ANGLE_LIMIT);
        }
        let s0 = tr.setpoint(0.0);
        assert_eq!(
            s0.angles.norm() + s0.rates.norm() + s0.accelerations.norm(),
            0.0
        );
    }

    #[test]
    fn ct_with_exact_state_and_model_produces_inverse_dynamics_torque() {
        // With zero tracking error, computed torque must ask exactly for M θ̈d + C θ̇ θ̇ + G, and the
        // distributed forces must reproduce it through Jᵀ f (no saturation).
        let cfg = ShoulderControllerConfig::default();
        let m = cfg.nominal;
        let mut c = ShoulderController::new(cfg).unwrap();
        let tr = ShoulderTrajectory::default();
        for k in 0..50 {
            let t = 0.1 * k as f64;
            let sp = tr.setpoint(t);
            let meas = meas_at(&m, &sp.angles, &sp.rates);
            let mut out = ShoulderOutput::default();
            c.update(&sp, &meas, &mut out).unwrap();
            let tau = inverse_dynamics(&m, &sp.angles, &sp.rates, &sp.accelerations);
            assert!((out.torque - tau).norm() < 1e-8 * (1.0 + tau.norm()));
            let j = crate::model::shoulder::jacobian(&m, &sp.angles);
            assert!(!out.saturated);
            assert!((j.transpose() * out.forces - tau).norm() < 1e-8 * (1.0 + tau.norm()));
            assert!(out.error.norm() < 1e-10 && out.error_rate.norm() < 1e-8);
            assert!(!out.lvdt_fault);
        }
    }

    #[test]
    fn pd_mode_is_linear_torque_pd_without_gravity() {
        let cfg = ShoulderControllerConfig::default();
        let m = cfg.nominal;
        let mut c = ShoulderController::new(cfg).unwrap();
        c.set_mode(ShoulderMode::Pd);
        let th = Vec3::new(0.2, -0.1, 0.3);
        let sp = ShoulderSetpoint {
            angles: th + Vec3::new(0.01, 0.02, -0.03),
            rates: Vec3::new(0.1, 0.0, -0.1),
            accelerations: Vec3::new(5.0, 5.0, 5.0),
        };
        c.reset(th);
        let mut out = ShoulderOutput::default();
        c.update(&sp, &meas_at(&m, &th, &Vec3::zeros()), &mut out)
            .unwrap();
        let expected = Vec3::new(0.01, 0.02, -0.03) * cfg.kp + Vec3::new(0.1, 0.0, -0.1) * cfg.kv;
        assert!((out.torque - expected).norm() < 1e-9);
    }

    #[test]
    fn lvdt_fault_flag_and_error_paths() {
        let cfg = ShoulderControllerConfig::default();
        let m = cfg.nominal;
        let mut c = ShoulderController::new(cfg).unwrap();
        let th = Vec3::new(0.05, 0.05, -0.05);
        let mut meas = meas_at(&m, &th, &Vec3::zeros());
        meas.lengths[2] += 3e-3;
        let mut out = ShoulderOutput::default();
        c.update(&ShoulderSetpoint::default(), &meas, &mut out)
            .unwrap();
        assert!(out.lvdt_fault, "residual {}", out.fk_residual);
        meas.lengths[1] = f64::NAN;
        let err = c
            .update(&ShoulderSetpoint::default(), &meas, &mut out)
            .unwrap_err();
        assert_eq!(
            err,
            ShoulderControlError::NonFiniteInput {
                field: "measurement.lengths"
            }
        );
        assert!(out.safe && out.forces.iter().all(|f| f.is_finite()));
        // Out of workspace → estimation error, safe output.
        let meas = meas_at(&m, &Vec3::new(0.0, 0.9, 0.0), &Vec3::zeros());
        assert!(matches!(
            c.update(&ShoulderSetpoint::default(), &meas, &mut out),
            Err(ShoulderControlError::Estimation(_))
        ));
        assert!(out.safe);
    }

    #[test]
    fn safe_command_holds_gravity_within_limits() {
        let cfg = ShoulderControllerConfig::default();
        let m = cfg.nominal;
        let mut c = ShoulderController::new(cfg).unwrap();
        let th = Vec3::new(0.3, -0.4, 0.2);
        c.reset(th);
        let mut out = ShoulderOutput::default();
        c.safe_command(&mut out);
        let j = crate::model::shoulder::jacobian(&m, &th);
        let g = gravity_torque(&m, &th);
        assert!((j.transpose() * out.forces - g).norm() < 1e-9);
        assert!(out
            .forces
            .iter()
            .all(|f| f.is_finite() && *f >= cfg.force_min && *f <= cfg.force_max));
        // Tight limits: still finite and inside.
        let tight = ShoulderControllerConfig {
            force_min: 0.0,
            force_max: 10.0,
            ..cfg
        };
        let mut c = ShoulderController::new(tight).unwrap();
        c.reset(Vec3::repeat(f64::NAN));
        c.safe_command(&mut out);
        assert!(out.forces.iter().all(|f| (0.0..=10.0).contains(f)));
        let _ = leg_lengths(&m, &th);
    }

    #[test]
    fn config_validation_names_field() {
        let cfg = ShoulderControllerConfig {
            force_min: 10.0,
            force_max: 0.0,
            ..Default::default()
        };
        let e = ShoulderController::new(cfg).unwrap_err().to_string();
        assert!(e.contains("force_min"), "{e}");
        let cfg = ShoulderControllerConfig {
            kp: f64::NAN,
            ..Default::default()
        };
        assert!(ShoulderController::new(cfg)
            .unwrap_err()
            .to_string()
            .contains("kp"));
    }
}
