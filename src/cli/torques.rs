//! `continuum torques`: offline continuum cut wrenches and actuator forces of a backbone setpoint (paper 000
//! Eq 27-31, 42-47; paper 002 §2.3.2 for the helix; [`crate::model::dynamics`]). Base frame of DESIGN.md, SI units;
//! the cut wrench is what the proximal part exerts on everything distal of cut i (s = i/n), moment about x(i/n);
//! member forces are positive in compression: 3n planar truss legs (DESIGN.md numbering) or, for `--param helix`,
//! 6n Stewart legs (six per module, numbering of [`crate::model::dynamics::spatial`]).

use anyhow::Context;
use nalgebra::{SVector, Vector3};
use serde_json::json;

use super::backbone::Param;
use super::UsageError;
use crate::model::backbone::arc::Arc;
use crate::model::backbone::bessel::Bessel;
use crate::model::backbone::helix::Helix;
use crate::model::backbone::modal::ModeFamily;
use crate::model::backbone::spatial::SpatialModal;
use crate::model::backbone::{Quadrature, Vec2};
use crate::model::dynamics::helix::{HelixDynamics, HelixDynamicsConfig};
use crate::model::dynamics::spatial::{
    SpatialDynamics, SpatialDynamicsConfig, SpatialMassModel, StewartConfig,
};
use crate::model::dynamics::{
    CutStatus, Density, DynamicsConfig, MassModel, Payload, PlanarDynamics, TrussConfig,
};

/// How the cut wrenches are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Method {
    /// Closed form (arc and helix) — their default.
    ClosedForm,
    /// Gauss–Legendre quadrature (any parametrization) — the default for bessel.
    Quadrature,
    /// The Newton–Euler reference: n rigid plates at the module frames (point masses for the helix).
    NewtonEuler,
}

/// Arguments of `continuum torques`.
#[derive(Debug, Clone, clap::Args)]
#[command(
    after_help = "Examples:\n  continuum torques --param arc --coeffs 1.2,1.0 --rates 0.5,0 --accels 1,0 \
    --modules 10 --density 2 --json\n→ {\"force\": [[Fx, Fy] per cut i = 0..n−1], \"moment\": [M per cut], \
    \"member_forces\": [3n], \"singular_cuts\": [i...], \"saturated_cuts\": [i...]}\n  \
    continuum torques --param helix --coeffs 0.5,-1,2,0.1 --rates 0,0,0.3,0 --accels 0,0,0,0 --modules 10 \
    --density 2 --gravity 0,0,-9.81 --json\n→ {\"force\": [[Fx, Fy, Fz] per cut], \"moment\": [[Nx, Ny, Nz] per \
    cut], \"member_forces\": [6n], \"singular_cuts\": [...], \"saturated_cuts\": [...]}"
)]
pub struct TorquesArgs {
    /// Parametrization.
    #[arg(long, value_enum)]
    pub param: Param,
    /// Coefficients: a1,a2 (arc: bending angle rad, stretch > 0; bessel) or w1,w2,w3,e (helix: body ω rad per
    /// unit s, stretch ε > −1).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub coeffs: Vec<f64>,
    /// Coefficient rates (per second), as many as coefficients.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub rates: Vec<f64>,
    /// Coefficient accelerations (per second²), as many as coefficients.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub accels: Vec<f64>,
    /// Number of modules n (1..=100000).
    #[arg(long, default_value_t = 10)]
    pub modules: usize,
    /// Uniform mass density ρ per unit curve parameter (kg; total mass), ≥ 0.
    #[arg(long, allow_hyphen_values = true)]
    pub density: f64,
    /// Gravity (m/s²): gx,gy (planar, default 0,-9.81) or gx,gy,gz (helix, default 0,-9.81,0: the planar default
    /// embedded, so a planar helix matches the arc).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub gravity: Option<Vec<f64>>,
    /// Truss face width w (m), > 0 (planar).
    #[arg(long, default_value_t = 0.1, allow_hyphen_values = true)]
    pub width: f64,
    /// Stewart base and top hexagon radius r (m), > 0 (helix).
    #[arg(long, default_value_t = 0.05, allow_hyphen_values = true)]
    pub radius: f64,
    /// Tip payload mass (kg), ≥ 0.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub payload: f64,
    /// Method (default: closed-form for arc and helix, quadrature otherwise).
    #[arg(long, value_enum)]
    pub method: Option<Method>,
}

fn fixed<const D: usize>(arg: &str, v: &[f64]) -> Result<SVector<f64, D>, UsageError> {
    if v.len() != D || !v.iter().all(|x| x.is_finite()) {
        return Err(UsageError::new(
            arg,
            format!("needs {D} finite comma-separated values, got {v:?}"),
        ));
    }
    Ok(SVector::<f64, D>::from_column_slice(v))
}

fn flags(status: &[CutStatus]) -> (Vec<usize>, Vec<usize>) {
    let pick = |f: fn(&CutStatus) -> bool| {
        status
            .iter()
            .enumerate()
            .filter(|(_, s)| f(s))
            .map(|(i, _)| i)
            .collect::<Vec<_>>()
    };
    (pick(|s| s.singular), pick(|s| s.saturated))
}

