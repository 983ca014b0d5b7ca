//! Parameters shared by the shoulder controller (its nominal model) and the shoulder hardware (the true plant):
//! the geometry and gravity are common ([`ShoulderModelParams`], declared once and flattened into both nodes), the
//! mass properties are per model ([`ShoulderInertiaParams`] under `nominal.` and `plant.`), so nominal and true
//! can differ. Defaults: the papers README geometry (paper 004 Eq 5-6).

use crate::bus::params::ParamError;
use crate::declare_params;
use crate::math::{Mat3, Vec3};
use crate::model::shoulder::{ShoulderGeometry, ShoulderInertia, ShoulderModel};

fn g() -> ShoulderGeometry {
    ShoulderGeometry::default()
}

fn principal() -> [f64; 3] {
    let i = ShoulderInertia::default().inertia;
    [i[(0, 0)], i[(1, 1)], i[(2, 2)]]
}

declare_params! {
    /// `geometry.*`: the kinematic geometry (paper 004 Eq 5-6), start-up only.
    pub struct ShoulderGeometryParams {
        #[ro] la: f64 [1e-3, 10.0] = g().la, "base half-extent la, m (paper 004 Eq 5)";
        #[ro] lb: f64 [1e-3, 10.0] = g().lb, "base half-extent lb, m (paper 004 Eq 5)";
        #[ro] alpha: f64 [0.0175, 1.553] = g().alpha, "base angle α, rad (paper 004 Eq 5)";
        #[ro] lp: f64 [1e-3, 10.0] = g().lp, "platform half-distance lp, m (paper 004 Eq 6)";
        #[ro] lh: f64 [0.0, 10.0] = g().lh, "platform point depth lh, m (paper 004 Eq 6)";
        #[ro] platform_offset: f64 [0.01, 10.0] = g().platform_offset, "C→P distance, m";
    }
}

declare_params! {
    /// The geometry and gravity both shoulder nodes declare (flattened: `geometry.*`, `gravity`).
    pub struct ShoulderModelParams {
        #[ro] gravity: [f64; 3] [-100.0, 100.0] = [0.0, 0.0, -9.81], "gravity in the base frame, m/s²";
    }
    groups { geometry: ShoulderGeometryParams }
}

declare_params! {
    /// `<prefix>.mass`, `<prefix>.inertia`: the mass properties of one model (nominal or true), start-up only.
    pub struct ShoulderInertiaParams {
        #[ro] mass: f64 [1e-3, 1000.0] = ShoulderInertia::default().mass, "platform mass, kg";
        #[ro] inertia: [f64; 3] [1e-9, 1e3] = principal(), "principal inertia about the platform centre (Ixx, Iyy, Izz), kg·m²";
    }
}

impl ShoulderModelParams {
    /// The validated model with the mass properties `inertia`; the error names the offending field.
    pub fn model(&self, inertia: &ShoulderInertiaParams) -> Result<ShoulderModel, ParamError> {
        let g = &self.geometry;
        let m = ShoulderModel {
            geometry: ShoulderGeometry {
                la: g.la,
                lb: g.lb,
                alpha: g.alpha,
                lp: g.lp,
                lh: g.lh,
                platform_offset: g.platform_offset,
            },
            inertia: ShoulderInertia {
                mass: inertia.mass,
                inertia: Mat3::from_diagonal(&Vec3::from(inertia.inertia)),
                gravity: Vec3::from(self.gravity),
            },
        };
        m.validate().map_err(|e| ParamError::Check {
            reason: e.to_string(),
        })?;
        Ok(m)
    }
}
