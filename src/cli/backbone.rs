//! `continuum backbone ...` and `continuum tunnel ...`: offline backbone curves (paper 000 Eq 20-21, paper 002 §2.1),
//! fitting of a planar variable-geometry truss (paper 000 §2.3.2) and tunnel slithering (paper 001 §4). Planar base
//! frame of DESIGN.md (home direction +x, angles CCW), lengths in backbone lengths (a 1 m robot: metres).
//! `--param helix` is the spatial arc ([`Helix`]): 3-D points, module frames as position + unit quaternion, and
//! the 6n leg lengths of the Stewart modules ([`StewartConfig::legs`]).

use crate::model::backbone::arc::Arc;
use crate::model::backbone::bessel::Bessel;
use crate::model::backbone::fit::truss_leg_lengths;
use crate::model::backbone::helix::Helix;
use crate::model::backbone::spatial::SpatialFrame;
use crate::model::backbone::tunnel::{Tunnel, TunnelConfig};
use crate::model::backbone::{DlsOptions, Frame2, PlanarBackbone, Vec2};
use crate::model::dynamics::spatial::StewartConfig;
use anyhow::{bail, Context};
use nalgebra::{SVector, Vector3, Vector4};
use serde_json::json;

/// A parametrization: two planar ones and the spatial helix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Param {
    /// θ = a1·s, l = a2 (extensible constant curvature, paper 000 Eq 20-21).
    Arc,
    /// κ = a1·2π cos 2πs + a2·2π sin 2πs, inextensible (paper 002 §2.1).
    Bessel,
    /// The spatial arc: constant body twist ((1 + e) e1, ω), coefficients w1,w2,w3,e (rad per unit s, stretch).
    Helix,
}

/// Backbone subcommands.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum BackboneCommand {
    /// Curve points, module-boundary frames and truss leg lengths →
    /// `{"points": [[x, y]], "module_frames": [[x, y, θ]], "leg_lengths": [3n]}`; for `--param helix`
    /// `{"points": [[x, y, z]], "module_frames": [{"position": [x, y, z], "orientation": [qx, qy, qz, qw]}],
    /// "leg_lengths": [6n]}` (unit quaternion from the body frame, tangent e1, to the base frame; Stewart legs).
    Shape {
        /// Parametrization.
        #[arg(long, value_enum)]
        param: Param,
        /// Coefficients c1,c2 (planar) or w1,w2,w3,e (helix).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        coeffs: Vec<f64>,
        /// Number of modules n (frames at s = i/n, i = 0..n).
        #[arg(long, default_value_t = 10)]
        modules: usize,
        /// Face width w of the truss modules (same length unit; planar).
        #[arg(long, default_value_t = 0.1)]
        width: f64,
        /// Stewart base and top hexagon radius r (helix).
        #[arg(long, default_value_t = 0.05)]
        radius: f64,
        /// Number of curve points (s = j/(k−1)).
        #[arg(long, default_value_t = 51)]
        samples: usize,
    },
    /// Inverse kinematics to a tip position → `{"coeffs": [c1, c2]}` (helix: `[w1, w2, w3, e]`, the damped
    /// least-squares solution nearest the straight backbone, or with `--direction` the helix with that tip tangent).
    Ik {
        /// Parametrization.
        #[arg(long, value_enum)]
        param: Param,
        /// Tip position x,y (planar) or x,y,z (helix).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        tip: Vec<f64>,
        /// Helix only: tip tangent direction dx,dy,dz (any length > 0).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        direction: Option<Vec<f64>>,
    },
}

/// Tunnel subcommands.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum TunnelCommand {
    /// The backbone for exterior length s1 in the paper's tunnel of three semicircles of radius L/π with its
    /// entrance at distance h → `{"a": a, "points": [[x, y]]}`.
    Shape {
        /// Entrance distance h along the base axis.
        #[arg(long)]
        h: f64,
        /// Length L of each semicircle.
        #[arg(long = "L", default_value_t = 0.2)]
        l: f64,
        /// Exterior length s1 (h < s1 ≤ 1).
        #[arg(long)]
        s1: f64,
        /// Number of curve points.
        #[arg(long, default_value_t = 101)]
        samples: usize,
    },
}

