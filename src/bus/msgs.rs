//! Wire types: serde structs that mirror ROS 2 `.msg` definitions field for field, in the same order
//! (ros2-client ships no message types). Standard types link to their upstream definition; our own types
//! mirror `msg/msg/*.msg` of the `continuum_msgs` package. `tests/msg_drift.rs` fails when a struct and
//! its `.msg` disagree (names, order, types, fixed array sizes).
//!
//! Wire types are kept apart from compute types: conversions live next to the nodes that use them.

use serde::{Deserialize, Serialize};

/// A ROS 2 message type: package and type name, as in `package/msg/Type`.
pub trait RosMessage: Serialize + for<'de> Deserialize<'de> + Send + Sync + 'static {
    /// Interface package, e.g. `sensor_msgs`.
    const PACKAGE: &'static str;
    /// Type name, e.g. `JointState`.
    const NAME: &'static str;
    /// REP 2011 type hash, `RIHS01_<hex>`, generated at build time from the type's `.msg` file
    /// ([`crate::bus::typehash`]); announced by every endpoint of this type.
    const TYPE_HASH: &'static str;
}

/// A message with a header stamp (`None` for types without a header): what sim time reads a step from.
pub trait HasStamp {
    /// The header stamp, if the type has one.
    fn stamp(&self) -> Option<&Time>;
}

macro_rules! has_header {
    ($($t:ty),*) => { $(impl HasStamp for $t { fn stamp(&self) -> Option<&Time> { Some(&self.header.stamp) } })* };
}
macro_rules! no_header {
    ($($t:ty),*) => { $(impl HasStamp for $t { fn stamp(&self) -> Option<&Time> { None } })* };
}

macro_rules! ros_message {
    ($t:ty, $pkg:literal, $name:literal) => {
        impl RosMessage for $t {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
            const TYPE_HASH: &'static str =
                crate::bus::typehash::hash_of(concat!($pkg, "/msg/", $name));
        }
    };
}

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the epoch of the clock (system clock here).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds, 0..1e9.
    pub nanosec: u32,
}

impl Time {
    /// The current system time (`CLOCK_REALTIME`), as ROS 2 nodes stamp headers by default.
    pub fn now() -> Time {
        let d = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        Time {
            sec: d.as_secs() as i32,
            nanosec: d.subsec_nanos(),
        }
    }
    /// Seconds as a float.
    pub fn as_secs_f64(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
    /// From whole nanoseconds (sim time: exact, no rounding).
    pub fn from_nanos(ns: u64) -> Time {
        Time {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
    /// Whole nanoseconds, `None` for a negative or malformed (`nanosec` ≥ 1e9) stamp.
    pub fn as_nanos(&self) -> Option<u64> {
        if self.sec < 0 || self.nanosec >= 1_000_000_000 {
            return None;
        }
        Some(self.sec as u64 * 1_000_000_000 + self.nanosec as u64)
    }
    /// From seconds (non-negative).
    pub fn from_secs_f64(s: f64) -> Time {
        let sec = s.floor();
        Time {
            sec: sec as i32,
            nanosec: (((s - sec) * 1e9) as u32).min(999_999_999),
        }
    }
}

/// `rosgraph_msgs/msg/Clock`: the simulation time, published on `/clock` by the lock-step fake hardware
/// (<https://github.com/ros2/rcl_interfaces/blob/rolling/rosgraph_msgs/msg/Clock.msg>).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Clock {
    /// The current simulation time.
    pub clock: Time,
}
ros_message!(Clock, "rosgraph_msgs", "Clock");

/// `std_msgs/msg/Header`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Header {
    /// Time stamp (system clock).
    pub stamp: Time,
    /// Frame of the data.
    pub frame_id: String,
}

impl Header {
    /// A header stamped now.
    pub fn now(frame_id: &str) -> Header {
        Header {
            stamp: Time::now(),
            frame_id: frame_id.to_string(),
        }
    }
}

/// `sensor_msgs/msg/JointState`: actuator states and commands (named, stamped).
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct JointState {
    /// Stamp and frame.
    pub header: Header,
    /// Actuator names.
    pub name: Vec<String>,
    /// Positions (m for prismatic legs, rad for joints).
    pub position: Vec<f64>,
    /// Velocities (m/s or rad/s).
    pub velocity: Vec<f64>,
    /// Efforts (N or N·m).
    pub effort: Vec<f64>,
}
ros_message!(JointState, "sensor_msgs", "JointState");

/// Deserializes a [`JointState`] whose name and value lists hold at most `max` entries: a longer list fails as soon
/// as its `max + 1`-th entry is read, so an oversized message (say 100 000 names) is refused after reading a few
/// dozen strings, before it costs anything more (the receiving node expects exactly `max` joints anyway).
#[derive(Debug, Clone, Copy)]
pub struct JointStateSeed {
    /// Longest list accepted.
    pub max: usize,
}

struct Bounded<T>(usize, std::marker::PhantomData<T>);

impl<'de, T: Deserialize<'de>> serde::de::DeserializeSeed<'de> for Bounded<T> {
    type Value = Vec<T>;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<Vec<T>, D::Error> {
        struct V<T>(usize, std::marker::PhantomData<T>);
        impl<'de, T: Deserialize<'de>> serde::de::Visitor<'de> for V<T> {
            type Value = Vec<T>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "a sequence of at most {} elements", self.0)
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Vec<T>, A::Error> {
                let mut v = Vec::with_capacity(self.0.min(64));
                while let Some(x) = seq.next_element()? {
                    if v.len() == self.0 {
                        return Err(serde::de::Error::custom(format!(
                            "a list longer than the {} entries expected",
                            self.0
                        )));
                    }
                    v.push(x);
                }
                Ok(v)
            }
        }
        d.deserialize_seq(V(self.0, std::marker::PhantomData))
    }
}

