//! Declared parameters: a typed struct per node, each parameter's name written once.
//!
//! [`declare_params!`](crate::declare_params) turns a struct definition with a default, an optional range and a description per field
//! into the struct plus its [`DeclaredParams`] impl: [`DeclaredParams::declare`] lists the [`ParamSpec`]s (the
//! field name is the parameter name; a nested group adds `group.` in front), [`DeclaredParams::read`] builds the
//! struct from a validated [`ParamTable`]. [`named_enum!`](crate::named_enum) declares an enum whose variants are the allowed values of
//! a string parameter (and the names of a mode). The node runner (`crate::bus::runner`) declares a node's
//! parameters from its struct, re-reads the struct after every accepted set and hands it to the loop thread; a
//! controller's or a plant's config struct can be declared the same way.
//!
//! ```ignore
//! declare_params! {
//!     /// Parameters of `my_controller`.
//!     pub struct MyParams {
//!         kp: f64 [0.0, 1e6] = 100.0, "position gain, N·m/rad";
//!         #[ro] threads: usize [1, 64] = 1, "worker threads (start-up only)";
//!         mode: MyMode = MyMode::Pd, "control law";
//!     }
//!     groups { geometry: GeometryParams }      // geometry.la, geometry.lb, ...
//!     check = my_cross_field_check;            // fn(&MyParams) -> Result<(), ParamError>
//! }
//! ```

use super::error::ParamError;
use super::spec::ParamSpec;
use super::table::ParamTable;

/// A Rust type that can be a declared parameter: how it is declared (ROS type, range) and read back.
pub trait ParamType: Sized + Clone {
    /// The spec of parameter `name` with this type, `default`, the optional inclusive `range` and `description`.
    fn spec(name: &str, default: &Self, range: Option<(f64, f64)>, description: &str) -> ParamSpec;
    /// The value of `name` in `t` (already validated against the spec).
    fn get(t: &ParamTable, name: &str) -> Result<Self, ParamError>;
}

fn frange(r: Option<(f64, f64)>) -> std::ops::RangeInclusive<f64> {
    let (lo, hi) = r.unwrap_or((f64::MIN, f64::MAX));
    lo..=hi
}

fn irange(r: Option<(f64, f64)>, lo: i64, hi: i64) -> std::ops::RangeInclusive<i64> {
    match r {
        Some((a, b)) => (a as i64).max(lo)..=(b as i64).min(hi),
        None => lo..=hi,
    }
}

impl ParamType for f64 {
    fn spec(name: &str, default: &Self, range: Option<(f64, f64)>, description: &str) -> ParamSpec {
        ParamSpec::double(name, *default, frange(range), description)
    }
    fn get(t: &ParamTable, name: &str) -> Result<Self, ParamError> {
        t.get_f64(name)
    }
}

impl ParamType for i64 {
    fn spec(name: &str, default: &Self, range: Option<(f64, f64)>, description: &str) -> ParamSpec {
        ParamSpec::int(
            name,
            *default,
            irange(range, i64::MIN, i64::MAX),
            description,
        )
    }
    fn get(t: &ParamTable, name: &str) -> Result<Self, ParamError> {
        t.get_i64(name)
    }
}

impl ParamType for usize {
    fn spec(name: &str, default: &Self, range: Option<(f64, f64)>, description: &str) -> ParamSpec {
        ParamSpec::int(
            name,
            *default as i64,
            irange(range, 0, i64::MAX),
            description,
        )
    }
    fn get(t: &ParamTable, name: &str) -> Result<Self, ParamError> {
        Ok(t.get_i64(name)?.max(0) as usize)
    }
}

impl ParamType for u64 {
    fn spec(name: &str, default: &Self, range: Option<(f64, f64)>, description: &str) -> ParamSpec {
        ParamSpec::int(
            name,
            (*default).min(i64::MAX as u64) as i64,
            irange(range, 0, i64::MAX),
            description,
        )
    }
    fn get(t: &ParamTable, name: &str) -> Result<Self, ParamError> {
        Ok(t.get_i64(name)?.max(0) as u64)
    }
}