fn fixed<const D: usize>(name: &str, v: &[f64]) -> anyhow::Result<SVector<f64, D>> {
    if v.len() != D || !v.iter().all(|x| x.is_finite()) {
        bail!("--{name} needs {D} finite comma-separated values, got {v:?}");
    }
    Ok(SVector::<f64, D>::from_column_slice(v))
}

fn two(name: &str, v: &[f64]) -> anyhow::Result<SVector<f64, 2>> {
    fixed::<2>(name, v)
}

/// The helix shape (module docs).
fn helix_shape_json(
    a: &Vector4<f64>,
    modules: usize,
    radius: f64,
    samples: usize,
) -> anyhow::Result<serde_json::Value> {
    if modules == 0 || modules > 100_000 {
        bail!("--modules = {modules} is outside the allowed range [1, 100000]");
    }
    let stewart = StewartConfig {
        base_radius: radius,
        top_radius: radius,
        ..StewartConfig::default()
    };
    stewart.validate().context("--radius")?;
    let samples = samples.clamp(2, 100_000);
    let h = Helix::new();
    h.validate(a).context("coefficients")?;
    let points: Vec<[f64; 3]> = (0..samples)
        .map(|j| {
            let p = h.point(j as f64 / (samples - 1) as f64, a);
            [p.x, p.y, p.z]
        })
        .collect();
    let mut frames = vec![SpatialFrame::identity(); modules + 1];
    h.module_frames(a, &mut frames).context("module frames")?;
    let mut legs = Vec::with_capacity(6 * modules);
    for w in frames.windows(2) {
        legs.extend(stewart.legs(&w[0], &w[1]).iter().map(|(v, _)| v.norm()));
    }
    let frames_json: Vec<_> = frames
        .iter()
        .map(|f| {
            let q = f.isometry().rotation;
            json!({
                "position": [f.position.x, f.position.y, f.position.z],
                "orientation": [q.i, q.j, q.k, q.w],
            })
        })
        .collect();
    Ok(json!({ "points": points, "module_frames": frames_json, "leg_lengths": legs }))
}

fn shape_json<B: PlanarBackbone<2>>(
    b: &B,
    a: &SVector<f64, 2>,
    modules: usize,
    width: f64,
    samples: usize,
) -> anyhow::Result<serde_json::Value> {
    if modules == 0 || modules > 100_000 {
        bail!("--modules = {modules} is outside the allowed range [1, 100000]");
    }
    if !(width.is_finite() && width > 0.0) {
        bail!("--width = {width} must be a positive length");
    }
    let samples = samples.clamp(2, 100_000);
    b.validate(a).context("coefficients")?;
    let points: Vec<[f64; 2]> = (0..samples)
        .map(|j| {
            let p = b.point(j as f64 / (samples - 1) as f64, a);
            [p.x, p.y]
        })
        .collect();
    let mut frames = vec![
        Frame2 {
            position: Vec2::zeros(),
            theta: 0.0
        };
        modules + 1
    ];
    b.module_frames(a, &mut frames).context("module frames")?;
    let iso: Vec<_> = frames.iter().map(|f| f.isometry()).collect();
    let mut legs = vec![0.0; 3 * modules];
    truss_leg_lengths(&iso, width, &mut legs).context("truss leg lengths")?;
    Ok(json!({
        "points": points,
        "module_frames": frames.iter().map(|f| [f.position.x, f.position.y, f.theta]).collect::<Vec<_>>(),
        "leg_lengths": legs,
    }))
}

