//! What a node builds its topics and figures with ([`Io`]): publishers, validated inputs into `Latest` slots
//! (fixed-size) or a [`DynInput`] (run-time sized joints), each with the part it plays in the node's cycles
//! ([`Need`]: the primary input that drives and guards the loop, step inputs under sim time, optional ones), and
//! the node's own `/diagnostics` figures. Also the stamp pairing of a controller's command with the state it
//! answers ([`AnswerStamp`]) and, at the plant, the sensor → actuator latency measured from it ([`Published`]).

use super::cycle::Cycle;
use super::diagnostics::{DiagValue, ErrorGauge};
use super::std_params::{Role, Std};
use super::wake::Wake;
use crate::bus::msgs::{HasStamp, JointState, JointStateSeed, RosMessage, Time};
use crate::bus::node::{control_qos, qos, NodeCore};
use crate::bus::process::{Origin, Sink};
use crate::bus::sim_time::{SimClock, WATCH_INPUT};
use crate::bus::topic::{Pub, Wire};
use crate::bus::validate::{self, Fields, NameIndex};
use crate::rt::{Latest, LoopStats, Throttle};
use anyhow::anyhow;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Which part an input plays in the node's cycles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Need {
    /// The node's driving input: a controller's actuator states (watchdog, `on_state` trigger, the step of sim
    /// time), a plant's commands (what lock-step waits for). At most one per node.
    Primary,
    /// Also required for a step of sim time (every required input must carry the step's stamp: the torques need
    /// the state **and** the setpoint of a step). Best effort like the primary.
    Step,
    /// Read when present, never waited for; reliable (a setpoint or goal from a user's node).
    Optional,
}

/// What [`crate::bus::runner::NodeLogic::build`] creates its topics and figures with.
pub struct Io<'a> {
    pub(super) core: &'a mut NodeCore,
    pub(super) std: Std,
    pub(super) sim: Option<Arc<SimClock>>,
    pub(super) wake: Arc<Wake>,
    pub(super) next_step: usize,
    pub(super) step_inputs: Vec<usize>,
    pub(super) has_primary: bool,
    pub(super) diag: Vec<(String, DiagValue)>,
    pub(super) role: Role,
    pub(super) latency: Arc<LoopStats>,
    pub(super) published: Arc<Published>,
}

/// The stamps of a plant's last states (a lock-free ring): a command whose stamp is one of them answers that
/// state, and its arrival minus that stamp is the sensor → actuator latency.
pub struct Published {
    ring: [AtomicU64; 64],
    next: AtomicU64,
}

impl Default for Published {
    fn default() -> Self {
        Published {
            ring: std::array::from_fn(|_| AtomicU64::new(0)),
            next: AtomicU64::new(0),
        }
    }
}

impl Published {
    /// A state went out stamped `t` (the newest 64 are kept).
    pub(super) fn note(&self, t: Time) {
        if let Some(ns) = t.as_nanos() {
            let i = self.next.fetch_add(1, Ordering::Relaxed);
            self.ring[(i % 64) as usize].store(ns, Ordering::Relaxed);
        }
    }
    fn contains(&self, t: &Time) -> bool {
        t.as_nanos()
            .is_some_and(|ns| self.ring.iter().any(|s| s.load(Ordering::Relaxed) == ns))
    }
    /// The sensor → actuator latency of a command stamped `stamp` arriving at `now`: `now − stamp` if the
    /// stamp is one of our recent states' (the command answers it) and the age is in [0, 1) s, else `None` (a
    /// command computed from no state of ours, or a clock that jumped).
    pub(super) fn answer_latency(&self, stamp: &Time, now: Time) -> Option<Duration> {
        if !self.contains(stamp) {
            return None;
        }
        let age = now.as_secs_f64() - stamp.as_secs_f64();
        (0.0..1.0)
            .contains(&age)
            .then(|| Duration::from_secs_f64(age))
    }
}

/// The stamp of a controller's command: the stamp of the state it answers (the first command computed from a new
/// state), else the cycle's; always strictly increasing (a stamp that would not be is moved 1 ns past the last).
/// Under sim time: the step's stamp. The hardware pairs a command with the state it answers by this stamp.
#[derive(Debug, Default, Clone, Copy)]
pub struct AnswerStamp {
    seq: u64,
    last: u64,
}