fn check_common(args: &TorquesArgs) -> Result<(), UsageError> {
    if !(1..=100_000).contains(&args.modules) {
        return Err(UsageError::new(
            "--modules",
            format!("{} is outside the allowed range [1, 100000]", args.modules),
        ));
    }
    if !(args.density.is_finite() && args.density >= 0.0) {
        return Err(UsageError::new(
            "--density",
            format!(
                "{} is outside the allowed range [0, inf) kg per unit s",
                args.density
            ),
        ));
    }
    if !(args.width.is_finite() && args.width > 0.0) {
        return Err(UsageError::new(
            "--width",
            format!("{} is outside the allowed range (0, inf) m", args.width),
        ));
    }
    if !(args.radius.is_finite() && args.radius > 0.0) {
        return Err(UsageError::new(
            "--radius",
            format!("{} is outside the allowed range (0, inf) m", args.radius),
        ));
    }
    if !(args.payload.is_finite() && args.payload >= 0.0) {
        return Err(UsageError::new(
            "--payload",
            format!("{} is outside the allowed range [0, inf) kg", args.payload),
        ));
    }
    Ok(())
}

/// Computes the JSON value of `continuum torques`.
pub fn evaluate(args: &TorquesArgs) -> anyhow::Result<serde_json::Value> {
    check_common(args)?;
    if args.param == Param::Helix {
        return evaluate_helix(args);
    }
    let a = fixed::<2>("--coeffs", &args.coeffs)?;
    let ad = fixed::<2>("--rates", &args.rates)?;
    let add = fixed::<2>("--accels", &args.accels)?;
    let g = fixed::<2>(
        "--gravity",
        args.gravity.as_deref().unwrap_or(&[0.0, -9.81][..]),
    )?;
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
        _ => Method::Quadrature,
    });
    match (args.param, method) {
        (Param::Arc, Method::ClosedForm) => d.compute_arc(&Arc::new(), &a, &ad, &add),
        (Param::Arc, Method::Quadrature) => d.compute(&Arc::new(), &a, &ad, &add),
        (Param::Arc, Method::NewtonEuler) => d.compute_newton_euler(&Arc::new(), &a, &ad, &add),
        (Param::Bessel, Method::Quadrature) => d.compute(&Bessel::new(), &a, &ad, &add),
        (Param::Bessel, Method::NewtonEuler) => {
            d.compute_newton_euler(&Bessel::new(), &a, &ad, &add)
        }
        (_, Method::ClosedForm) => {
            return Err(UsageError::new(
                "--method",
                "closed-form is only available for --param arc or helix (allowed: quadrature, newton-euler)",
            )
            .into())
        }
        (Param::Helix, _) => unreachable!("handled by evaluate_helix"),
    }
    .context("continuum dynamics")?;
    let cuts = d.wrenches();
    let (singular, saturated) = flags(d.status());
    Ok(json!({
        "force": cuts.iter().map(|c| [c.force.x, c.force.y]).collect::<Vec<_>>(),
        "moment": cuts.iter().map(|c| c.moment).collect::<Vec<_>>(),
        "member_forces": d.member_forces(),
        "singular_cuts": singular,
        "saturated_cuts": saturated,
    }))
}

/// `--param helix`: the closed form ([`HelixDynamics::compute`]), the spatial quadrature ([`SpatialDynamics`] on
/// the same constant twist: SpatialModal with one constant mode per axis and one constant ε mode, 8 Magnus steps
/// and 8 × 8 Gauss–Legendre per unit s) or the point-mass plate chain ([`HelixDynamics::compute_newton_euler`]).
fn evaluate_helix(args: &TorquesArgs) -> anyhow::Result<serde_json::Value> {
    let a = fixed::<4>("--coeffs", &args.coeffs)?;
    let ad = fixed::<4>("--rates", &args.rates)?;
    let add = fixed::<4>("--accels", &args.accels)?;
    let g = fixed::<3>(
        "--gravity",
        args.gravity.as_deref().unwrap_or(&[0.0, -9.81, 0.0][..]),
    )?;
    if a[3].is_nan() || 1.0 + a[3] <= 0.0 {
        return Err(UsageError::new(
            "--coeffs",
            format!(
                "helix stretch e = {} is outside the allowed range (-1, inf) (1 + e > 0)",
                a[3]
            ),
        )
        .into());
    }
    let mass = SpatialMassModel {
        density: Density::uniform(args.density)?,
        payload_mass: args.payload,
        gravity: Vector3::new(g[0], g[1], g[2]),
        external_load: Vector3::zeros(),
    };
    let stewart = StewartConfig {
        base_radius: args.radius,
        top_radius: args.radius,
        ..StewartConfig::default()
    };
    let n = args.modules;
    let method = args.method.unwrap_or(Method::ClosedForm);
    let (cuts, legs, status) = if method == Method::Quadrature {
        let sp = SpatialModal::<4>::new(ModeFamily::Legendre, 1, ModeFamily::Legendre, 8)?;
        let mut d = SpatialDynamics::<4>::new(SpatialDynamicsConfig {
            modules: n,
            mass,
            stewart,
            quadrature: Quadrature::new(8, 8)?,
            fd_step: 2e-3,
        })?;
        let cuts = d
            .compute(&sp, &a, &ad, &add)
            .context("continuum dynamics")?
            .to_vec();
        (cuts, d.member_forces().to_vec(), d.status().to_vec())
    } else {
        let mut d = HelixDynamics::new(HelixDynamicsConfig {
            modules: n,
            mass,
            stewart,
        })?;
        let cuts = if method == Method::ClosedForm {
            d.compute(&Helix, &a, &ad, &add)
        } else {
            d.compute_newton_euler(&Helix, &a, &ad, &add)
        }
        .context("continuum dynamics")?
        .to_vec();
        (cuts, d.member_forces().to_vec(), d.status().to_vec())
    };
    let (singular, saturated) = flags(&status);
    Ok(json!({
        "force": cuts.iter().map(|c| [c.force.x, c.force.y, c.force.z]).collect::<Vec<_>>(),
        "moment": cuts.iter().map(|c| [c.moment.x, c.moment.y, c.moment.z]).collect::<Vec<_>>(),
        "member_forces": legs,
        "singular_cuts": singular,
        "saturated_cuts": saturated,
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
