//! `continuum rod ...`: offline closed-loop simulation of the planar continuum backbone (paper 003): the
//! large-deflection rod of [`crate::sim::rod`] under the tension-coupled boundary damper of
//! [`crate::control::damper`] sampled at 1 kHz, run in-process as fast as it can. SI units, radians.
// The units in brackets (`[rad]`, `[m]`) are clap's help text, not links.
#![allow(rustdoc::broken_intra_doc_links)]

use crate::control::damper::{DamperConfig, DamperController, DamperGains};
use crate::sim::rod::{
    paper_coupled_gains, run_closed_loop, run_experiment, ExperimentConfig, RodSim, RodSimConfig,
};
use anyhow::Context;

/// Rod subcommands.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum RodCommand {
    /// Step response from the straight rod to θd → `{"tip_angle", "theta_d", "predicted_tip_angle" (Eq 26),
    /// "gains": {"kp","kd","kc","Kp","Kd","Jeff"}, "EI", "L"}`.
    Simulate {
        /// Tip-angle setpoint θd [rad].
        #[arg(long, allow_hyphen_values = true)]
        theta_d: f64,
        /// Simulated duration [s].
        #[arg(long, default_value_t = 5.0, allow_hyphen_values = true)]
        duration: f64,
        /// kp [N·m/rad] (motor torque per rad of tip error).
        #[arg(long, default_value_t = 0.15)]
        kp: f64,
        /// kd [N·m·s/rad] (motor torque per rad/s of tip rate).
        #[arg(long, default_value_t = 0.0)]
        kd: f64,
        /// kc [m] (motor torque per N of cable tension; kc·r/b ≲ 2 at 1 kHz).
        #[arg(long, default_value_t = 0.0)]
        kc: f64,
        /// Number of rod elements N.
        #[arg(long, default_value_t = 50)]
        elements: usize,
        /// Mass-proportional structural damping α [1/s] (0 = none).
        #[arg(long, default_value_t = 0.0)]
        damping: f64,
    },
    /// The paper's §IX staircase (4 × 22.5° up, 2 × 45° down), uncoupled (kc = kd = 0) and coupled
    /// (see `sim::rod::paper_coupled_gains`) → `{"uncoupled": run, "coupled": run}` with the time series
    /// (t, tip_angle, theta_d, tension, motor_torque) and per-step metrics; `--out FILE` writes it there
    /// (for `launch_scripts/plot_rod.py`) and prints only the metrics.
    Experiment {
        /// Seconds each setpoint is held.
        #[arg(long, default_value_t = 3.0)]
        hold: f64,
        /// kp [N·m/rad], the same in both runs.
        #[arg(long, default_value_t = 0.15)]
        kp: f64,
        /// Number of rod elements N.
        #[arg(long, default_value_t = 30)]
        elements: usize,
        /// Write the full JSON here.
        #[arg(long)]
        out: Option<std::path::PathBuf>,
    },
}

/// Run a subcommand and return its JSON value (also used by [`run`]).
pub fn evaluate(cmd: &RodCommand) -> anyhow::Result<serde_json::Value> {
    let (theta_d, duration, kp, kd, kc, elements, damping) = match cmd {
        RodCommand::Simulate {
            theta_d,
            duration,
            kp,
            kd,
            kc,
            elements,
            damping,
        } => (*theta_d, *duration, *kp, *kd, *kc, *elements, *damping),
        RodCommand::Experiment {
            hold,
            kp,
            elements,
            out,
        } => return experiment(*hold, *kp, *elements, out.as_deref()),
    };
    if !theta_d.is_finite() {
        return Err(super::UsageError::new("--theta-d", "must be finite").into());
    }
    if !(duration.is_finite() && duration > 0.0 && duration <= 1e4) {
        return Err(super::UsageError::new("--duration", "must be in (0, 1e4] s").into());
    }
    let cfg = RodSimConfig {
        elements,
        structural_damping: damping,
        ..Default::default()
    };
    let mut sim = RodSim::new(cfg).context("rod configuration")?;
    let mut ctrl = DamperController::new(DamperConfig {
        gains: DamperGains { kp, kd, kc },
        drive: cfg.drive,
        torque_limit: 0.1,
        tension_filter_hz: 5.0,
        period: 1e-3,
    })
    .context("controller configuration")?;
    run_closed_loop(&mut sim, &mut ctrl, 1e-3, duration, |_| theta_d, |_| {})
        .context("simulation")?;
    let e = ctrl.effective_gains();
    let (ei, l) = (cfg.rod.ei(), cfg.rod.length);
    Ok(serde_json::json!({
        "tip_angle": sim.tip().angle,
        "theta_d": theta_d,
        "predicted_tip_angle": theta_d + e.steady_state_error(theta_d, l, ei),
        "gains": {"kp": e.kp, "kd": e.kd, "kc": e.kc, "Kp": e.kp_eff, "Kd": e.kd_eff, "Jeff": e.jeff},
        "EI": ei,
        "L": l,
        "tension": sim.tip().tension,
        "simulated_time": sim.time(),
    }))
}