/// Compute a backbone subcommand's JSON value.
pub fn evaluate(cmd: &BackboneCommand) -> anyhow::Result<serde_json::Value> {
    match cmd {
        BackboneCommand::Shape {
            param,
            coeffs,
            modules,
            width,
            radius,
            samples,
        } => match param {
            Param::Helix => {
                helix_shape_json(&fixed::<4>("coeffs", coeffs)?, *modules, *radius, *samples)
            }
            Param::Arc => shape_json(
                &Arc::new(),
                &two("coeffs", coeffs)?,
                *modules,
                *width,
                *samples,
            ),
            Param::Bessel => shape_json(
                &Bessel::new(),
                &two("coeffs", coeffs)?,
                *modules,
                *width,
                *samples,
            ),
        },
        BackboneCommand::Ik {
            param,
            tip,
            direction,
        } => {
            if *param == Param::Helix {
                let t: Vector3<f64> = fixed::<3>("tip", tip)?;
                let z = Vector4::<f64>::zeros();
                let opts = DlsOptions::default();
                let sol = match direction {
                    None => Helix::new().ik_tip(&t, &z, &z, &opts)?,
                    Some(d) => {
                        let d: Vector3<f64> = fixed::<3>("direction", d)?;
                        // start from the DLS solution for the position alone
                        let start = Helix::new().ik_tip(&t, &z, &z, &opts)?.coeffs;
                        Helix::new().ik_tip_direction(&t, &d, &start, &opts)?
                    }
                };
                let c = sol.coeffs;
                return Ok(json!({ "coeffs": [c[0], c[1], c[2], c[3]], "residual": sol.residual }));
            }
            if direction.is_some() {
                bail!("--direction is only available for --param helix");
            }
            let t = two("tip", tip)?;
            let c = match param {
                Param::Arc => Arc::new().ik_tip(&t)?,
                Param::Bessel => Bessel::new().ik_tip(&t)?,
                Param::Helix => unreachable!("handled above"),
            };
            Ok(json!({ "coeffs": [c[0], c[1]] }))
        }
    }
}

/// Compute a tunnel subcommand's JSON value.
pub fn evaluate_tunnel(cmd: &TunnelCommand) -> anyhow::Result<serde_json::Value> {
    match cmd {
        TunnelCommand::Shape { h, l, s1, samples } => {
            let tunnel = Tunnel::new(&TunnelConfig::paper_example(*h, *l))?;
            let fig = tunnel.figure(&[*s1], (*samples).clamp(2, 100_000))?;
            let c = &fig.curves[0];
            Ok(json!({ "a": c.a, "s1": c.s1, "points": c.points }))
        }
    }
}

fn print(v: &serde_json::Value, json: bool) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string(v)?);
    } else {
        println!("{}", serde_json::to_string_pretty(v)?);
    }
    Ok(())
}

/// Run `continuum backbone ...`.
pub fn run(cmd: &BackboneCommand, json: bool) -> anyhow::Result<()> {
    print(&evaluate(cmd)?, json)
}

