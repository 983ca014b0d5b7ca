//! Tension-coupled boundary torque damper for a planar continuum backbone (paper 003, §IV, Eq 12-15).
//!
//! Control law (Eq 12): `τm = −kp θ̃(L) − kd θ̇(L) − kc F`, `θ̃(L) = θ(L) − θd`, with the tip angle from the
//! motor encoder `θ(L) = b θm / (r a)` (Eq 10), its rate likewise, and `F` the differential cable tension
//! from the load cell. Closing the motor equation (Eq 11) with it gives the boundary torque of Eq 13,
//! `a F = −Jeff θ̈(L) − Kd θ̇(L) − Kp θ̃(L)`, with the effective gains (Eq 14)
//! `Kp = a kp / (kc + b/r)`, `Kd = (B r a²/b + a kd) / (kc + b/r)`, `Jeff = J r a²/b / (kc + b/r)`.
//! Equivalently, with `g = r a / b`: `Kp = g kp / (1 + kc r/b)`, `Kd = (g² B + g kd) / (1 + kc r/b)`,
//! `Jeff = g² J / (1 + kc r/b)`: the coupling divides the apparent motor inertia and the stiffness by
//! `1 + kc r/b` (it makes the geared motor back-drivable).
//!
//! Lyapunov functional (Eq 16), re-derived with the motor: the plant's power balance is
//! `d/dt(E_rod + ½ J g² θ̇²) = g τm θ̇ − B g² θ̇²`, and the cable delivers `a F θ̇ = dE_rod/dt` to the rod. Inserting
//! Eq 12 and dividing by `1 + kc r/b` gives `d/dt(E_rod + ½ Jeff θ̇² + ½ Kp θ̃²) = −Kd θ̇²` exactly (Eq 17),
//! with the motor friction inside `Kd`: the paper's expression needs no extra term (continuous time, constant
//! θd, no structural damping). With a sampled controller it holds only up to the sampling error.
//!
//! Units: SI throughout — τm [N·m] at the motor shaft, θ [rad], F [N]; `kp` [N·m/rad], `kd` [N·m·s/rad]
//! (per rad and rad/s of *tip* angle), `kc` [N·m/N = m]. Plain struct, fixed size, no allocation, no I/O.

use crate::model::range::{check_range, RangeError};
use crate::model::rod::DriveParams;

/// Controller gains of Eq 12 (SI, see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DamperGains {
    /// kp [N·m/rad]: motor torque per rad of tip-angle error.
    pub kp: f64,
    /// kd [N·m·s/rad]: motor torque per rad/s of tip rate.
    pub kd: f64,
    /// kc [m]: motor torque per newton of cable tension.
    pub kc: f64,
}

impl Default for DamperGains {
    /// kp = 0.15 N·m/rad (Kp L/EI ≈ 20 with the default drive and kc = 0), kd = 0, kc = 0.
    fn default() -> Self {
        Self {
            kp: 0.15,
            kd: 0.0,
            kc: 0.0,
        }
    }
}

/// Effective boundary gains of Eq 14 beside the controller gains they come from.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct EffectiveGains {
    /// kp [N·m/rad].
    pub kp: f64,
    /// kd [N·m·s/rad].
    pub kd: f64,
    /// kc [m].
    pub kc: f64,
    /// Kp = a kp / (kc + b/r) [N·m/rad] at the tip.
    pub kp_eff: f64,
    /// Kd = (B r a²/b + a kd) / (kc + b/r) [N·m·s/rad] at the tip.
    pub kd_eff: f64,
    /// Jeff = J r a²/b / (kc + b/r) [kg·m²] at the tip.
    pub jeff: f64,
}

impl EffectiveGains {
    /// Eq 14 for `gains` and `drive`.
    pub fn new(gains: &DamperGains, drive: &DriveParams) -> Self {
        let (a, b, r) = (drive.cable_offset, drive.pulley_radius, drive.gear_ratio);
        let den = gains.kc + b / r;
        Self {
            kp: gains.kp,
            kd: gains.kd,
            kc: gains.kc,
            kp_eff: a * gains.kp / den,
            kd_eff: (drive.friction * r * a * a / b + a * gains.kd) / den,
            jeff: drive.inertia * r * a * a / b / den,
        }
    }
    /// Steady-state tip-angle error of Eq 26, `θ̃(L) = −θd / (1 + Kp L/EI)` [rad].
    pub fn steady_state_error(&self, theta_d: f64, length: f64, ei: f64) -> f64 {
        -theta_d / (1.0 + self.kp_eff * length / ei)
    }
}

