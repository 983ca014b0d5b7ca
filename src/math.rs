//! Type aliases for the fixed-size nalgebra types used in the hot paths.
#![allow(missing_docs)]

pub type Vec3 = nalgebra::Vector3<f64>;
pub type Vec4 = nalgebra::Vector4<f64>;
pub type Mat3 = nalgebra::Matrix3<f64>;
pub type Mat4x3 = nalgebra::Matrix4x3<f64>;
pub type Mat3x4 = nalgebra::Matrix3x4<f64>;
pub type Mat4 = nalgebra::Matrix4<f64>;