impl ParamType for bool {
    fn spec(name: &str, default: &Self, _: Option<(f64, f64)>, description: &str) -> ParamSpec {
        ParamSpec::bool(name, *default, description)
    }
    fn get(t: &ParamTable, name: &str) -> Result<Self, ParamError> {
        t.get_bool(name)
    }
}

impl<const N: usize> ParamType for [f64; N] {
    fn spec(name: &str, default: &Self, range: Option<(f64, f64)>, description: &str) -> ParamSpec {
        ParamSpec::double_array(name, default.to_vec(), Some(N), frange(range), description)
    }
    fn get(t: &ParamTable, name: &str) -> Result<Self, ParamError> {
        let v = t.get_f64_array(name)?;
        v.try_into().map_err(|_| ParamError::WrongLength {
            name: name.to_string(),
            len: v.len(),
            expected: N,
        })
    }
}

impl ParamType for Vec<f64> {
    fn spec(name: &str, default: &Self, range: Option<(f64, f64)>, description: &str) -> ParamSpec {
        ParamSpec::double_array(name, default.clone(), None, frange(range), description)
    }
    fn get(t: &ParamTable, name: &str) -> Result<Self, ParamError> {
        Ok(t.get_f64_array(name)?.to_vec())
    }
}

impl ParamType for String {
    fn spec(name: &str, default: &Self, _: Option<(f64, f64)>, description: &str) -> ParamSpec {
        ParamSpec::string(name, default, &[], description)
    }
    fn get(t: &ParamTable, name: &str) -> Result<Self, ParamError> {
        Ok(t.get_str(name)?.to_string())
    }
}

/// A typed parameter struct: declared once, read back after every accepted change.
pub trait DeclaredParams: Sized + Clone + Send + Sync + 'static {
    /// Appends the specs of every field, names prefixed by `prefix` (`""` or `"group."`).
    fn declare(prefix: &str, out: &mut Vec<ParamSpec>);
    /// Reads the struct from `t` (names prefixed by `prefix`).
    fn read(prefix: &str, t: &ParamTable) -> Result<Self, ParamError>;
    /// Cross-field check (e.g. `force_min < force_max`); the default accepts everything.
    fn check(&self) -> Result<(), ParamError> {
        Ok(())
    }
    /// Every spec of the struct at the top level.
    fn specs() -> Vec<ParamSpec> {
        let mut v = Vec::new();
        Self::declare("", &mut v);
        v
    }
    /// The struct at its declared defaults.
    fn defaults() -> Self {
        let t = ParamTable::new(Self::specs()).expect("declared defaults are valid");
        Self::read("", &t).expect("declared defaults read back")
    }
}

/// [`DeclaredParams::check`] as a table check ([`crate::config::ParamCheck`]).
pub fn table_check<P: DeclaredParams>(t: &ParamTable) -> Result<(), ParamError> {
    P::read("", t)?.check()
}

/// The empty parameter struct (a node with no parameters of its own).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NoParams;

impl DeclaredParams for NoParams {
    fn declare(_: &str, _: &mut Vec<ParamSpec>) {}
    fn read(_: &str, _: &ParamTable) -> Result<Self, ParamError> {
        Ok(NoParams)
    }
}

/// An enum whose variants have names: the allowed values of a string parameter, or the modes of a node.
pub trait NamedEnum: Sized + Copy + PartialEq + 'static {
    /// Every variant, in declaration order.
    const ALL: &'static [Self];
    /// The name of this variant.
    fn name(self) -> &'static str;
    /// The variant called `name`.
    fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|v| v.name() == name)
    }
    /// Every name, in declaration order.
    fn names() -> Vec<&'static str> {
        Self::ALL.iter().map(|v| v.name()).collect()
    }
}

