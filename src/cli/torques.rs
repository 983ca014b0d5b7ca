//! `continuum torques`: offline continuum cut wrenches and truss member forces of a backbone setpoint (paper 000
//! Eq 27-31, 42-47; [`crate::model::dynamics`]). Planar base frame of DESIGN.md, SI units; the cut wrench is what
//! the proximal part exerts on everything distal of cut i (s = i/n), moment about x(i/n); member forces are
//! positive in compression, DESIGN.md leg numbering.

use anyhow::Context;
use nalgebra::SVector;
use serde_json::json;

use super::backbone::Param;
use super::UsageError;
use crate::model::backbone::arc::Arc;
use crate::model::backbone::bessel::Bessel;
use crate::model::backbone::Vec2;
use crate::model::dynamics::{DynamicsConfig, MassModel, Payload, PlanarDynamics, TrussConfig};

/// How the cut wrenches are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Method {
    /// Closed form (arc only) — the default for arc.
    ClosedForm,
    /// Gauss–Legendre quadrature (any parametrization) — the default for bessel.
    Quadrature,
    /// The Newton–Euler reference: n rigid plates at the module frames.
    NewtonEuler,
}

/// Arguments of `continuum torques`.
#[derive(Debug, Clone, clap::Args)]
#[command(
    after_help = "Example:\n  continuum torques --param arc --coeffs 1.2,1.0 --rates 0.5,0 --accels 1,0 \
    --modules 10 --density 2 --json\n→ {\"force\": [[Fx, Fy] per cut i = 0..n−1], \"moment\": [M per cut], \
    \"member_forces\": [3n], \"singular_cuts\": [i...]}"
)]
pub struct TorquesArgs {
    /// Parametrization.
    #[arg(long, value_enum)]
    pub param: Param,
    /// Coefficients a1,a2 (arc: bending angle rad, stretch > 0).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub coeffs: Vec<f64>,
    /// Coefficient rates ȧ1,ȧ2 (per second).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub rates: Vec<f64>,
    /// Coefficient accelerations ä1,ä2 (per second²).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub accels: Vec<f64>,
    /// Number of modules n (1..=100000).
    #[arg(long, default_value_t = 10)]
    pub modules: usize,
    /// Uniform mass density ρ per unit curve parameter (kg; total mass), ≥ 0.
    #[arg(long, allow_hyphen_values = true)]
    pub density: f64,
    /// Gravity gx,gy (m/s²).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, default_values_t = [0.0, -9.81])]
    pub gravity: Vec<f64>,
    /// Truss face width w (m), > 0.
    #[arg(long, default_value_t = 0.1, allow_hyphen_values = true)]
    pub width: f64,
    /// Tip payload mass (kg), ≥ 0.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub payload: f64,
    /// Method (default: closed-form for arc, quadrature otherwise).
    #[arg(long, value_enum)]
    pub method: Option<Method>,
}

fn two(arg: &str, v: &[f64]) -> Result<SVector<f64, 2>, UsageError> {
    if v.len() != 2 || !v.iter().all(|x| x.is_finite()) {
        return Err(UsageError::new(
            arg,
            format!("needs 2 finite comma-separated values, got {v:?}"),
        ));
    }
    Ok(SVector::<f64, 2>::new(v[0], v[1]))
}

/// Computes the JSON value of `continuum torques`.
pub fn evaluate(args: &TorquesArgs) -> anyhow::Result<serde_json::Value> {
    let a = two("--coeffs", &args.coeffs)?;
    let ad = two("--rates", &args.rates)?;
    let add = two("--accels", &args.accels)?;
    let g = two("--gravity", &args.gravity)?;
    if !(1..=100_000).contains(&args.modules) {
        return Err(UsageError::new(
            "--modules",
            format!("{} is outside the allowed range [1, 100000]", args.modules),
        )
        .into());
    }
    if !(args.density.is_finite() && args.density >= 0.0) {
        return Err(UsageError::new(
            "--density",
            format!(
                "{} is outside the allowed range [0, inf) kg per unit s",
                args.density
            ),
        )
        .into());
    }
    if !(args.width.is_finite() && args.width > 0.0) {
        return Err(UsageError::new(
            "--width",
            format!("{} is outside the allowed range (0, inf) m", args.width),
        )
        .into());
    }
    if !(args.payload.is_finite() && args.payload >= 0.0) {
        return Err(UsageError::new(
            "--payload",
            format!("{} is outside the allowed range [0, inf) kg", args.payload),
        )
        .into());
    }
    if args.param == Param::Arc && (a[1].is_nan() || a[1] <= 0.0) {
        return Err(UsageError::new(
            "--coeffs",
            format!(
                "arc stretch a2 = {} is outside the allowed range (0, inf)",
                a[1]
            ),
        )
        .into());
    }
    let mut mass = MassModel::uniform(args.density, Vec2::new(g[0], g[1]))?;
    mass.payload = Payload {
        mass: args.payload,
        inertia: 0.0,
    };
    let mut cfg = DynamicsConfig::new(args.modules, mass);
    cfg.truss = TrussConfig {
        width: args.width,
        ..TrussConfig::default()
    };
    let mut d = PlanarDynamics::new(cfg)?;
    let method = args.method.unwrap_or(match args.param {
        Param::Arc => Method::ClosedForm,
        Param::Bessel => Method::Quadrature,
    });
    match (args.param, method) {
        (Param::Arc, Method::ClosedForm) => d.compute_arc(&Arc::new(), &a, &ad, &add),
        (Param::Arc, Method::Quadrature) => d.compute(&Arc::new(), &a, &ad, &add),
        (Param::Arc, Method::NewtonEuler) => d.compute_newton_euler(&Arc::new(), &a, &ad, &add),
        (Param::Bessel, Method::Quadrature) => d.compute(&Bessel::new(), &a, &ad, &add),
        (Param::Bessel, Method::NewtonEuler) => {
            d.compute_newton_euler(&Bessel::new(), &a, &ad, &add)
        }
        (Param::Bessel, Method::ClosedForm) => {
            return Err(UsageError::new(
                "--method",
                "closed-form is only available for --param arc (allowed: quadrature, newton-euler)",
            )
            .into())
        }
    }
    .context("continuum dynamics")?;
    let cuts = d.wrenches();
    Ok(json!({
        "force": cuts.iter().map(|c| [c.force.x, c.force.y]).collect::<Vec<_>>(),
        "moment": cuts.iter().map(|c| c.moment).collect::<Vec<_>>(),
        "member_forces": d.member_forces(),
        "singular_cuts": d.status().iter().enumerate().filter(|(_, s)| s.singular).map(|(i, _)| i).collect::<Vec<_>>(),
        "saturated_cuts": d.status().iter().enumerate().filter(|(_, s)| s.saturated).map(|(i, _)| i).collect::<Vec<_>>(),
    }))
}

/// Run `continuum torques`.
pub fn run(args: &TorquesArgs, json: bool) -> anyhow::Result<()> {
    let v = evaluate(args)?;
    if json {
        println!("{}", serde_json::to_string(&v)?);
    } else {
        println!("{}", serde_json::to_string_pretty(&v)?);
    }
    Ok(())
}