/// Run `continuum tunnel ...`.
pub fn run_tunnel(cmd: &TunnelCommand, json: bool) -> anyhow::Result<()> {
    print(&evaluate_tunnel(cmd)?, json)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The CLI's arc shape: closed-form tip a2/a1·(sin a1, 1 − cos a1) in our axes, legs of a constant-curvature
    /// truss all equal per kind, and IK of that tip gives the coefficients back.
    #[test]
    fn arc_shape_and_ik_round_trip() {
        let (a1, a2) = (1.2, 1.1);
        let v = evaluate(&BackboneCommand::Shape {
            param: Param::Arc,
            coeffs: vec![a1, a2],
            modules: 8,
            width: 0.05,
            radius: 0.05,
            samples: 11,
        })
        .unwrap();
        let pts = v["points"].as_array().unwrap();
        let tip = pts.last().unwrap();
        let (x, y) = (tip[0].as_f64().unwrap(), tip[1].as_f64().unwrap());
        assert!(
            (x - a2 / a1 * a1.sin()).abs() < 1e-12
                && (y - a2 / a1 * (1.0 - a1.cos())).abs() < 1e-12
        );
        let legs: Vec<f64> = v["leg_lengths"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| l.as_f64().unwrap())
            .collect();
        assert_eq!(legs.len(), 24);
        for k in 0..3 {
            for i in 1..8 {
                assert!(
                    (legs[3 * i + k] - legs[k]).abs() < 1e-12,
                    "constant curvature: equal legs of kind {k}"
                );
            }
        }
        let ik = evaluate(&BackboneCommand::Ik {
            param: Param::Arc,
            tip: vec![x, y],
            direction: None,
        })
        .unwrap();
        let c = ik["coeffs"].as_array().unwrap();
        assert!(
            (c[0].as_f64().unwrap() - a1).abs() < 1e-10
                && (c[1].as_f64().unwrap() - a2).abs() < 1e-10
        );
    }

    /// The CLI's helix shape: tip = the closed form, unit quaternions that rotate e1 onto the curve's tangent (central
    /// differences of the printed points), equal legs per kind (congruent modules), and IK with the tip direction
    /// gives the coefficients back.
    #[test]
    fn helix_shape_and_ik_round_trip() {
        let a = Vector4::new(0.7, -1.1, 2.3, 0.15);
        let (n, k) = (8, 801);
        let v = evaluate(&BackboneCommand::Shape {
            param: Param::Helix,
            coeffs: a.iter().copied().collect(),
            modules: n,
            width: 0.1,
            radius: 0.05,
            samples: k,
        })
        .unwrap();
        let f = |x: &serde_json::Value| -> Vec<f64> {
            x.as_array()
                .unwrap()
                .iter()
                .map(|y| y.as_f64().unwrap())
                .collect()
        };
        let pts: Vec<Vec<f64>> = v["points"].as_array().unwrap().iter().map(f).collect();
        let tip = Helix::new().tip(&a);
        assert!((Vector3::from_column_slice(&pts[k - 1]) - tip).norm() < 1e-14);
        let frames = v["module_frames"].as_array().unwrap();
        assert_eq!(frames.len(), n + 1);
        for (i, fr) in frames.iter().enumerate().skip(1).take(n - 1) {
            let q = f(&fr["orientation"]);
            let uq = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                q[3], q[0], q[1], q[2],
            ));
            assert!((q.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-14);
            let j = i * (k - 1) / n;
            let d = (Vector3::from_column_slice(&pts[j + 1])
                - Vector3::from_column_slice(&pts[j - 1]))
                * ((k - 1) as f64 / 2.0);
            let t = uq * Vector3::x();
            assert!((d / d.norm() - t).norm() < 1e-5, "frame {i}");
            assert!(
                (Vector3::from_column_slice(&f(&fr["position"]))
                    - Vector3::from_column_slice(&pts[j]))
                .norm()
                    < 1e-14
            );
        }
        let legs = f(&v["leg_lengths"]);
        assert_eq!(legs.len(), 6 * n);
        for i in 1..n {
            for q in 0..6 {
                assert!(
                    (legs[6 * i + q] - legs[q]).abs() < 1e-12,
                    "congruent modules"
                );
            }
        }
        let tangent = Helix::new().frame(1.0, &a).rotation.column(0).into_owned();
        let ik = evaluate(&BackboneCommand::Ik {
            param: Param::Helix,
            tip: tip.iter().copied().collect(),
            direction: Some(tangent.iter().copied().collect()),
        })
        .unwrap();
        let c = f(&ik["coeffs"]);
        assert!((Vector4::from_column_slice(&c) - a).amax() < 1e-8, "{c:?}");
        let ik = evaluate(&BackboneCommand::Ik {
            param: Param::Helix,
            tip: vec![0.3, 0.4, -0.5],
            direction: None,
        })
        .unwrap();
        let c = Vector4::from_column_slice(&f(&ik["coeffs"]));
        assert!((Helix::new().tip(&c) - Vector3::new(0.3, 0.4, -0.5)).norm() < 1e-11);
    }

    #[test]
    fn bad_arguments_and_unreachable_targets_are_errors() {
        assert!(evaluate(&BackboneCommand::Ik {
            param: Param::Bessel,
            tip: vec![1.3, 0.0],
            direction: None,
        })
        .is_err());
        assert!(evaluate(&BackboneCommand::Ik {
            param: Param::Arc,
            tip: vec![1.0],
            direction: None,
        })
        .is_err());
        assert!(evaluate(&BackboneCommand::Ik {
            param: Param::Helix,
            tip: vec![0.5, 0.2],
            direction: None,
        })
        .is_err());
        assert!(evaluate_tunnel(&TunnelCommand::Shape {
            h: 0.5,
            l: 0.2,
            s1: 0.45,
            samples: 10
        })
        .is_err());
        let t = evaluate_tunnel(&TunnelCommand::Shape {
            h: 0.4,
            l: 0.2,
            s1: 0.68,
            samples: 21,
        })
        .unwrap();
        let last = t["points"].as_array().unwrap().last().unwrap().clone();
        assert!(t["a"].as_f64().unwrap().is_finite() && last[0].as_f64().unwrap().is_finite());
    }
}