impl AnswerStamp {
    /// The stamp for this cycle's command; `state` = (its store sequence number, its header stamp).
    pub fn of(&mut self, c: &Cycle, state: Option<(u64, Time)>) -> Time {
        if c.tick.sim_ns.is_some() {
            return c.stamp();
        }
        let candidate = match state {
            Some((seq, st)) if seq != self.seq => {
                self.seq = seq;
                st
            }
            _ => c.stamp(),
        };
        let ns = candidate.as_nanos().unwrap_or(0).max(self.last + 1);
        self.last = ns;
        Time::from_nanos(ns)
    }
}

impl<'a> Io<'a> {
    /// The runner's parameters of this node.
    pub fn std(&self) -> &Std {
        &self.std
    }
    /// The loop period, s.
    pub fn period(&self) -> f64 {
        1.0 / self.std.rate_hz()
    }
    /// Under sim time (lock-step).
    pub fn sim_time(&self) -> bool {
        self.sim.is_some()
    }
    /// A publisher of `topic` (relative names go under the namespace).
    pub fn publisher<M: Wire>(&mut self, topic: &str) -> anyhow::Result<Pub<M>> {
        let keep = std::mem::replace(&mut self.core.keep_for_repeat, false);
        let p = self.core.publisher(topic);
        self.core.keep_for_repeat = keep;
        p
    }

    /// The publisher of the node's **reply** in a lock-step step — a controller's command, a plant's state, a
    /// source's setpoint: what the next node of the chain waits for. Under sim time it keeps its last message,
    /// and a re-sent step publishes that again ([`crate::bus::topic::Republish`]); a node's other outputs (its
    /// state messages, markers) are not repeated.
    pub fn reply_publisher<M: Wire>(&mut self, topic: &str) -> anyhow::Result<Pub<M>> {
        self.core.publisher(topic)
    }

    fn step_index(&mut self, need: Need) -> anyhow::Result<Option<usize>> {
        match need {
            Need::Optional => Ok(None),
            Need::Primary if self.has_primary => Err(anyhow!("two primary inputs")),
            Need::Primary | Need::Step => {
                self.has_primary |= need == Need::Primary;
                let k = self.next_step;
                if k >= WATCH_INPUT {
                    return Err(anyhow!("more than {WATCH_INPUT} step inputs"));
                }
                self.next_step += 1;
                self.step_inputs.push(k);
                Ok(Some(k))
            }
        }
    }

    /// A subscription whose messages `convert` validates into a fixed-size value `T` for the loop (a `Latest`
    /// slot: the newest one wins). Invalid messages are dropped and counted (`inputs_dropped`, one warning per
    /// 2 s). Under sim time the slot's stamp is the sim instant of the header stamp.
    pub fn input<M, T, E>(
        &mut self,
        topic: &str,
        need: Need,
        convert: impl Fn(&M) -> Result<T, E> + Send + Sync + 'static,
    ) -> anyhow::Result<Arc<Latest<T>>>
    where
        M: RosMessage + HasStamp,
        T: Copy + Send + 'static,
        E: std::fmt::Display,
    {
        self.input_from(topic, need, None, convert)
    }

    /// [`input`](Self::input) that ignores this node's own samples (a topic it both publishes and reads, e.g.
    /// the shoulder's setpoint: its internal trajectory, and a user's node).
    pub fn input_not_own<M, T, E>(
        &mut self,
        topic: &str,
        need: Need,
        convert: impl Fn(&M) -> Result<T, E> + Send + Sync + 'static,
    ) -> anyhow::Result<Arc<Latest<T>>>
    where
        M: RosMessage + HasStamp,
        T: Copy + Send + 'static,
        E: std::fmt::Display,
    {
        let own = self.core.own_writers();
        self.input_from(topic, need, Some(own), convert)
    }

    fn input_from<M, T, E>(
        &mut self,
        topic: &str,
        need: Need,
        not_from: Option<Arc<std::sync::RwLock<Vec<ros2_client::Gid>>>>,
        convert: impl Fn(&M) -> Result<T, E> + Send + Sync + 'static,
    ) -> anyhow::Result<Arc<Latest<T>>>
    where
        M: RosMessage + HasStamp,
        T: Copy + Send + 'static,
        E: std::fmt::Display,
    {
        let slot = Arc::new(Latest::<T>::new());
        let s = slot.clone();
        self.subscribe_with(
            topic,
            need,
            not_from,
            std::marker::PhantomData,
            move |m: &M, at| {
                convert(m)
                    .map(|v| s.store_at(v, at))
                    .map_err(|e| e.to_string())
            },
        )?;
        Ok(slot)
    }