impl<'de> serde::de::DeserializeSeed<'de> for JointStateSeed {
    type Value = JointState;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<JointState, D::Error> {
        struct V(usize);
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = JointState;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("sensor_msgs/JointState")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<JointState, A::Error> {
                use serde::de::Error;
                let missing = |f| A::Error::custom(format!("JointState ends before `{f}`"));
                let b = |_| Bounded::<f64>(self.0, std::marker::PhantomData);
                Ok(JointState {
                    header: seq.next_element()?.ok_or_else(|| missing("header"))?,
                    name: seq
                        .next_element_seed(Bounded::<String>(self.0, std::marker::PhantomData))?
                        .ok_or_else(|| missing("name"))?,
                    position: seq
                        .next_element_seed(b(()))?
                        .ok_or_else(|| missing("position"))?,
                    velocity: seq
                        .next_element_seed(b(()))?
                        .ok_or_else(|| missing("velocity"))?,
                    effort: seq
                        .next_element_seed(b(()))?
                        .ok_or_else(|| missing("effort"))?,
                })
            }
        }
        d.deserialize_struct(
            "JointState",
            &["header", "name", "position", "velocity", "effort"],
            V(self.max),
        )
    }
}

/// `diagnostic_msgs/msg/KeyValue`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct KeyValue {
    /// Key.
    pub key: String,
    /// Value, as text.
    pub value: String,
}

/// `diagnostic_msgs/msg/DiagnosticStatus`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct DiagnosticStatus {
    /// OK = 0, WARN = 1, ERROR = 2, STALE = 3.
    pub level: u8,
    /// Name of the component (our node's fully qualified name).
    pub name: String,
    /// Human-readable summary.
    pub message: String,
    /// Hardware id.
    pub hardware_id: String,
    /// Figures.
    pub values: Vec<KeyValue>,
}

/// Diagnostic levels of [`DiagnosticStatus::level`].
pub mod diag_level {
    /// All fine.
    pub const OK: u8 = 0;
    /// Degraded (e.g. overruns, safe mode).
    pub const WARN: u8 = 1;
    /// Failing.
    pub const ERROR: u8 = 2;
}

/// `lifecycle_msgs/msg/State` ids (primary states 0-4, transition states 10-15).
pub mod lifecycle_state {
    /// Not a state a node is in.
    pub const UNKNOWN: u8 = 0;
    /// Created, not configured.
    pub const UNCONFIGURED: u8 = 1;
    /// Configured, not running its law.
    pub const INACTIVE: u8 = 2;
    /// Running.
    pub const ACTIVE: u8 = 3;
    /// Shut down.
    pub const FINALIZED: u8 = 4;
    /// Transition state of `configure`.
    pub const CONFIGURING: u8 = 10;
    /// Transition state of `cleanup`.
    pub const CLEANINGUP: u8 = 11;
    /// Transition state of `shutdown`.
    pub const SHUTTINGDOWN: u8 = 12;
    /// Transition state of `activate`.
    pub const ACTIVATING: u8 = 13;
    /// Transition state of `deactivate`.
    pub const DEACTIVATING: u8 = 14;
    /// Transition state of an error.
    pub const ERRORPROCESSING: u8 = 15;
}

