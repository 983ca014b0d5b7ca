//! A smooth hand-over of the setpoint after the controller (re-)enters active control — at start-up, after a
//! watchdog trip, after `enabled` goes back to true: the setpoint starts at the pose the robot actually has and
//! blends into the commanded trajectory with a quintic weight, so the control law never sees a step of the
//! size of the drift accumulated while it was inactive.
//!
//! θb(t) = θ0 + w(τ)·(θd(t) − θ0), τ = t/T, w(τ) = 10τ³ − 15τ⁴ + 6τ⁵ (w, w′, w″ = 0 at τ = 0; w = 1, w′ = w″ = 0
//! at τ = 1), with exact derivatives θ̇b = ẇ(θd − θ0) + w θ̇d and θ̈b = ẅ(θd − θ0) + 2ẇ θ̇d + w θ̈d.

use nalgebra::SVector;

/// The blend state for an N-dimensional setpoint.
#[derive(Clone, Copy, Debug)]
pub struct Blend<const N: usize> {
    from: SVector<f64, N>,
    t: f64,
    duration: f64,
}

impl<const N: usize> Blend<N> {
    /// No blend in progress.
    pub fn idle() -> Self {
        Blend {
            from: SVector::zeros(),
            t: f64::INFINITY,
            duration: 0.0,
        }
    }
    /// Start blending from `from` over `duration` s (≤ 0: no blend).
    pub fn start(&mut self, from: SVector<f64, N>, duration: f64) {
        self.from = from;
        self.t = 0.0;
        self.duration = duration;
    }
    /// True while blending.
    pub fn active(&self) -> bool {
        self.duration > 0.0 && self.t < self.duration
    }
    /// The blended (value, rate, acceleration) for the target (θd, θ̇d, θ̈d) at the current blend time; then
    /// advances the blend time by `dt`.
    pub fn apply(
        &mut self,
        target: (SVector<f64, N>, SVector<f64, N>, SVector<f64, N>),
        dt: f64,
    ) -> (SVector<f64, N>, SVector<f64, N>, SVector<f64, N>) {
        if !self.active() {
            return target;
        }
        let (q, qd, qdd) = target;
        let tau = (self.t / self.duration).clamp(0.0, 1.0);
        let t = self.duration;
        let w = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau));
        let wd = tau * tau * (30.0 + tau * (-60.0 + 30.0 * tau)) / t;
        let wdd = tau * (60.0 + tau * (-180.0 + 120.0 * tau)) / (t * t);
        let d = q - self.from;
        self.t += dt;
        (
            self.from + d * w,
            d * wd + qd * w,
            d * wdd + qd * (2.0 * wd) + qdd * w,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn target(t: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        (
            Vector3::new(t.sin(), 0.3 * (2.0 * t).cos(), 0.1 * t),
            Vector3::new(t.cos(), -0.6 * (2.0 * t).sin(), 0.1),
            Vector3::new(-t.sin(), -1.2 * (2.0 * t).cos(), 0.0),
        )
    }

    /// Starts at the given pose at rest relative to it, ends on the target, and the returned rate and
    /// acceleration are the time derivatives of the returned value (central differences).
    #[test]
    fn starts_at_pose_ends_on_target_with_exact_derivatives() {
        let dt = 1e-4;
        let t_blend = 0.5;
        let from = Vector3::new(0.4, -0.2, 0.1);
        let mut b = Blend::<3>::idle();
        b.start(from, t_blend);
        let n = (t_blend / dt) as usize + 200;
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            out.push(b.apply(target(k as f64 * dt), dt));
        }
        assert!((out[0].0 - from).norm() < 1e-15);
        assert!(
            out[0].1.norm() < 1e-15 && out[0].2.norm() < 1e-15,
            "starts at rest: {:?}",
            out[0]
        );
        let last = n - 1;
        assert!((out[last].0 - target(last as f64 * dt).0).norm() < 1e-15);
        assert!(!b.active());
        let end = (t_blend / dt).round() as usize;
        for k in 1..n - 1 {
            // the quintic's jerk jumps at τ = 1: the central difference of the rate straddling it is off by
            // ~dt·Δjerk; skip the two samples around the end of the blend
            if k.abs_diff(end) <= 2 {
                continue;
            }
            let v = (out[k + 1].0 - out[k - 1].0) / (2.0 * dt);
            let a = (out[k + 1].1 - out[k - 1].1) / (2.0 * dt);
            assert!(
                (v - out[k].1).norm() < 1e-6,
                "rate at {k}: {v} vs {}",
                out[k].1
            );
            assert!(
                (a - out[k].2).norm() < 1e-4,
                "acceleration at {k}: {a} vs {}",
                out[k].2
            );
        }
    }

    #[test]
    fn idle_and_zero_duration_pass_the_target_through() {
        let mut b = Blend::<3>::idle();
        assert_eq!(b.apply(target(1.0), 1e-3), target(1.0));
        b.start(Vector3::new(1.0, 1.0, 1.0), 0.0);
        assert_eq!(b.apply(target(1.0), 1e-3), target(1.0));
    }
}