    /// A `sensor_msgs/JointState` input of a run-time number of joints (the truss snake's 3n legs).
    pub fn joint_input_dyn(
        &mut self,
        topic: &str,
        need: Need,
        names: NameIndex,
        fields: Fields,
    ) -> anyhow::Result<Arc<DynInput>> {
        let n = names.len();
        let input = Arc::new(DynInput {
            latest: Mutex::new(DynJoints::zeros(n)),
            scratch: Mutex::new((DynJoints::zeros(n), Vec::with_capacity(n))),
        });
        let i = input.clone();
        self.subscribe_with(
            topic,
            need,
            None,
            JointStateSeed { max: n },
            move |m: &JointState, at| {
                let mut sc = i.scratch.lock().unwrap_or_else(|e| e.into_inner());
                let (j, order) = &mut *sc;
                validate::joint_state_dyn(
                    m,
                    &names,
                    fields,
                    &mut j.position,
                    &mut j.velocity,
                    &mut j.effort,
                    order,
                )
                .map_err(|e| e.to_string())?;
                let mut b = i.latest.lock().unwrap_or_else(|e| e.into_inner());
                b.position.copy_from_slice(&j.position);
                b.velocity.copy_from_slice(&j.velocity);
                b.effort.copy_from_slice(&j.effort);
                b.stamp = Some(at);
                b.header_stamp = m.header.stamp;
                b.seq += 1;
                Ok(())
            },
        )?;
        Ok(input)
    }

    /// The common subscription: ignore own samples if asked, validate and store (`store(m, at)`), report the
    /// step to the sim clock, wake an `on_state` loop; count and throttle-warn what is dropped.
    fn subscribe_with<M, S>(
        &mut self,
        topic: &str,
        need: Need,
        ignore: Option<Arc<std::sync::RwLock<Vec<ros2_client::Gid>>>>,
        seed: S,
        store: impl Fn(&M, Instant) -> Result<(), String> + Send + Sync + 'static,
    ) -> anyhow::Result<()>
    where
        M: RosMessage + HasStamp,
        S: for<'de> serde::de::DeserializeSeed<'de, Value = M> + Clone + Send + 'static,
    {
        let step = self.step_index(need)?;
        let sim = self.sim.clone();
        let wake = (need == Need::Primary).then(|| self.wake.clone());
        let counters = self.core.counters.clone();
        let warn = Arc::new(Throttle::new(Duration::from_secs(2)));
        let sink_warn = warn.clone();
        let what = self.core.topic_name(topic)?;
        // a plant's commands carry the stamp of the state they answer: sensor → actuator latency, wall clock
        let latency =
            (need == Need::Primary && matches!(self.role, Role::Plant(_)) && sim.is_none())
                .then(|| (self.latency.clone(), self.published.clone()));
        let sink: Sink<M> = Arc::new(move |m: &M, origin: Origin| {
            if let Some(own) = &ignore {
                if own
                    .read()
                    .unwrap_or_else(|e| e.into_inner())
                    .contains(&origin.writer)
                {
                    return;
                }
            }
            // under sim time a message is stored at the sim instant of its stamp (inputs without a header: now)
            let ns = match (&sim, m.stamp()) {
                (Some(_), Some(s)) => match s.as_nanos() {
                    Some(ns) => Some(ns),
                    None => {
                        counters.drop_input();
                        sink_warn
                            .warn(|| format!("dropped a message on {what}: stamp is no sim time"));
                        return;
                    }
                },
                _ => None,
            };
            let at = match (&sim, ns) {
                (Some(c), Some(ns)) => c.instant(ns),
                _ => Instant::now(),
            };
            match store(m, at) {
                Ok(()) => {
                    if let (Some((l, published)), Some(st)) = (&latency, m.stamp()) {
                        // only a command that answers one of our states (its stamp is that state's)
                        if let Some(age) = published.answer_latency(st, Time::now()) {
                            l.record(None, age);
                        }
                    }
                    if let (Some(c), Some(k), Some(ns)) = (&sim, step, ns) {
                        c.arrive_ns(k, ns);
                    }
                    if let Some(w) = &wake {
                        w.notify(m.stamp().and_then(|s| s.as_nanos()));
                    }
                }
                Err(e) => {
                    counters.drop_input();
                    sink_warn.warn(|| format!("dropped a message on {what}: {e}"));
                }
            }
        });
        let q = if need == Need::Optional {
            qos()
        } else {
            control_qos()
        };
        self.core.subscribe_seeded(topic, q, seed, sink, warn)
    }