/// `lifecycle_msgs/msg/Transition` ids: the requestable transitions (1-7) and the outcomes of a transition's
/// own work (10-62).
pub mod lifecycle_transition {
    /// unconfigured → inactive.
    pub const CONFIGURE: u8 = 1;
    /// inactive → unconfigured.
    pub const CLEANUP: u8 = 2;
    /// inactive → active.
    pub const ACTIVATE: u8 = 3;
    /// active → inactive.
    pub const DEACTIVATE: u8 = 4;
    /// unconfigured → finalized.
    pub const UNCONFIGURED_SHUTDOWN: u8 = 5;
    /// inactive → finalized.
    pub const INACTIVE_SHUTDOWN: u8 = 6;
    /// active → finalized.
    pub const ACTIVE_SHUTDOWN: u8 = 7;
    /// configuring → inactive.
    pub const ON_CONFIGURE_SUCCESS: u8 = 10;
    /// configuring → unconfigured.
    pub const ON_CONFIGURE_FAILURE: u8 = 11;
    /// configuring → errorprocessing.
    pub const ON_CONFIGURE_ERROR: u8 = 12;
    /// cleaningup → unconfigured.
    pub const ON_CLEANUP_SUCCESS: u8 = 20;
    /// cleaningup → inactive.
    pub const ON_CLEANUP_FAILURE: u8 = 21;
    /// cleaningup → errorprocessing.
    pub const ON_CLEANUP_ERROR: u8 = 22;
    /// activating → active.
    pub const ON_ACTIVATE_SUCCESS: u8 = 30;
    /// activating → inactive.
    pub const ON_ACTIVATE_FAILURE: u8 = 31;
    /// activating → errorprocessing.
    pub const ON_ACTIVATE_ERROR: u8 = 32;
    /// deactivating → inactive.
    pub const ON_DEACTIVATE_SUCCESS: u8 = 40;
    /// deactivating → active.
    pub const ON_DEACTIVATE_FAILURE: u8 = 41;
    /// deactivating → errorprocessing.
    pub const ON_DEACTIVATE_ERROR: u8 = 42;
    /// shuttingdown → finalized.
    pub const ON_SHUTDOWN_SUCCESS: u8 = 50;
    /// shuttingdown → finalized.
    pub const ON_SHUTDOWN_FAILURE: u8 = 51;
    /// shuttingdown → errorprocessing.
    pub const ON_SHUTDOWN_ERROR: u8 = 52;
    /// errorprocessing → unconfigured.
    pub const ON_ERROR_SUCCESS: u8 = 60;
    /// errorprocessing → finalized.
    pub const ON_ERROR_FAILURE: u8 = 61;
    /// errorprocessing → finalized.
    pub const ON_ERROR_ERROR: u8 = 62;
}

/// The mode codes of a fake-hardware plant (`/diagnostics` shows its `mode` by name): every plant node's mode
/// enum uses these, so the runner can name a plant braked by its lifecycle state in that node's own modes.
pub mod plant_mode {
    /// Integrating and publishing its sensors.
    pub const RUNNING: u8 = 0;
    /// Integrating, publishing nothing (`simulate_disconnect`).
    pub const DISCONNECTED: u8 = 1;
    /// Held by its brake, publishing its sensors.
    pub const BRAKED: u8 = 2;
    /// The last step failed: the last good state is kept and published.
    pub const STEP_FAILED: u8 = 3;
}

/// `diagnostic_msgs/msg/DiagnosticArray`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct DiagnosticArray {
    /// Stamp.
    pub header: Header,
    /// One status per component.
    pub status: Vec<DiagnosticStatus>,
}
ros_message!(DiagnosticArray, "diagnostic_msgs", "DiagnosticArray");

/// `continuum_msgs/msg/ShoulderSetpoint` (msg/msg/ShoulderSetpoint.msg): desired platform orientation of the
/// hydraulic shoulder (paper 004) as Euler angles of R = Rx·Ry·Rz, with exact rates and accelerations.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct ShoulderSetpoint {
    /// Stamp.
    pub header: Header,
    /// Desired angles (ax, ay, az), rad.
    pub angles: [f64; 3],
    /// Desired rates, rad/s.
    pub rates: [f64; 3],
    /// Desired accelerations, rad/s².
    pub accelerations: [f64; 3],
}
ros_message!(ShoulderSetpoint, "continuum_msgs", "ShoulderSetpoint");