/// Declares an enum with a name per variant ([`NamedEnum`]) that is also a string parameter type ([`ParamType`]),
/// allowed values = the names:
/// ```ignore
/// named_enum! { pub enum Trigger { Timer = "timer", OnState = "on_state" } }
/// ```
#[macro_export]
macro_rules! named_enum {
    ($(#[$m:meta])* $vis:vis enum $name:ident { $($(#[$vm:meta])* $v:ident = $s:literal),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        $vis enum $name { $($(#[$vm])* #[doc = concat!("`", $s, "`")] $v),+ }
        impl $crate::config::declared::NamedEnum for $name {
            const ALL: &'static [Self] = &[$($name::$v),+];
            fn name(self) -> &'static str {
                match self { $($name::$v => $s),+ }
            }
        }
        impl $crate::config::declared::ParamType for $name {
            fn spec(
                name: &str,
                default: &Self,
                _: Option<(f64, f64)>,
                description: &str,
            ) -> $crate::config::spec::ParamSpec {
                $crate::config::spec::ParamSpec::string(
                    name,
                    $crate::config::declared::NamedEnum::name(*default),
                    &[$($s),+],
                    description,
                )
            }
            fn get(
                t: &$crate::config::table::ParamTable,
                name: &str,
            ) -> Result<Self, $crate::config::error::ParamError> {
                let s = t.get_str(name)?;
                <Self as $crate::config::declared::NamedEnum>::from_name(s).ok_or_else(|| {
                    $crate::config::error::ConfigError::one_of(name, s, &[$($s),+]).into()
                })
            }
        }
        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str($crate::config::declared::NamedEnum::name(*self))
            }
        }
    };
}

