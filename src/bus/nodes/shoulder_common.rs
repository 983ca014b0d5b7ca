//! Parameters shared by the shoulder controller (its nominal model) and the fake hardware (the true plant):
//! the geometry is common (`geometry.*`, papers README defaults), the mass properties are per model
//! (`<prefix>.mass`, `<prefix>.inertia` = diagonal about the platform centre) so nominal and true can differ.

use crate::bus::params::{ParamSpec, ParamTable};
use crate::math::{Mat3, Vec3};
use crate::model::shoulder::{ShoulderGeometry, ShoulderInertia, ShoulderModel};

/// Parameter specs of a shoulder model under `prefix` (plus the shared `geometry.*` and `gravity`).
pub fn model_params(prefix: &str) -> Vec<ParamSpec> {
    let g = ShoulderGeometry::default();
    let i = ShoulderInertia::default();
    vec![
        ParamSpec::double(
            "geometry.la",
            g.la,
            1e-3..=10.0,
            "base half-extent la, m (paper 004 Eq 5)",
        )
        .read_only(),
        ParamSpec::double(
            "geometry.lb",
            g.lb,
            1e-3..=10.0,
            "base half-extent lb, m (paper 004 Eq 5)",
        )
        .read_only(),
        ParamSpec::double(
            "geometry.alpha",
            g.alpha,
            0.0175..=1.553,
            "base angle α, rad (paper 004 Eq 5)",
        )
        .read_only(),
        ParamSpec::double(
            "geometry.lp",
            g.lp,
            1e-3..=10.0,
            "platform half-distance lp, m (paper 004 Eq 6)",
        )
        .read_only(),
        ParamSpec::double(
            "geometry.lh",
            g.lh,
            0.0..=10.0,
            "platform point depth lh, m (paper 004 Eq 6)",
        )
        .read_only(),
        ParamSpec::double(
            "geometry.platform_offset",
            g.platform_offset,
            0.01..=10.0,
            "C→P distance, m",
        )
        .read_only(),
        ParamSpec::double_array(
            "gravity",
            i.gravity.as_slice().to_vec(),
            Some(3),
            -100.0..=100.0,
            "gravity in the base frame, m/s²",
        )
        .read_only(),
        ParamSpec::double(
            &format!("{prefix}.mass"),
            i.mass,
            1e-3..=1000.0,
            "platform mass, kg",
        )
        .read_only(),
        ParamSpec::double_array(
            &format!("{prefix}.inertia"),
            vec![i.inertia[(0, 0)], i.inertia[(1, 1)], i.inertia[(2, 2)]],
            Some(3),
            1e-9..=1e3,
            "principal inertia about the platform centre (Ixx, Iyy, Izz), kg·m²",
        )
        .read_only(),
    ]
}

/// Build and validate the model under `prefix`; the error names the offending field.
pub fn model_from_params(t: &ParamTable, prefix: &str) -> anyhow::Result<ShoulderModel> {
    let geometry = ShoulderGeometry {
        la: t.get_f64("geometry.la")?,
        lb: t.get_f64("geometry.lb")?,
        alpha: t.get_f64("geometry.alpha")?,
        lp: t.get_f64("geometry.lp")?,
        lh: t.get_f64("geometry.lh")?,
        platform_offset: t.get_f64("geometry.platform_offset")?,
    };
    let g = t.get_f64_array("gravity")?;
    let d = t.get_f64_array(&format!("{prefix}.inertia"))?;
    let inertia = ShoulderInertia {
        mass: t.get_f64(&format!("{prefix}.mass"))?,
        inertia: Mat3::from_diagonal(&Vec3::new(d[0], d[1], d[2])),
        gravity: Vec3::new(g[0], g[1], g[2]),
    };
    let m = ShoulderModel { geometry, inertia };
    m.validate()
        .map_err(|e| anyhow::anyhow!("parameters: {e}"))?;
    Ok(m)
}