/// `continuum_msgs/msg/ShoulderControllerState` (msg/msg/ShoulderControllerState.msg).
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct ShoulderControllerState {
    /// Stamp.
    pub header: Header,
    /// Desired angles, rad.
    pub desired_angles: [f64; 3],
    /// Desired rates, rad/s.
    pub desired_rates: [f64; 3],
    /// Angles from forward kinematics of the leg lengths, rad.
    pub estimated_angles: [f64; 3],
    /// Estimated rates, rad/s.
    pub estimated_rates: [f64; 3],
    /// Desired − estimated, rad.
    pub tracking_error: [f64; 3],
    /// FK leg-length residual norm, m.
    pub fk_residual: f64,
    /// FK residual above the fault threshold.
    pub lvdt_fault: bool,
    /// Commanded leg forces, N (compression positive).
    pub commanded_forces: [f64; 4],
    /// Measured leg forces, N.
    pub measured_forces: [f64; 4],
    /// One of the `MODE_*` constants in [`shoulder_mode`].
    pub mode: u8,
    /// Mode as text.
    pub mode_name: String,
    /// `internal` or `external`.
    pub setpoint_source: String,
}
ros_message!(
    ShoulderControllerState,
    "continuum_msgs",
    "ShoulderControllerState"
);

/// Constants of `ShoulderControllerState.mode`.
pub mod shoulder_mode {
    /// Disabled by the `enabled` parameter: safe command.
    pub const DISABLED: u8 = 0;
    /// Computed torque (paper 004 Eq 16-21).
    pub const COMPUTED_TORQUE: u8 = 1;
    /// PD with the same gains (comparison).
    pub const PD: u8 = 2;
    /// Stale or missing state input: safe command.
    pub const SAFE: u8 = 3;
}

/// `std_msgs/msg/Float64`.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Float64 {
    /// The value.
    pub data: f64,
}
ros_message!(Float64, "std_msgs", "Float64");

/// `continuum_msgs/msg/RodControllerState` (msg/msg/RodControllerState.msg): the boundary damper of paper 003.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct RodControllerState {
    /// Stamp.
    pub header: Header,
    /// θ(L), rad.
    pub tip_angle: f64,
    /// θ̇(L), rad/s.
    pub tip_rate: f64,
    /// θd, rad.
    pub setpoint: f64,
    /// θ(L) − θd, rad.
    pub error: f64,
    /// Cable tension F, N.
    pub tension: f64,
    /// τm, N·m.
    pub motor_torque: f64,
    /// kp, N·m/rad.
    pub kp: f64,
    /// kd, N·m·s/rad.
    pub kd: f64,
    /// kc, m.
    pub kc: f64,
    /// Kp (Eq 14), N·m/rad.
    pub kp_eff: f64,
    /// Kd (Eq 14), N·m·s/rad.
    pub kd_eff: f64,
    /// Jeff (Eq 14), kg·m².
    pub jeff: f64,
    /// ½Kp θ̃² + ½Jeff θ̇², J.
    pub lyapunov_lumped: f64,
    /// Eq 26 steady-state tip angle, rad.
    pub predicted_tip_angle: f64,
    /// One of [`rod_mode`].
    pub mode: u8,
    /// Mode as text.
    pub mode_name: String,
    /// `internal` or `external`.
    pub setpoint_source: String,
}
ros_message!(RodControllerState, "continuum_msgs", "RodControllerState");

/// Constants of `RodControllerState.mode`.
pub mod rod_mode {
    /// Disabled: safe command.
    pub const DISABLED: u8 = 0;
    /// Eq 12 running.
    pub const ACTIVE: u8 = 1;
    /// Stale input: safe command.
    pub const SAFE: u8 = 3;
}

/// `continuum_msgs/msg/BackboneSetpoint` (msg/msg/BackboneSetpoint.msg): the planar backbone setpoint of
/// `backbone_setpoints` — parametrization, coefficients with exact rates and accelerations, module frames, legs.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct BackboneSetpoint {
    /// Stamp.
    pub header: Header,
    /// One of [`crate::model::backbone::trajectory::param_code`].
    pub parametrization: u8,
    /// `arc`, `bessel`, `tunnel`.
    pub parametrization_name: String,
    /// a.
    pub coefficients: Vec<f64>,
    /// ȧ, 1/s.
    pub rates: Vec<f64>,
    /// ä, 1/s².
    pub accelerations: Vec<f64>,
    /// One of [`crate::model::backbone::trajectory::source_code`].
    pub source: u8,
    /// Source as text.
    pub source_name: String,
    /// Time since the source started, s.
    pub trajectory_time: f64,
    /// [`backbone_status`].
    pub status: u8,
    /// Why the setpoint is held (empty when OK).
    pub status_message: String,
    /// Control periods spent holding since start.
    pub holding_count: u64,
    /// Tip goals accepted since start.
    pub goals_accepted: u64,
    /// Tip goals rejected since start.
    pub goals_rejected: u64,
    /// x(1), m.
    pub tip: [f64; 2],
    /// ẋ(1), m/s.
    pub tip_velocity: [f64; 2],
    /// ẍ(1), m/s².
    pub tip_acceleration: [f64; 2],
    /// n.
    pub module_count: u32,
    /// Face width w, m.
    pub module_width: f64,
    /// x of the n + 1 boundary frames, m.
    pub frame_x: Vec<f64>,
    /// y of the n + 1 boundary frames, m.
    pub frame_y: Vec<f64>,
    /// θ of the n + 1 boundary frames, rad.
    pub frame_theta: Vec<f64>,
    /// 3n leg lengths, m.
    pub leg_lengths: Vec<f64>,
    /// Tunnel entrance distance h (tunnel only), m.
    pub tunnel_h: f64,
    /// Tunnel centre-line piece lengths, m.
    pub tunnel_segment_lengths: Vec<f64>,
    /// Tunnel centre-line piece curvatures, 1/m.
    pub tunnel_segment_curvatures: Vec<f64>,
}
ros_message!(BackboneSetpoint, "continuum_msgs", "BackboneSetpoint");

