//! `continuum shoulder ...`: offline kinematics and statics of the hydraulic shoulder (paper 004),
//! default geometry (papers README). Angles in rad (R = Rx·Ry·Rz), lengths in m, torques in N·m,
//! forces in N (positive in compression).
// The units in brackets (`[rad]`, `[m]`) are clap's help text, not links.
#![allow(rustdoc::broken_intra_doc_links)]

use crate::math::{Vec3, Vec4};
use crate::model::shoulder::{
    distribute_forces, forward_kinematics, jacobian, leg_lengths, FkOptions, ShoulderModel,
};
use anyhow::{bail, Context};

/// Shoulder subcommands.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum ShoulderCommand {
    /// Inverse kinematics: leg lengths l(θ) [m] (Eq 4-7) → `{"lengths": [4]}`.
    Ik {
        /// Orientation θx,θy,θz [rad].
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        angles: Vec<f64>,
    },
    /// Forward kinematics from four leg lengths (Gauss–Newton from θ = 0) → `{"angles": [3], "residual": r}`.
    Fk {
        /// Leg lengths l1,l2,l3,l4 [m].
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        lengths: Vec<f64>,
    },
    /// Leg Jacobian ∂l_i/∂θ_j [m/rad] (Eq 8) → `{"jacobian": 4 rows of 3}`.
    Jacobian {
        /// Orientation θx,θy,θz [rad].
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        angles: Vec<f64>,
    },
    /// Minimum-norm leg forces solving Jᵀ f = τ (Eq 16) → `{"forces": [4]}`.
    Forces {
        /// Orientation θx,θy,θz [rad].
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        angles: Vec<f64>,
        /// Generalized torque τx,τy,τz [N·m].
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        torque: Vec<f64>,
    },
}

fn vec3(name: &str, v: &[f64]) -> anyhow::Result<Vec3> {
    if v.len() != 3 || !v.iter().all(|x| x.is_finite()) {
        bail!("--{name} needs 3 finite comma-separated values, got {v:?}");
    }
    Ok(Vec3::new(v[0], v[1], v[2]))
}

fn vec4(name: &str, v: &[f64]) -> anyhow::Result<Vec4> {
    if v.len() != 4 || !v.iter().all(|x| x.is_finite()) {
        bail!("--{name} needs 4 finite comma-separated values, got {v:?}");
    }
    Ok(Vec4::new(v[0], v[1], v[2], v[3]))
}

/// Compute a subcommand and return its JSON value (also used by [`run`]).
pub fn evaluate(cmd: &ShoulderCommand) -> anyhow::Result<serde_json::Value> {
    let m = ShoulderModel::default();
    Ok(match cmd {
        ShoulderCommand::Ik { angles } => {
            let l = leg_lengths(&m, &vec3("angles", angles)?);
            serde_json::json!({ "lengths": l.as_slice() })
        }
        ShoulderCommand::Fk { lengths } => {
            let l = vec4("lengths", lengths)?;
            let s = forward_kinematics(&m, &l, &Vec3::zeros(), &FkOptions::default())
                .context("forward kinematics")?;
            serde_json::json!({ "angles": s.angles.as_slice(), "residual": s.residual })
        }
        ShoulderCommand::Jacobian { angles } => {
            let j = jacobian(&m, &vec3("angles", angles)?);
            let rows: Vec<[f64; 3]> = (0..4).map(|i| [j[(i, 0)], j[(i, 1)], j[(i, 2)]]).collect();
            serde_json::json!({ "jacobian": rows })
        }
        ShoulderCommand::Forces { angles, torque } => {
            let j = jacobian(&m, &vec3("angles", angles)?);
            let f = distribute_forces(&j, &vec3("torque", torque)?, &Vec4::zeros())
                .context("force distribution")?;
            serde_json::json!({ "forces": f.as_slice() })
        }
    })
}

/// Run a subcommand, printing JSON (`json = true`) or human-readable text.
pub fn run(cmd: &ShoulderCommand, json: bool) -> anyhow::Result<()> {
    let v = evaluate(cmd)?;
    if json {
        println!("{v}");
        return Ok(());
    }
    let list = |key: &str| {
        v[key]
            .as_array()
            .map(|a| {
                a.iter()
                    .map(|x| format!("{:.9}", x.as_f64().unwrap_or(f64::NAN)))
                    .collect::<Vec<_>>()
                    .join(", ")
            })
            .unwrap_or_default()
    };
    match cmd {
        ShoulderCommand::Ik { .. } => println!("leg lengths [m]: {}", list("lengths")),
        ShoulderCommand::Fk { .. } => println!(
            "angles [rad]: {}\nresidual [m]: {:e}",
            list("angles"),
            v["residual"].as_f64().unwrap_or(f64::NAN)
        ),
        ShoulderCommand::Jacobian { .. } => {
            println!("dl_i/dtheta_j [m/rad]:");
            for row in v["jacobian"].as_array().into_iter().flatten() {
                let r: Vec<String> = row
                    .as_array()
                    .into_iter()
                    .flatten()
                    .map(|x| format!("{:>13.9}", x.as_f64().unwrap_or(f64::NAN)))
                    .collect();
                println!("  {}", r.join(" "));
            }
        }
        ShoulderCommand::Forces { .. } => {
            println!("leg forces [N] (compression > 0): {}", list("forces"))
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(subcommand)]
        cmd: ShoulderCommand,
    }

    fn eval(args: &[&str]) -> serde_json::Value {
        let cli =
            Cli::try_parse_from(std::iter::once("shoulder").chain(args.iter().copied())).unwrap();
        evaluate(&cli.cmd).unwrap()
    }

    #[test]
    fn ik_then_fk_round_trip_through_cli() {
        let v = eval(&["ik", "--angles", "-0.1,0.2,-0.3"]);
        let l: Vec<String> = v["lengths"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.to_string())
            .collect();
        assert_eq!(l.len(), 4);
        let joined = l.join(",");
        let v = eval(&["fk", "--lengths", &joined]);
        let a: Vec<f64> = v["angles"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert!(
            (a[0] + 0.1).abs() < 1e-10 && (a[1] - 0.2).abs() < 1e-10 && (a[2] + 0.3).abs() < 1e-10
        );
        assert!(v["residual"].as_f64().unwrap() < 1e-10);
    }

    #[test]
    fn forces_and_jacobian_are_consistent() {
        let j = eval(&["jacobian", "--angles", "0.1,0,0.2"]);
        let f = eval(&["forces", "--angles", "0.1,0,0.2", "--torque", "1,-2,0.5"]);
        let rows = j["jacobian"].as_array().unwrap();
        assert_eq!(rows.len(), 4);
        let f: Vec<f64> = f["forces"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let tau = [1.0, -2.0, 0.5];
        for (c, t) in tau.iter().enumerate() {
            let s: f64 = (0..4).map(|i| rows[i][c].as_f64().unwrap() * f[i]).sum();
            assert!((s - t).abs() < 1e-9);
        }
    }

    #[test]
    fn bad_arity_is_an_error() {
        let cli = Cli::try_parse_from(["shoulder", "ik", "--angles", "0.1,0.2"]).unwrap();
        assert!(evaluate(&cli.cmd)
            .unwrap_err()
            .to_string()
            .contains("3 finite"));
    }
}