/// Controller configuration.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DamperConfig {
    /// Gains of Eq 12.
    pub gains: DamperGains,
    /// Drive geometry used to convert the encoder to the tip angle and to report Eq 14.
    pub drive: DriveParams,
    /// Motor torque limit: τm is saturated to ±`torque_limit` [N·m].
    pub torque_limit: f64,
    /// Cut-off of a first-order low-pass on the load-cell tension before the kc term [Hz]; 0 = off.
    /// With a sampled controller the coupling term is a *delayed positive* feedback of the rod's tip moment
    /// (gain kc r/b), which destabilises high bending modes once kc r/b ≳ 1 at 1 kHz; the filter keeps the
    /// coupling in the band of the modes it is meant to damp. Unity DC gain: Eq 26 is unaffected.
    pub tension_filter_hz: f64,
    /// Controller period used by the filter [s].
    pub period: f64,
}

impl Default for DamperConfig {
    /// Default gains and drive, ±0.1 N·m (≈ 8× the torque needed to hold 90°).
    fn default() -> Self {
        Self {
            gains: DamperGains::default(),
            drive: DriveParams::default(),
            torque_limit: 0.1,
            tension_filter_hz: 0.0,
            period: 1e-3,
        }
    }
}

impl DamperConfig {
    /// Validate (names the field, value and range on error): kp ∈ [0, 1e3], kd ∈ [0, 1e2], kc ∈ [0, 1e2],
    /// torque limit ∈ (0, 1e3].
    pub fn validate(&self) -> Result<(), RangeError> {
        self.drive.validate()?;
        check_range("gains.kp", self.gains.kp, 0.0, 1e3)?;
        check_range("gains.kd", self.gains.kd, 0.0, 1e2)?;
        check_range("gains.kc", self.gains.kc, 0.0, 1e2)?;
        check_range("torque_limit", self.torque_limit, 1e-9, 1e3)?;
        check_range("tension_filter_hz", self.tension_filter_hz, 0.0, 1e5)?;
        check_range("period", self.period, 1e-6, 1.0)?;
        Ok(())
    }
}

/// One sample of the sensors plus the setpoint.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct DamperInput {
    /// Motor encoder angle θm [rad].
    pub motor_angle: f64,
    /// Motor rate θ̇m [rad/s].
    pub motor_rate: f64,
    /// Differential cable tension F [N] (load cell).
    pub tension: f64,
    /// Tip-angle setpoint θd [rad].
    pub theta_d: f64,
}

/// Controller output, written in place.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct DamperOutput {
    /// Motor torque command τm [N·m], saturated.
    pub motor_torque: f64,
    /// Tension used in the kc term (after the optional low-pass) [N].
    pub tension_used: f64,
    /// Unsaturated Eq 12 value [N·m].
    pub torque_unsaturated: f64,
    /// Tip angle θ(L) = b θm/(r a) [rad].
    pub tip_angle: f64,
    /// Tip rate θ̇(L) [rad/s].
    pub tip_rate: f64,
    /// Error θ̃(L) = θ(L) − θd [rad].
    pub error: f64,
    /// True if the torque was clipped this update.
    pub saturated: bool,
    /// Estimate of the lumped part of V (Eq 16), ½Kp θ̃² + ½Jeff θ̇² [J] (the rod's energy is not observable).
    pub lumped_energy: f64,
}

/// Errors of the damper controller.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DamperError {
    /// Bad configuration (field, value, range).
    #[error("invalid damper config: {0}")]
    Range(#[from] RangeError),
    /// An input is NaN/inf; the output holds the safe command.
    #[error("{field} is not finite")]
    NonFiniteInput {
        /// Input name, e.g. `input.tension`.
        field: &'static str,
    },
}

/// The boundary damper (Eq 12) as a plain struct.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DamperController {
    cfg: DamperConfig,
    eff: EffectiveGains,
    filt_alpha: f64,
    tension_filtered: f64,
    primed: bool,
}