/// Declares a parameter struct and its [`DeclaredParams`] impl (see the module docs). Per field:
/// `[#[ro]] name: Type [[lo, hi]] = default, "description";` — `#[ro]` makes it read-only (start-up only), the
/// optional `[lo, hi]` is the inclusive range (numbers and number arrays). `groups { g: G, ... }` nests other
/// parameter structs under `g.`; `flatten { f: F, ... }` declares another struct's parameters at this level (a
/// set shared by two nodes, declared once); `check = path;` adds a cross-field check
/// `fn(&Self) -> Result<(), ParamError>`.
#[macro_export]
macro_rules! declare_params {
    (
        $(#[$m:meta])*
        $vis:vis struct $name:ident {
            $( $(#[$flag:ident])* $field:ident : $ty:ty $([$lo:expr, $hi:expr])? = $default:expr, $desc:literal; )*
        }
        $( groups { $( $gfield:ident : $gty:ty ),* $(,)? } )?
        $( flatten { $( $ffield:ident : $fty:ty ),* $(,)? } )?
        $( check = $check:path; )?
    ) => {
        $(#[$m])*
        #[derive(Debug, Clone, PartialEq)]
        $vis struct $name {
            $( #[doc = $desc] pub $field: $ty, )*
            $($( #[doc = concat!("Parameters `", stringify!($gfield), ".*`.")] pub $gfield: $gty, )*)?
            $($( #[doc = "Parameters declared at this level by another struct."] pub $ffield: $fty, )*)?
        }
        impl $crate::config::declared::DeclaredParams for $name {
            fn declare(prefix: &str, out: &mut Vec<$crate::config::spec::ParamSpec>) {
                $(
                    #[allow(unused_mut)]
                    let mut s = <$ty as $crate::config::declared::ParamType>::spec(
                        &format!("{prefix}{}", stringify!($field)),
                        &$default,
                        $crate::declare_params!(@range $($lo, $hi)?),
                        $desc,
                    );
                    $( s = $crate::declare_params!(@flag s, $flag); )*
                    out.push(s);
                )*
                $($(
                    <$gty as $crate::config::declared::DeclaredParams>::declare(
                        &format!("{prefix}{}.", stringify!($gfield)),
                        out,
                    );
                )*)?
                $($( <$fty as $crate::config::declared::DeclaredParams>::declare(prefix, out); )*)?
            }
            fn read(
                prefix: &str,
                t: &$crate::config::table::ParamTable,
            ) -> Result<Self, $crate::config::error::ParamError> {
                Ok($name {
                    $( $field: <$ty as $crate::config::declared::ParamType>::get(
                        t,
                        &format!("{prefix}{}", stringify!($field)),
                    )?, )*
                    $($( $gfield: <$gty as $crate::config::declared::DeclaredParams>::read(
                        &format!("{prefix}{}.", stringify!($gfield)),
                        t,
                    )?, )*)?
                    $($( $ffield: <$fty as $crate::config::declared::DeclaredParams>::read(prefix, t)?, )*)?
                })
            }
            fn check(&self) -> Result<(), $crate::config::error::ParamError> {
                $($( $crate::config::declared::DeclaredParams::check(&self.$gfield)?; )*)?
                $($( $crate::config::declared::DeclaredParams::check(&self.$ffield)?; )*)?
                $( $check(self)?; )?
                Ok(())
            }
        }
    };
    (@range) => { None };
    (@range $lo:expr, $hi:expr) => { Some(($lo as f64, $hi as f64)) };
    (@flag $s:ident, ro) => { $s.read_only() };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ParamValue;

    named_enum! {
        /// Test enum.
        pub enum Law { Ct = "computed_torque", Pd = "pd" }
    }

    declare_params! {
        /// Inner group.
        pub struct Inner {
            la: f64 [1e-3, 10.0] = 0.2, "half extent, m";
        }
    }

    fn lo_below_hi(p: &Outer) -> Result<(), ParamError> {
        if p.lo < p.hi {
            Ok(())
        } else {
            Err(ParamError::Check {
                reason: format!("lo ({}) must be below hi ({})", p.lo, p.hi),
            })
        }
    }

    declare_params! {
        /// Outer struct.
        pub struct Outer {
            #[ro] rate_hz: f64 [1.0, 1e4] = 1000.0, "rate, Hz";
            law: Law = Law::Ct, "control law";
            lo: f64 = -1.0, "lower";
            hi: f64 = 1.0, "upper";
            n: usize [1, 64] = 3, "count";
            v: [f64; 3] [-1.0, 1.0] = [0.0, 0.5, -0.5], "vector";
        }
        groups { geometry: Inner }
        check = lo_below_hi;
    }

    /// Names, types, ranges and read-only flags come from the one declaration; reading the table back gives the
    /// struct; a set is validated by the spec range and the cross-field check before it changes anything.
    #[test]
    fn declaration_round_trips_through_the_table() {
        let specs = Outer::specs();
        let names: Vec<&str> = specs.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            ["rate_hz", "law", "lo", "hi", "n", "v", "geometry.la"]
        );
        assert!(specs[0].read_only && !specs[1].read_only);
        let mut t = ParamTable::new(specs)
            .unwrap()
            .with_check(table_check::<Outer>)
            .unwrap();
        let p = Outer::read("", &t).unwrap();
        assert_eq!(p, Outer::defaults());
        assert_eq!(p.law, Law::Ct);
        assert_eq!(p.geometry.la, 0.2);
        t.try_set("law", ParamValue::Str("pd".into())).unwrap();
        assert_eq!(Outer::read("", &t).unwrap().law, Law::Pd);
        assert!(t.try_set("law", ParamValue::Str("pid".into())).is_err());
        assert!(t.try_set("n", ParamValue::Int(65)).is_err());
        assert!(t.try_set("geometry.la", ParamValue::Double(11.0)).is_err());
        assert!(t.try_set("rate_hz", ParamValue::Double(500.0)).is_err());
        let e = t.try_set("lo", ParamValue::Double(2.0)).unwrap_err();
        assert!(e.to_string().contains("lo (2) must be below hi (1)"), "{e}");
        assert_eq!(
            Outer::read("", &t).unwrap().lo,
            -1.0,
            "a refused set changes nothing"
        );
        assert_eq!(Law::from_name("pd"), Some(Law::Pd));
        assert_eq!(Law::names(), ["computed_torque", "pd"]);
    }

    /// A named choice read from a value that is none of its names (a table declared by hand, not by the enum)
    /// is a config error naming the parameter, the value and the names.
    #[test]
    fn a_value_that_names_no_variant_is_a_config_error() {
        let t = ParamTable::new(vec![ParamSpec::string("law", "pid", &[], "any text")]).unwrap();
        let e = <Law as ParamType>::get(&t, "law").unwrap_err();
        assert_eq!(
            e,
            ParamError::Config(crate::config::ConfigError {
                field: "law".into(),
                value: "\"pid\"".into(),
                allowed: "one of [\"computed_torque\", \"pd\"]".into(),
            })
        );
    }
}