fn experiment(
    hold: f64,
    kp: f64,
    elements: usize,
    out: Option<&std::path::Path>,
) -> anyhow::Result<serde_json::Value> {
    if !(hold.is_finite() && hold > 0.0 && hold <= 100.0) {
        return Err(super::UsageError::new("--hold", "must be in (0, 100] s").into());
    }
    let d = RodSimConfig::default().drive;
    let un = ExperimentConfig::paper(
        DamperGains {
            kp,
            kd: 0.0,
            kc: 0.0,
        },
        elements,
        hold,
    );
    let co = ExperimentConfig::paper(paper_coupled_gains(kp, &d), elements, hold);
    let a = run_experiment(&un).context("uncoupled run")?;
    let b = run_experiment(&co).context("coupled run")?;
    let full = serde_json::json!({"uncoupled": a, "coupled": b});
    if let Some(path) = out {
        std::fs::write(path, full.to_string())
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(serde_json::json!({
            "uncoupled": {"gains": a.gains, "steps": a.steps},
            "coupled": {"gains": b.gains, "steps": b.steps},
            "out": path.display().to_string(),
        }))
    } else {
        Ok(full)
    }
}

/// Run a subcommand, printing JSON (`json = true`) or human-readable text.
pub fn run(cmd: &RodCommand, json: bool) -> anyhow::Result<()> {
    let v = evaluate(cmd)?;
    if json || matches!(cmd, RodCommand::Experiment { .. }) {
        println!("{v}");
        return Ok(());
    }
    let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let g = |k: &str| v["gains"][k].as_f64().unwrap_or(f64::NAN);
    println!(
        "tip angle after {:.3} s: {:.6} rad (setpoint {:.6} rad, Eq 26 steady state {:.6} rad)\n\
         tension F: {:.4} N\n\
         gains: kp {:.4} N·m/rad, kd {:.4e} N·m·s/rad, kc {:.4e} m → Kp {:.4} N·m/rad, Kd {:.4e} N·m·s/rad, Jeff {:.4e} kg·m²\n\
         EI {:.4} N·m², L {:.3} m",
        f("simulated_time"),
        f("tip_angle"),
        f("theta_d"),
        f("predicted_tip_angle"),
        f("tension"),
        g("kp"),
        g("kd"),
        g("kc"),
        g("Kp"),
        g("Kd"),
        g("Jeff"),
        f("EI"),
        f("L")
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(subcommand)]
        cmd: RodCommand,
    }

    #[test]
    fn simulate_reaches_eq26_and_reports_gains() {
        let cli = Cli::try_parse_from([
            "rod",
            "simulate",
            "--theta-d",
            "0.5",
            "--duration",
            "4",
            "--elements",
            "20",
            "--damping",
            "5",
        ])
        .unwrap();
        let v = evaluate(&cli.cmd).unwrap();
        let tip = v["tip_angle"].as_f64().unwrap();
        let pred = v["predicted_tip_angle"].as_f64().unwrap();
        assert!(
            (tip - pred).abs() < 0.01 * (0.5 - pred).abs(),
            "{tip} vs {pred}"
        );
        for k in ["kp", "kd", "kc", "Kp", "Kd", "Jeff"] {
            assert!(v["gains"][k].is_number(), "{k}");
        }
        assert!(v["EI"].is_number() && v["L"].is_number());
    }

    #[test]
    fn bad_duration_is_a_usage_error() {
        let cli = Cli::try_parse_from(["rod", "simulate", "--theta-d", "0.5", "--duration", "-1"])
            .unwrap();
        let e = evaluate(&cli.cmd).unwrap_err();
        assert!(e.downcast_ref::<crate::cli::UsageError>().is_some());
    }
}
