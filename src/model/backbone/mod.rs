//! Backbone curves of continuum and hyper-redundant robots (papers 000 §2.3, 001, 002 §2.1-2.2).
//!
//! Planar frame (DESIGN.md): base at the origin, home direction +x, angles counter-clockwise, tangent
//! (cos θ, sin θ), normal n = (−sin θ, cos θ); curve parameter s ∈ [0, 1].
//!
//! - [`fit`]: fitting real modules to a curve — the planar variable-geometry truss (paper 000 §2.3.2, Eq 14-25)
//!   and the n-link revolute chain (paper 001 Eq 26-30).
//! - [`tunnel`]: tunnel slithering with window functions (paper 001 §3-4, Eq 7-14, 19-25).

pub mod fit;
pub mod tunnel;