    /// A counter of this node's own shown in `/diagnostics` under `key`.
    pub fn diag_counter(&mut self, key: &str) -> Arc<AtomicU64> {
        let v = Arc::new(AtomicU64::new(0));
        self.diag.push((key.into(), DiagValue::U64(v.clone())));
        v
    }
    /// A text shown in `/diagnostics` under `key` (written rarely: it is locked).
    pub fn diag_text(&mut self, key: &str) -> Arc<Mutex<String>> {
        let v = Arc::new(Mutex::new(String::new()));
        self.diag.push((key.into(), DiagValue::Text(v.clone())));
        v
    }
    /// The node's tracking error in `unit` (`tracking_error`, `tracking_error_max` in `/diagnostics`; the
    /// launcher's status line shows them).
    pub fn error_gauge(&mut self, unit: &'static str) -> Arc<ErrorGauge> {
        let g = Arc::new(ErrorGauge::new(unit));
        self.diag
            .push(("tracking_error".into(), DiagValue::Error(g.clone())));
        g
    }
}

/// The latest JointState of a run-time number of joints, ordered by the expected names.
#[derive(Debug, Clone, Default)]
pub struct DynJoints {
    /// Positions.
    pub position: Vec<f64>,
    /// Velocities.
    pub velocity: Vec<f64>,
    /// Efforts.
    pub effort: Vec<f64>,
    /// Arrival of the latest valid message (under sim time: the sim instant of its stamp).
    pub stamp: Option<Instant>,
    /// Its header stamp.
    pub header_stamp: Time,
    /// Valid messages so far.
    pub seq: u64,
}

impl DynJoints {
    fn zeros(n: usize) -> Self {
        DynJoints {
            position: vec![0.0; n],
            velocity: vec![0.0; n],
            effort: vec![0.0; n],
            ..Default::default()
        }
    }
}

/// A run-time sized joint input: the subscription fills it under a mutex the loop only holds to copy out (the
/// realtime box of ros2_control).
pub struct DynInput {
    latest: Mutex<DynJoints>,
    scratch: Mutex<(DynJoints, Vec<usize>)>,
}

