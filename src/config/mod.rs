//! Configuration, free of ROS: what a node's parameters, a controller's or a plant's config are declared and
//! checked with.
//!
//! - [`ConfigError`] (`field`, `value`, `allowed`): the one error a configuration check returns ("`field` =
//!   value: allowed ..."), with [`check_range`]; [`ParamError`]: everything that can go wrong with a parameter
//!   (a `ConfigError` among them).
//! - [`ParamValue`], [`ParamSpec`] (name, type and range [`ParamKind`], default, description, read-only flag;
//!   [`ParamSpec::validate`] checks a value against it) and [`ParamTable`] (the declared parameters of one node
//!   and their current values: every change validated, all or nothing, cross-field checks [`ParamCheck`]).
//! - [`declare_params!`](crate::declare_params) turns a struct definition with a default, an optional range and a
//!   description per field into the struct plus its [`DeclaredParams`] impl (each name written once);
//!   [`named_enum!`](crate::named_enum) declares an enum whose variants are the allowed values of a string
//!   parameter ([`NamedEnum`], [`ParamType`]).
//!
//! The ROS side — parameter services, `--ros-args`, ROS parameter files, the wire conversions — is
//! `crate::bus::params`; nothing here knows of it.

pub mod declared;
pub mod error;
pub mod spec;
pub mod table;
pub mod value;

pub use declared::{table_check, DeclaredParams, NamedEnum, NoParams, ParamType};
pub use error::{check_range, ConfigError, ParamError};
pub use spec::{ParamKind, ParamSpec};
pub use table::{suggest, ParamCheck, ParamTable, StartupValue};
pub use value::ParamValue;