/// Constants of `BackboneSetpoint.status`.
pub mod backbone_status {
    /// The source's setpoint.
    pub const OK: u8 = 0;
    /// Holding the last feasible setpoint.
    pub const HOLDING: u8 = 1;
}

/// `continuum_msgs/msg/ModuleWrenches` (msg/msg/ModuleWrenches.msg): the projected continuum torques of
/// `continuum_torques` every control period.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct ModuleWrenches {
    /// Stamp.
    pub header: Header,
    /// One of [`snake_mode`].
    pub mode: u8,
    /// Mode as text.
    pub mode_name: String,
    /// n.
    pub module_count: u32,
    /// F_i x, N.
    pub force_x: Vec<f64>,
    /// F_i y, N.
    pub force_y: Vec<f64>,
    /// M_i, N·m.
    pub moment: Vec<f64>,
    /// 3n model member forces, N.
    pub leg_forces: Vec<f64>,
    /// 3n desired leg lengths, m.
    pub desired_lengths: Vec<f64>,
    /// 3n desired leg rates, m/s.
    pub desired_rates: Vec<f64>,
    /// Per-cut flags: bit 0 singular, bit 1 saturated.
    pub cut_status: Vec<u8>,
    /// Cuts with a singular truss.
    pub singular_cuts: u32,
    /// Cuts with a saturated member force.
    pub saturated_cuts: u32,
    /// `continuum`, `quadrature`, `newton_euler`.
    pub model: String,
    /// Feed-forward applied.
    pub feedforward: bool,
    /// RMS of l_d − l, m.
    pub length_error_rms: f64,
    /// max |l_d − l|, m.
    pub length_error_max: f64,
    /// Compute time this period, µs.
    pub compute_time_us: f64,
}
ros_message!(ModuleWrenches, "continuum_msgs", "ModuleWrenches");

/// Constants of `ModuleWrenches.mode`.
pub mod snake_mode {
    /// No setpoint or state yet: no command written.
    pub const WAITING: u8 = 0;
    /// Feed-forward + PD.
    pub const ACTIVE: u8 = 1;
    /// Setpoint stale: last pose held with PD.
    pub const HOLD: u8 = 2;
    /// States stale: static gravity load, no feedback.
    pub const SAFE: u8 = 3;
    /// Disabled: as SAFE.
    pub const DISABLED: u8 = 4;
}