impl DynInput {
    /// Copies the latest joints into `out` if newer than `out.seq`; `wait` blocks for the lock (sim time: the
    /// input of this step must be read), otherwise a held lock keeps `out` as it is. Returns whether it copied.
    pub fn read_into(&self, out: &mut DynJoints, wait: bool) -> bool {
        let g = if wait {
            Some(self.latest.lock().unwrap_or_else(|e| e.into_inner()))
        } else {
            self.latest.try_lock().ok()
        };
        match g {
            Some(b) if b.seq != out.seq => {
                out.position.copy_from_slice(&b.position);
                out.velocity.copy_from_slice(&b.velocity);
                out.effort.copy_from_slice(&b.effort);
                out.stamp = b.stamp;
                out.header_stamp = b.header_stamp;
                out.seq = b.seq;
                true
            }
            _ => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::cycle::Lifecycle;
    use super::super::testing::{sim_tick, tick};
    use super::*;
    use crate::control::guard::Guard;
    use crate::rt::Tick;

    /// The stamp of a controller's command for tick `t` that answers `state` (store sequence number, header
    /// stamp), the cycle stamped `cycle_ns`.
    fn answer(a: &mut AnswerStamp, t: Tick, cycle_ns: u64, state: Option<(u64, Time)>) -> u64 {
        let mut guard = Guard::new(Duration::from_millis(20));
        let c = Cycle {
            tick: t,
            lifecycle: Lifecycle::Active,
            guard: &mut guard,
            enabled: true,
            command_timeout: Duration::ZERO,
            disconnect: false,
            integrate: true,
            stamp: Time::from_nanos(cycle_ns),
            period_dt: 1e-3,
        };
        a.of(&c, state).as_nanos().unwrap()
    }

    /// The first command computed from a new state carries that state's stamp (so the hardware can pair them);
    /// a second command on the same state, or one without a state, carries the cycle's; and the stamps never
    /// repeat or go back, whatever the states' stamps do (a stamp that would is moved 1 ns past the last).
    #[test]
    fn answer_stamps_pair_with_their_state_and_strictly_increase() {
        let mut a = AnswerStamp::default();
        let ms = 1_000_000;
        let t = |k| tick(k, Some(k * ms));
        let st = |ns| Time::from_nanos(ns);
        let got = [
            answer(&mut a, t(0), 100 * ms, None), // no state yet: the cycle's stamp
            answer(&mut a, t(1), 101 * ms, Some((1, st(90 * ms)))), // a state older than the last stamp
            answer(&mut a, t(2), 102 * ms, Some((2, st(101 * ms + 5)))), // a new state: its stamp
            answer(&mut a, t(3), 103 * ms, Some((2, st(101 * ms + 5)))), // the same state again: the cycle's
            answer(&mut a, t(4), 103 * ms, None), // a cycle stamp equal to the last
            answer(&mut a, t(5), 104 * ms, Some((3, st(104 * ms)))), // a new state stamped like the cycle
        ];
        assert_eq!(got[0], 100 * ms);
        assert_eq!(got[1], 100 * ms + 1, "moved 1 ns past the last");
        assert_eq!(got[2], 101 * ms + 5, "the new state's own stamp");
        assert_eq!(got[3], 103 * ms);
        assert_eq!(got[4], 103 * ms + 1);
        assert_eq!(got[5], 104 * ms);
        assert!(got.windows(2).all(|w| w[1] > w[0]), "{got:?}");
    }

    /// Under sim time a command carries the step's stamp, whatever state it answers.
    #[test]
    fn under_sim_time_the_answer_is_the_step() {
        let mut a = AnswerStamp::default();
        let ns = 7_000_000;
        let got = answer(
            &mut a,
            sim_tick(ns, false),
            ns,
            Some((1, Time::from_nanos(6_000_000))),
        );
        assert_eq!(got, ns);
    }

    /// At the plant: a command whose stamp is one of our recent states' answers that state, and its latency is
    /// its arrival minus that stamp; a stamp of no state of ours (or of one 64 states ago) is no answer, and an
    /// age outside [0, 1) s (a clock that jumped) is not a latency.
    #[test]
    fn the_latency_pairing_finds_the_state_a_command_answers() {
        let p = Published::default();
        let t0 = 1_000_000_000_000u64;
        for k in 0..10 {
            p.note(Time::from_nanos(t0 + k * 1_000_000));
        }
        let now = Time::from_nanos(t0 + 9_000_000 + 250_000);
        let answered = Time::from_nanos(t0 + 7_000_000);
        assert_eq!(
            p.answer_latency(&answered, now),
            Some(Duration::from_nanos(2_250_000))
        );
        assert_eq!(
            p.answer_latency(&Time::from_nanos(t0 + 7_000_001), now),
            None
        );
        assert_eq!(
            p.answer_latency(&answered, Time::from_nanos(t0)),
            None,
            "before it"
        );
        assert_eq!(
            p.answer_latency(&answered, Time::from_nanos(t0 + 2_000_000_000)),
            None,
            "2 s later"
        );
        // 64 newer states: the old one is no longer ours to answer
        for k in 10..74 {
            p.note(Time::from_nanos(t0 + k * 1_000_000));
        }
        assert_eq!(p.answer_latency(&answered, now), None);
        let recent = Time::from_nanos(t0 + 73_000_000);
        assert!(p
            .answer_latency(&recent, Time::from_nanos(t0 + 73_500_000))
            .is_some());
    }

    /// A run-time sized joint input hands its latest joints over only when they are newer than the reader's.
    #[test]
    fn a_dyn_input_copies_only_what_is_new() {
        let input = DynInput {
            latest: Mutex::new(DynJoints::zeros(3)),
            scratch: Mutex::new((DynJoints::zeros(3), Vec::new())),
        };
        let mut out = DynJoints::zeros(3);
        assert!(!input.read_into(&mut out, true), "nothing stored yet");
        {
            let mut b = input.latest.lock().unwrap();
            b.position.copy_from_slice(&[1.0, 2.0, 3.0]);
            b.seq = 1;
        }
        assert!(input.read_into(&mut out, false));
        assert_eq!(out.position, [1.0, 2.0, 3.0]);
        assert!(!input.read_into(&mut out, true), "the same joints again");
    }
}