impl DamperController {
    /// Validate the configuration and precompute Eq 14.
    pub fn new(cfg: DamperConfig) -> Result<Self, DamperError> {
        cfg.validate()?;
        let filt_alpha = if cfg.tension_filter_hz > 0.0 {
            1.0 - (-2.0 * std::f64::consts::PI * cfg.tension_filter_hz * cfg.period).exp()
        } else {
            1.0
        };
        Ok(Self {
            eff: EffectiveGains::new(&cfg.gains, &cfg.drive),
            cfg,
            filt_alpha,
            tension_filtered: 0.0,
            primed: false,
        })
    }
    /// The configuration.
    pub fn config(&self) -> &DamperConfig {
        &self.cfg
    }
    /// Effective boundary gains (Eq 14).
    pub fn effective_gains(&self) -> EffectiveGains {
        self.eff
    }
    /// Change the gains at run time (validated; on error nothing changes).
    pub fn set_gains(&mut self, gains: DamperGains) -> Result<(), DamperError> {
        let cfg = DamperConfig { gains, ..self.cfg };
        let (f, p) = (self.tension_filtered, self.primed);
        *self = Self::new(cfg)?;
        self.tension_filtered = f;
        self.primed = p;
        Ok(())
    }
    /// The safe command: zero motor torque. The rod is then held only by the geared motor's own inertia and
    /// friction and relaxes passively towards straight (its zero-energy state); no energy is injected, unlike
    /// a "hold" PD on stale data, which could pump energy in with a wrong tension.
    pub fn safe_command(&self) -> f64 {
        0.0
    }
    /// One update (Eq 12). Non-finite input → `Err`, and `out.motor_torque` = safe command.
    pub fn update(&mut self, inp: &DamperInput, out: &mut DamperOutput) -> Result<(), DamperError> {
        let field = if !inp.motor_angle.is_finite() {
            Some("input.motor_angle")
        } else if !inp.motor_rate.is_finite() {
            Some("input.motor_rate")
        } else if !inp.tension.is_finite() {
            Some("input.tension")
        } else if !inp.theta_d.is_finite() {
            Some("input.theta_d")
        } else {
            None
        };
        if let Some(field) = field {
            out.motor_torque = self.safe_command();
            out.torque_unsaturated = self.safe_command();
            out.saturated = false;
            return Err(DamperError::NonFiniteInput { field });
        }
        let g = self.cfg.drive.ratio();
        let th = inp.motor_angle / g;
        let w = inp.motor_rate / g;
        let e = th - inp.theta_d;
        let k = &self.cfg.gains;
        if self.primed {
            self.tension_filtered += self.filt_alpha * (inp.tension - self.tension_filtered);
        } else {
            self.tension_filtered = inp.tension;
            self.primed = true;
        }
        let tau = -k.kp * e - k.kd * w - k.kc * self.tension_filtered;
        let lim = self.cfg.torque_limit;
        out.torque_unsaturated = tau;
        out.motor_torque = tau.clamp(-lim, lim);
        out.saturated = tau.abs() > lim;
        out.tip_angle = th;
        out.tension_used = self.tension_filtered;
        out.tip_rate = w;
        out.error = e;
        out.lumped_energy = 0.5 * self.eff.kp_eff * e * e + 0.5 * self.eff.jeff * w * w;
        Ok(())
    }
}

/// What the damper loop did in a period (`RodControllerState.mode`: DISABLED 0, ACTIVE 1, SAFE 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DamperLoopMode {
    /// Zero torque: disabled (or inactive).
    Disabled,
    /// Eq 12 running.
    Active,
    /// Zero torque: state stale or invalid.
    Safe,
}

/// The sensors of one period and an outside setpoint, if one was received.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DamperLoopInput {
    /// Motor encoder angle θm [rad].
    pub motor_angle: f64,
    /// Motor rate θ̇m [rad/s].
    pub motor_rate: f64,
    /// Differential cable tension F [N] (load cell).
    pub tension: f64,
    /// A tip-angle setpoint θd [rad] from another node (the internal staircase otherwise).
    pub external: Option<f64>,
}

/// What the damper loop writes in one period.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DamperLoopOutput {
    /// Eq 12 output (the motor torque is the command).
    pub control: DamperOutput,
    /// The setpoint θd of this period [rad].
    pub theta_d: f64,
    /// The setpoint came from another node.
    pub external: bool,
    /// Eq 26: the tip angle the loop settles at for this θd, θd + θ̃ss [rad].
    pub predicted_tip_angle: f64,
}

/// Configuration of [`DamperLoop`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DamperLoopConfig {
    /// The controller.
    pub damper: DamperConfig,
    /// The internal staircase θd [rad], each step held `step_hold` s, then the last one held.
    pub steps: [f64; 6],
    /// Hold time of each step, s.
    pub step_hold: f64,
    /// Rod length L [m] and bending stiffness EI [N·m²] for the Eq 26 prediction.
    pub length: f64,
    /// See `length`.
    pub ei: f64,
}

/// The damper's whole period, pure: the setpoint (outside, or the paper's §IX staircase on a clock that only
/// runs while the law runs), Eq 12, the Eq 26 prediction. Safe command: zero torque.
#[derive(Debug, Clone, Copy)]
pub struct DamperLoop {
    ctl: DamperController,
    cfg: DamperLoopConfig,
    seq_t: f64,
}