/// `continuum_msgs/msg/SpatialSetpoint` (msg/msg/SpatialSetpoint.msg): the helix setpoint of `spatial_setpoints` —
/// coefficients with exact rates and accelerations, the tip jet, the module frames as poses, the 6n legs.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct SpatialSetpoint {
    /// Stamp.
    pub header: Header,
    /// [`spatial_param`].
    pub parametrization: u8,
    /// `helix`, `spatial_modal`.
    pub parametrization_name: String,
    /// a = (ω1, ω2, ω3, ε).
    pub coefficients: Vec<f64>,
    /// ȧ, 1/s.
    pub rates: Vec<f64>,
    /// ä, 1/s².
    pub accelerations: Vec<f64>,
    /// One of [`crate::model::backbone::trajectory::source_code`] (STATIC, TIP_PATH, GOAL).
    pub source: u8,
    /// Source as text.
    pub source_name: String,
    /// Time since the source started, s.
    pub trajectory_time: f64,
    /// [`backbone_status`].
    pub status: u8,
    /// Why the setpoint is held (empty when OK).
    pub status_message: String,
    /// Control periods spent holding since start.
    pub holding_count: u64,
    /// Tip goals accepted since start.
    pub goals_accepted: u64,
    /// Tip goals rejected since start.
    pub goals_rejected: u64,
    /// x(1), m.
    pub tip: [f64; 3],
    /// ẋ(1), m/s.
    pub tip_velocity: [f64; 3],
    /// ẍ(1), m/s².
    pub tip_acceleration: [f64; 3],
    /// n.
    pub module_count: u32,
    /// Stewart base joint radius r_b, m.
    pub base_radius: f64,
    /// Stewart top joint radius r_t, m.
    pub top_radius: f64,
    /// Half-angle β_b of a base joint pair, rad.
    pub base_half_angle: f64,
    /// Half-angle β_t of a top joint pair, rad.
    pub top_half_angle: f64,
    /// The n + 1 boundary frames g(i/n) (x axis = tangent).
    pub frames: Vec<Pose>,
    /// 6n leg lengths, m.
    pub leg_lengths: Vec<f64>,
}
ros_message!(SpatialSetpoint, "continuum_msgs", "SpatialSetpoint");

/// Constants of `SpatialSetpoint.parametrization`.
pub mod spatial_param {
    /// The helix (constant body twist).
    pub const HELIX: u8 = 0;
    /// The spatial modal backbone ([`crate::control::spatial`]'s 8 coefficients).
    pub const SPATIAL_MODAL: u8 = 1;
}

/// `continuum_msgs/msg/SpatialModuleWrenches` (msg/msg/SpatialModuleWrenches.msg): the projected continuum torques
/// of `spatial_torques` every control period (modes as [`snake_mode`]).
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct SpatialModuleWrenches {
    /// Stamp.
    pub header: Header,
    /// One of [`snake_mode`].
    pub mode: u8,
    /// Mode as text.
    pub mode_name: String,
    /// n.
    pub module_count: u32,
    /// F_i, N (n).
    pub force: Vec<Vector3>,
    /// N_i about x(i/n), N·m (n).
    pub moment: Vec<Vector3>,
    /// 6n model leg forces, N.
    pub leg_forces: Vec<f64>,
    /// 6n desired leg lengths, m.
    pub desired_lengths: Vec<f64>,
    /// 6n desired leg rates, m/s.
    pub desired_rates: Vec<f64>,
    /// Per-cut flags: bit 0 singular, bit 1 saturated.
    pub cut_status: Vec<u8>,
    /// Cuts with a singular module.
    pub singular_cuts: u32,
    /// Cuts with a saturated leg force.
    pub saturated_cuts: u32,
    /// `continuum`, `newton_euler`.
    pub model: String,
    /// Feed-forward applied.
    pub feedforward: bool,
    /// RMS of l_d − l, m.
    pub length_error_rms: f64,
    /// max |l_d − l|, m.
    pub length_error_max: f64,
    /// Compute time this period, µs.
    pub compute_time_us: f64,
}
ros_message!(
    SpatialModuleWrenches,
    "continuum_msgs",
    "SpatialModuleWrenches"
);

/// `geometry_msgs/msg/PointStamped`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct PointStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The point, m.
    pub point: Point,
}
ros_message!(PointStamped, "geometry_msgs", "PointStamped");

/// `geometry_msgs/msg/Point`.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Point {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// z, m.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose {
    /// Position.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `std_msgs/msg/ColorRGBA`.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct ColorRGBA {
    /// Red 0..1.
    pub r: f32,
    /// Green 0..1.
    pub g: f32,
    /// Blue 0..1.
    pub b: f32,
    /// Alpha 0..1.
    pub a: f32,
}

/// `builtin_interfaces/msg/Duration`.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Duration {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds.
    pub nanosec: u32,
}

