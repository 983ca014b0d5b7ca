//! Fake-hardware plants (shoulder, rod, planar truss snake, spatial Stewart chain), same rules as `control/`:
//! pure, deterministic given a seed.
//!
//! Every plant implements [`Plant`]: advance one period with the command held (zero-order hold), then read
//! the sensors. The node runner gives it the period, the command (or the zero command when the command is stale)
//! and publishes what it measured.

pub mod rod;
pub mod shoulder;
pub mod snake;
pub mod spatial;

/// A simulated plant (DESIGN.md: `update(t, dt, &input, &mut output)`).
pub trait Plant {
    /// The actuator command it applies (held over a period).
    type Command: ?Sized;
    /// What its sensors report.
    type Measurement;
    /// Advances from `t` [s] by `dt` [s] with `cmd` held (`dt = 0`: nothing moves), then measures into `out`.
    /// `cmd = None` is the command of an actuator left without one (stale or none): valves centred, zero
    /// torque, passive legs. A step that fails leaves the last good (finite) state, measures it, and returns the
    /// error.
    fn update(
        &mut self,
        t: f64,
        dt: f64,
        cmd: Option<&Self::Command>,
        out: &mut Self::Measurement,
    ) -> Result<(), PlantError>;
}

/// A plant step that could not be taken (the state was kept).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("plant step failed: {0}")]
pub struct PlantError(pub String);

/// What the rod's drive reports (the motor encoder, its torque and the load cell), as [`Plant`] writes it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RodReadout {
    /// Motor angle θm = g θ(L) [rad] (encoder).
    pub motor_angle: f64,
    /// Motor rate θ̇m [rad/s].
    pub motor_rate: f64,
    /// Motor torque τm acting over the last step [N·m].
    pub motor_torque: f64,
    /// Differential cable tension F [N] (load cell).
    pub tension: f64,
}

impl Plant for rod::RodSim {
    type Command = f64;
    type Measurement = RodReadout;
    /// `dt` is split into steps of the configured length (it must be a whole number of them).
    fn update(
        &mut self,
        _t: f64,
        dt: f64,
        cmd: Option<&f64>,
        out: &mut RodReadout,
    ) -> Result<(), PlantError> {
        let mut r = Ok(());
        if dt > 0.0 {
            let n = (dt / self.config().step).round().max(1.0) as usize;
            r = self
                .set_motor_torque(cmd.copied().unwrap_or(0.0))
                .and_then(|()| self.advance(n))
                .map_err(|e| PlantError(e.to_string()));
        }
        let g = self.config().drive.ratio();
        let tip = self.tip();
        *out = RodReadout {
            motor_angle: g * tip.angle,
            motor_rate: g * tip.rate,
            motor_torque: tip.motor_torque,
            tension: tip.tension,
        };
        r
    }
}

impl Plant for spatial::SpatialPlant {
    type Command = [f64];
    type Measurement = spatial::SpatialReadout;
    /// `dt` is split into ceil(dt / step) RK4 substeps; `cmd` holds 6n leg forces (N, compression > 0).
    fn update(
        &mut self,
        _t: f64,
        dt: f64,
        cmd: Option<&[f64]>,
        out: &mut spatial::SpatialReadout,
    ) -> Result<(), PlantError> {
        self.update_readout(dt, cmd, out)
            .map_err(|e| PlantError(e.to_string()))
    }
}

/// What a fake-hardware plant did in a period (its `/diagnostics` mode).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantMode {
    /// Integrating and publishing its sensors.
    Running,
    /// Integrating, publishing nothing (`simulate_disconnect`).
    Disconnected,
    /// Held by its brake until the first command (the snake), publishing its sensors.
    Braked,
    /// The last step failed: the last good state is kept and published.
    StepFailed,
}