impl DamperLoop {
    /// Validates the configuration.
    pub fn new(cfg: DamperLoopConfig) -> Result<Self, DamperError> {
        Ok(DamperLoop {
            ctl: DamperController::new(cfg.damper)?,
            cfg,
            seq_t: 0.0,
        })
    }
    /// New gains and staircase timing (validated; on error nothing changes).
    pub fn reconfigure(&mut self, cfg: DamperLoopConfig) -> Result<(), DamperError> {
        self.ctl.set_gains(cfg.damper.gains)?;
        self.cfg = cfg;
        Ok(())
    }
    /// The controller.
    pub fn controller(&self) -> &DamperController {
        &self.ctl
    }
    fn theta_d(&self, input: Option<&DamperLoopInput>) -> (f64, bool) {
        match input.and_then(|i| i.external) {
            Some(t) => (t, true),
            None => {
                let s = &self.cfg.steps;
                let k = ((self.seq_t / self.cfg.step_hold) as usize).min(s.len() - 1);
                (s[k], false)
            }
        }
    }
    fn report(&self, out: &mut DamperLoopOutput, theta_d: f64, external: bool) {
        out.theta_d = theta_d;
        out.external = external;
        out.predicted_tip_angle = theta_d
            + self
                .ctl
                .effective_gains()
                .steady_state_error(theta_d, self.cfg.length, self.cfg.ei);
    }
}

impl crate::control::Controller for DamperLoop {
    type Input = DamperLoopInput;
    type Output = DamperLoopOutput;
    type Mode = DamperLoopMode;

    fn update(
        &mut self,
        _t: f64,
        dt: f64,
        input: &DamperLoopInput,
        out: &mut DamperLoopOutput,
    ) -> DamperLoopMode {
        let (theta_d, external) = self.theta_d(Some(input));
        self.report(out, theta_d, external);
        let inp = DamperInput {
            motor_angle: input.motor_angle,
            motor_rate: input.motor_rate,
            tension: input.tension,
            theta_d,
        };
        match self.ctl.update(&inp, &mut out.control) {
            Ok(()) => {
                self.seq_t += dt;
                DamperLoopMode::Active
            }
            Err(_) => DamperLoopMode::Safe,
        }
    }

    fn safe(
        &mut self,
        input: Option<&DamperLoopInput>,
        out: &mut DamperLoopOutput,
        reason: crate::control::SafeReason,
    ) -> DamperLoopMode {
        let (theta_d, external) = self.theta_d(input);
        self.report(out, theta_d, external);
        out.control.motor_torque = self.ctl.safe_command();
        if reason == crate::control::SafeReason::Disabled {
            DamperLoopMode::Disabled
        } else {
            DamperLoopMode::Safe
        }
    }

    fn command(out: &mut DamperLoopOutput) -> &mut [f64] {
        std::slice::from_mut(&mut out.control.motor_torque)
    }

    fn limits(&self) -> (f64, f64) {
        let l = self.ctl.config().torque_limit;
        (-l, l)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq14_two_forms_agree() {
        let d = DriveParams::default();
        let gains = DamperGains {
            kp: 0.3,
            kd: 0.01,
            kc: 0.002,
        };
        let e = EffectiveGains::new(&gains, &d);
        let g = d.ratio();
        let s = 1.0 + gains.kc * d.gear_ratio / d.pulley_radius;
        assert!((e.kp_eff - g * gains.kp / s).abs() < 1e-12 * e.kp_eff);
        assert!((e.kd_eff - (g * g * d.friction + g * gains.kd) / s).abs() < 1e-12 * e.kd_eff);
        assert!((e.jeff - g * g * d.inertia / s).abs() < 1e-12 * e.jeff);
    }

    #[test]
    fn law_saturation_and_nonfinite() {
        let mut c = DamperController::new(DamperConfig::default()).unwrap();
        let g = c.config().drive.ratio();
        let mut out = DamperOutput::default();
        c.update(
            &DamperInput {
                motor_angle: 0.1 * g,
                motor_rate: 0.0,
                tension: 0.0,
                theta_d: 0.2,
            },
            &mut out,
        )
        .unwrap();
        assert!((out.motor_torque - 0.15 * 0.1).abs() < 1e-12);
        c.update(
            &DamperInput {
                theta_d: 100.0,
                ..Default::default()
            },
            &mut out,
        )
        .unwrap();
        assert!(out.saturated && out.motor_torque == 0.1);
        let err = c
            .update(
                &DamperInput {
                    tension: f64::NAN,
                    ..Default::default()
                },
                &mut out,
            )
            .unwrap_err();
        assert!(err.to_string().contains("input.tension"));
        assert_eq!(out.motor_torque, 0.0);
    }

    #[test]
    fn bad_gain_names_field() {
        let cfg = DamperConfig {
            gains: DamperGains {
                kp: -1.0,
                ..Default::default()
            },
            ..Default::default()
        };
        let e = DamperController::new(cfg).unwrap_err().to_string();
        assert!(e.contains("gains.kp") && e.contains("-1"), "{e}");
    }
}