/// `sensor_msgs/msg/CompressedImage` (only as the empty `texture` of a Marker).
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct CompressedImage {
    /// Stamp.
    pub header: Header,
    /// Format.
    pub format: String,
    /// Compressed bytes.
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/UVCoordinate`.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct UVCoordinate {
    /// u.
    pub u: f32,
    /// v.
    pub v: f32,
}

/// `visualization_msgs/msg/MeshFile`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct MeshFile {
    /// File name.
    pub filename: String,
    /// File bytes.
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/Marker` (ROS 2 Jazzy/Kilted layout): we publish `LINE_STRIP` shapes for RViz.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Marker {
    /// Stamp and frame.
    pub header: Header,
    /// Namespace.
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// Shape, e.g. [`marker::LINE_STRIP`].
    #[serde(rename = "type")]
    pub kind: i32,
    /// [`marker::ADD`] etc.
    pub action: i32,
    /// Pose of the marker frame.
    pub pose: Pose,
    /// Scale (line strips: `x` = line width, m).
    pub scale: Vector3,
    /// Colour.
    pub color: ColorRGBA,
    /// 0 = forever.
    pub lifetime: Duration,
    /// Re-transform every frame.
    pub frame_locked: bool,
    /// Points of the strip, m.
    pub points: Vec<Point>,
    /// Per-point colours (empty = `color`).
    pub colors: Vec<ColorRGBA>,
    /// Unused.
    pub texture_resource: String,
    /// Unused.
    pub texture: CompressedImage,
    /// Unused.
    pub uv_coordinates: Vec<UVCoordinate>,
    /// Text markers only.
    pub text: String,
    /// Mesh markers only.
    pub mesh_resource: String,
    /// Mesh markers only.
    pub mesh_file: MeshFile,
    /// Mesh markers only.
    pub mesh_use_embedded_materials: bool,
}
ros_message!(Marker, "visualization_msgs", "Marker");

/// Constants of `Marker.type` / `Marker.action` that we use.
pub mod marker {
    /// A connected line through `points`.
    pub const LINE_STRIP: i32 = 4;
    /// Independent segments: points 2k, 2k + 1.
    pub const LINE_LIST: i32 = 5;
    /// Add or modify.
    pub const ADD: i32 = 0;
}

has_header!(
    JointState,
    ShoulderSetpoint,
    ShoulderControllerState,
    RodControllerState,
    BackboneSetpoint,
    ModuleWrenches,
    SpatialSetpoint,
    SpatialModuleWrenches,
    PointStamped,
    Marker,
    DiagnosticArray
);
no_header!(Float64);

impl HasStamp for Clock {
    fn stamp(&self) -> Option<&Time> {
        Some(&self.clock)
    }
}

/// Copies a message into an existing one **in place**: strings and vectors reuse their buffers, so a warm copy
/// allocates nothing (`#[derive(Clone)]`'s `clone_from` would clone and drop). What the DDS ring and the lock-step
/// repeat cache use on the loop thread.
pub trait Refill {
    /// `self` becomes equal to `src`.
    fn refill(&mut self, src: &Self);
}

macro_rules! refill_copy {
    ($($t:ty),*) => { $(impl Refill for $t { fn refill(&mut self, src: &Self) { *self = *src; } })* };
}
refill_copy!(f64, f32, u8, u16, u32, u64, i8, i16, i32, i64, bool);

impl<T: Copy, const N: usize> Refill for [T; N] {
    fn refill(&mut self, src: &Self) {
        *self = *src;
    }
}

impl Refill for String {
    fn refill(&mut self, src: &Self) {
        if self != src {
            self.clear();
            self.push_str(src);
        }
    }
}

impl<T: Refill + Default> Refill for Vec<T> {
    fn refill(&mut self, src: &Self) {
        self.truncate(src.len());
        for (d, s) in self.iter_mut().zip(src) {
            d.refill(s);
        }
        for s in &src[self.len()..] {
            let mut d = T::default();
            d.refill(s);
            self.push(d);
        }
    }
}

macro_rules! refill_fields {
    ($($t:ident { $($f:ident),* });* $(;)?) => {
        $(impl Refill for $t {
            fn refill(&mut self, src: &Self) {
                $( Refill::refill(&mut self.$f, &src.$f); )*
            }
        })*
    };
}
refill_copy!(
    Time,
    Clock,
    Float64,
    Point,
    Quaternion,
    Pose,
    Vector3,
    ColorRGBA,
    Duration,
    UVCoordinate
);
refill_fields!(
    Header { stamp, frame_id };
    JointState { header, name, position, velocity, effort };
    KeyValue { key, value };
    DiagnosticStatus { level, name, message, hardware_id, values };
    DiagnosticArray { header, status };
    ShoulderSetpoint { header, angles, rates, accelerations };
    ShoulderControllerState { header, desired_angles, desired_rates, estimated_angles, estimated_rates, tracking_error, fk_residual, lvdt_fault, commanded_forces, measured_forces, mode, mode_name, setpoint_source };
    RodControllerState { header, tip_angle, tip_rate, setpoint, error, tension, motor_torque, kp, kd, kc, kp_eff, kd_eff, jeff, lyapunov_lumped, predicted_tip_angle, mode, mode_name, setpoint_source };
    BackboneSetpoint { header, parametrization, parametrization_name, coefficients, rates, accelerations, source, source_name, trajectory_time, status, status_message, holding_count, goals_accepted, goals_rejected, tip, tip_velocity, tip_acceleration, module_count, module_width, frame_x, frame_y, frame_theta, leg_lengths, tunnel_h, tunnel_segment_lengths, tunnel_segment_curvatures };
    ModuleWrenches { header, mode, mode_name, module_count, force_x, force_y, moment, leg_forces, desired_lengths, desired_rates, cut_status, singular_cuts, saturated_cuts, model, feedforward, length_error_rms, length_error_max, compute_time_us };
    SpatialSetpoint { header, parametrization, parametrization_name, coefficients, rates, accelerations, source, source_name, trajectory_time, status, status_message, holding_count, goals_accepted, goals_rejected, tip, tip_velocity, tip_acceleration, module_count, base_radius, top_radius, base_half_angle, top_half_angle, frames, leg_lengths };
    SpatialModuleWrenches { header, mode, mode_name, module_count, force, moment, leg_forces, desired_lengths, desired_rates, cut_status, singular_cuts, saturated_cuts, model, feedforward, length_error_rms, length_error_max, compute_time_us };
    PointStamped { header, point };
    CompressedImage { header, format, data };
    MeshFile { filename, data };
    Marker { header, ns, id, kind, action, pose, scale, color, lifetime, frame_locked, points, colors, texture_resource, texture, uv_coordinates, text, mesh_resource, mesh_file, mesh_use_embedded_materials };
);

#[cfg(test)]
mod tests {
    use super::*;
    use byteorder::LittleEndian;
    use serde::de::DeserializeSeed;

    fn js(n: usize) -> JointState {
        JointState {
            header: Header {
                stamp: Time { sec: 3, nanosec: 4 },
                frame_id: "f".into(),
            },
            name: (0..n).map(|k| format!("leg_{k}")).collect(),
            position: vec![0.5; n],
            velocity: vec![],
            effort: vec![-1.0; n],
        }
    }

    /// Within the bound the seed reads exactly what serde's derive reads (CDR, as on the wire); one entry more
    /// in any list is refused.
    #[test]
    fn joint_state_seed_reads_the_message_and_refuses_a_longer_one() {
        for n in [0, 1, 4, 30] {
            let bytes = cdr_encoding::to_vec::<_, LittleEndian>(&js(n)).unwrap();
            let mut de = cdr_encoding::CdrDeserializer::<LittleEndian>::new(&bytes);
            assert_eq!(
                JointStateSeed { max: 30 }.deserialize(&mut de).unwrap(),
                js(n)
            );
        }
        let bytes = cdr_encoding::to_vec::<_, LittleEndian>(&js(31)).unwrap();
        let mut de = cdr_encoding::CdrDeserializer::<LittleEndian>::new(&bytes);
        let e = JointStateSeed { max: 30 }.deserialize(&mut de).unwrap_err();
        assert!(e.to_string().contains("longer than the 30"), "{e}");
        let mut long = js(2);
        long.effort = vec![0.0; 3];
        let bytes = cdr_encoding::to_vec::<_, LittleEndian>(&long).unwrap();
        let mut de = cdr_encoding::CdrDeserializer::<LittleEndian>::new(&bytes);
        assert!(JointStateSeed { max: 2 }.deserialize(&mut de).is_err());
    }

    /// An oversized message costs the reader only its first `max + 1` names: a JointState of 100 000 names (1.6
    /// MB of CDR) cut to its first 2 KB is refused as too long, not as truncated, so the seed never reads past
    /// those 2 KB (the rest is never touched, whatever its size).
    #[test]
    fn joint_state_seed_refuses_100000_names_from_their_first_2_kb() {
        let mut big = js(0);
        big.name = (0..100_000).map(|k| format!("j{k}")).collect();
        big.effort = vec![0.0; 100_000];
        let bytes = cdr_encoding::to_vec::<_, LittleEndian>(&big).unwrap();
        assert!(bytes.len() > 1_000_000, "{}", bytes.len());
        let mut de = cdr_encoding::CdrDeserializer::<LittleEndian>::new(&bytes[..2048]);
        let e = JointStateSeed { max: 30 }.deserialize(&mut de).unwrap_err();
        assert!(e.to_string().contains("longer than the 30"), "{e}");
        // the same cut message under serde's derive: it needs the bytes that are not there
        let mut de = cdr_encoding::CdrDeserializer::<LittleEndian>::new(&bytes[..2048]);
        let e = JointState::deserialize(&mut de).unwrap_err();
        assert!(!e.to_string().contains("longer than"), "{e}");
    }
}
