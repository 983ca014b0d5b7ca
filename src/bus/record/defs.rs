//! Message definitions embedded in the binary, for the MCAP schemas of a recorded bag (encoding `ros2msg`) and
//! the Foxglove bridge's schemas; each with the type hash every endpoint of ours announces in its USER_DATA
//! (`typehash=RIHS01_<hex>;`, [`crate::bus::typehash`]).
//!
//! Standard types: verbatim copies of the upstream `.msg` files (`src/bus/record/defs/<pkg>/<Type>.msg`, taken
//! from the ROS 2 wheels' `share/<pkg>/msg/`); ours: `msg/msg/*.msg` included directly. Each comes with its
//! RIHS01 type description hash (REP 2011; the `type_description_hash` of rosbag2's `metadata.yaml`), computed
//! at build time from those same `.msg` files (`build.rs`, [`super::type_description`]) as
//! `rosidl_generator_type_description` computes it into `share/<pkg>/msg/<Type>.json`.
//! `tests/rclpy/test_recorder.py` and `tests/rclpy/test_type_hash.py` check texts and hashes against the
//! installed packages, `tests/recorder_bag.rs` checks ours against `msg/`.

// compatibility re-exports for the [robots] merge; removed when it lands: the type-hash registry moved to
// `bus::typehash`
pub use crate::bus::typehash::{hash_of, type_hash, TYPE_HASHES};

/// One message type: its name, its `.msg` text, its type description hash.
#[derive(Debug, Clone, Copy)]
pub struct MsgDef {
    /// `pkg/msg/Type`.
    pub name: &'static str,
    /// The `.msg` file, verbatim.
    pub text: &'static str,
    /// `RIHS01_<sha256>` of the type description.
    pub type_hash: &'static str,
}

macro_rules! std_def {
    ($pkg:literal, $ty:literal) => {
        MsgDef {
            name: concat!($pkg, "/msg/", $ty),
            text: include_str!(concat!("defs/", $pkg, "/", $ty, ".msg")),
            type_hash: crate::bus::typehash::hash_of(concat!($pkg, "/msg/", $ty)),
        }
    };
}

macro_rules! our_def {
    ($ty:literal) => {
        MsgDef {
            name: concat!("continuum_msgs/msg/", $ty),
            text: include_str!(concat!("../../../msg/msg/", $ty, ".msg")),
            type_hash: crate::bus::typehash::hash_of(concat!("continuum_msgs/msg/", $ty)),
        }
    };
}

/// Every type the recorder can embed.
pub const DEFS: &[MsgDef] = &[
    std_def!("builtin_interfaces", "Time"),
    std_def!("builtin_interfaces", "Duration"),
    std_def!("std_msgs", "Header"),
    std_def!("std_msgs", "ColorRGBA"),
    std_def!("std_msgs", "Float64"),
    std_def!("sensor_msgs", "JointState"),
    std_def!("sensor_msgs", "CompressedImage"),
    std_def!("diagnostic_msgs", "DiagnosticArray"),
    std_def!("diagnostic_msgs", "DiagnosticStatus"),
    std_def!("diagnostic_msgs", "KeyValue"),
    std_def!("geometry_msgs", "Point"),
    std_def!("geometry_msgs", "PointStamped"),
    std_def!("geometry_msgs", "Pose"),
    std_def!("geometry_msgs", "Quaternion"),
    std_def!("geometry_msgs", "Vector3"),
    std_def!("visualization_msgs", "Marker"),
    std_def!("visualization_msgs", "MeshFile"),
    std_def!("visualization_msgs", "UVCoordinate"),
    std_def!("rosgraph_msgs", "Clock"),
    // what ros2-client's own endpoints carry: parameter events, rosout, ros_discovery_info, and the messages
    // the parameter services' types (`.srv` files beside them) reference
    std_def!("rcl_interfaces", "Parameter"),
    std_def!("rcl_interfaces", "ParameterValue"),
    std_def!("rcl_interfaces", "ParameterDescriptor"),
    std_def!("rcl_interfaces", "FloatingPointRange"),
    std_def!("rcl_interfaces", "IntegerRange"),
    std_def!("rcl_interfaces", "SetParametersResult"),
    std_def!("rcl_interfaces", "ListParametersResult"),
    std_def!("rcl_interfaces", "ParameterEvent"),
    std_def!("rcl_interfaces", "Log"),
    std_def!("service_msgs", "ServiceEventInfo"),
    std_def!("rmw_dds_common", "Gid"),
    std_def!("rmw_dds_common", "NodeEntitiesInfo"),
    std_def!("rmw_dds_common", "ParticipantEntitiesInfo"),
    // every node's lifecycle services and `~/transition_event` (`crate::bus::lifecycle`)
    std_def!("lifecycle_msgs", "State"),
    std_def!("lifecycle_msgs", "Transition"),
    std_def!("lifecycle_msgs", "TransitionDescription"),
    std_def!("lifecycle_msgs", "TransitionEvent"),
    our_def!("ShoulderSetpoint"),
    our_def!("ShoulderControllerState"),
    our_def!("RodControllerState"),
    our_def!("BackboneSetpoint"),
    our_def!("ModuleWrenches"),
    our_def!("SpatialSetpoint"),
    our_def!("SpatialModuleWrenches"),
];

/// `pkg/msg/Type` from `pkg/msg/Type` or `pkg/Type`.
pub fn canonical(name: &str) -> String {
    match name.split('/').collect::<Vec<_>>().as_slice() {
        [pkg, ty] => format!("{pkg}/msg/{ty}"),
        _ => name.to_string(),
    }
}

/// The embedded definition of `name` (`pkg/msg/Type` or `pkg/Type`).
pub fn find(name: &str) -> Option<&'static MsgDef> {
    let c = canonical(name);
    DEFS.iter().find(|d| d.name == c)
}

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

/// The complex field types a `.msg` text names, as `pkg/msg/Type`, in order of first appearance (constants and
/// comments skipped; a type without a package is of `pkg`).
pub fn field_types(text: &str, pkg: &str) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        let mut it = line.split_whitespace();
        let (Some(ty), Some(rest)) = (it.next(), it.next()) else {
            continue;
        };
        if rest.contains('=') || it.next().is_some_and(|t| t.starts_with('=')) {
            continue; // constant
        }
        let base = ty.split('[').next().unwrap_or(ty);
        let base = base.split("<=").next().unwrap_or(base);
        if PRIMITIVES.contains(&base) {
            continue;
        }
        let full = if base.contains('/') {
            canonical(base)
        } else {
            format!("{pkg}/msg/{base}")
        };
        if !out.contains(&full) {
            out.push(full);
        }
    }
    out
}

/// Every type `name` depends on, transitively, depth-first in order of first appearance (not `name` itself).
pub fn dependencies(name: &str) -> Result<Vec<&'static MsgDef>, String> {
    fn walk(d: &'static MsgDef, seen: &mut Vec<&'static MsgDef>, root: &str) -> Result<(), String> {
        let pkg = d.name.split('/').next().unwrap_or("");
        for t in field_types(d.text, pkg) {
            let dep = find(&t).ok_or_else(|| {
                format!(
                    "no embedded definition of {t} (a field type of {}, needed by {root})",
                    d.name
                )
            })?;
            if dep.name != root && !seen.iter().any(|s| s.name == dep.name) {
                seen.push(dep);
                walk(dep, seen, root)?;
            }
        }
        Ok(())
    }
    let root = find(name).ok_or_else(|| format!("no embedded definition of {name}"))?;
    let mut seen = Vec::new();
    walk(root, &mut seen, root.name)?;
    Ok(seen)
}

/// The complete `ros2msg` definition of `name` as rosbag2 writes it into an MCAP schema: the type's own text,
/// then for each dependency a line of 80 `=`, a line `MSG: pkg/Type` and its text.
pub fn full_definition(name: &str) -> Result<String, String> {
    let root = find(name).ok_or_else(|| format!("no embedded definition of {name}"))?;
    let mut s = String::from(root.text.trim_end_matches('\n'));
    s.push('\n');
    for d in dependencies(name)? {
        s.push_str(&"=".repeat(80));
        s.push_str("\nMSG: ");
        s.push_str(&d.name.replacen("/msg/", "/", 1));
        s.push('\n');
        s.push_str(d.text.trim_end_matches('\n'));
        s.push('\n');
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_embedded_type_resolves_all_its_dependencies() {
        for d in DEFS {
            full_definition(d.name).unwrap_or_else(|e| panic!("{e}"));
            assert!(
                d.type_hash.starts_with("RIHS01_") && d.type_hash.len() == 7 + 64,
                "{}",
                d.name
            );
        }
    }

    #[test]
    fn marker_definition_carries_its_whole_closure() {
        let deps: Vec<&str> = dependencies("visualization_msgs/Marker")
            .unwrap()
            .iter()
            .map(|d| d.name)
            .collect();
        for want in [
            "std_msgs/msg/Header",
            "builtin_interfaces/msg/Time",
            "geometry_msgs/msg/Pose",
            "geometry_msgs/msg/Point",
            "geometry_msgs/msg/Quaternion",
            "geometry_msgs/msg/Vector3",
            "std_msgs/msg/ColorRGBA",
            "builtin_interfaces/msg/Duration",
            "sensor_msgs/msg/CompressedImage",
            "visualization_msgs/msg/UVCoordinate",
            "visualization_msgs/msg/MeshFile",
        ] {
            assert!(deps.contains(&want), "{want} missing from {deps:?}");
        }
        assert_eq!(deps.len(), 11, "{deps:?}");
        let text = full_definition("visualization_msgs/msg/Marker").unwrap();
        assert_eq!(text.matches(&"=".repeat(80)).count(), 11);
        assert!(text.contains("\nMSG: visualization_msgs/MeshFile\n"));
    }

    #[test]
    fn constants_and_comments_are_not_field_types() {
        let t = "int32 A=1\nuint8 B = 2\n# foo/Bar x\nstd_msgs/Header header # c\nPoint[] p\nfloat64[3] v\nstring<=5 s\n";
        assert_eq!(
            field_types(t, "geometry_msgs"),
            vec!["std_msgs/msg/Header", "geometry_msgs/msg/Point"]
        );
    }

    /// The hashes this file carried by hand before they were generated, each checked then against the
    /// installed wheels' `share/<pkg>/msg/<Type>.json` (`tests/rclpy/test_recorder.py`).
    const CHECKED_BY_HAND: &[(&str, &str)] = &[
        (
            "builtin_interfaces/msg/Time",
            "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
        ),
        (
            "builtin_interfaces/msg/Duration",
            "RIHS01_e8d009f659816f758b75334ee1a9ca5b5c0b859843261f14c7f937349599d93b",
        ),
        (
            "std_msgs/msg/Header",
            "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
        ),
        (
            "std_msgs/msg/ColorRGBA",
            "RIHS01_77a7a5b9ae477306097665106e0413ba74440245b1f3d0c6d6405fe5c7813fe8",
        ),
        (
            "std_msgs/msg/Float64",
            "RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a",
        ),
        (
            "sensor_msgs/msg/JointState",
            "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
        ),
        (
            "sensor_msgs/msg/CompressedImage",
            "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a",
        ),
        (
            "diagnostic_msgs/msg/DiagnosticArray",
            "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e",
        ),
        (
            "diagnostic_msgs/msg/DiagnosticStatus",
            "RIHS01_b0e3e692ea2d54a8af2f4ef1930e81556a2db55216b771f8a7d2724ed47bf0e4",
        ),
        (
            "diagnostic_msgs/msg/KeyValue",
            "RIHS01_d68081eaa540288c5440753baecef0c4e16e81a5f78ad68902ded5100413bb42",
        ),
        (
            "geometry_msgs/msg/Point",
            "RIHS01_6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881",
        ),
        (
            "geometry_msgs/msg/PointStamped",
            "RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897",
        ),
        (
            "geometry_msgs/msg/Pose",
            "RIHS01_d501954e9476cea2996984e812054b68026ae0bfae789d9a10b23daf35cc90fa",
        ),
        (
            "geometry_msgs/msg/Quaternion",
            "RIHS01_8a765f66778c8ff7c8ab94afcc590a2ed5325a1d9a076ffff38fbce36f458684",
        ),
        (
            "geometry_msgs/msg/Vector3",
            "RIHS01_cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d",
        ),
        (
            "visualization_msgs/msg/Marker",
            "RIHS01_45b13ccf791f225962bf74e746f9644518855d783a6f42ba0cc14fde2b4f3ce0",
        ),
        (
            "visualization_msgs/msg/MeshFile",
            "RIHS01_7710ece15a148fb7c9b546364cfb215bb06098087bd6394fe5b73a493508f8c4",
        ),
        (
            "visualization_msgs/msg/UVCoordinate",
            "RIHS01_f27f7ed21fe360c6066944f856b801a0c0d1e94e815b6886444b42d90b196a26",
        ),
        (
            "rosgraph_msgs/msg/Clock",
            "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
        ),
        (
            "continuum_msgs/msg/ShoulderSetpoint",
            "RIHS01_4dc67561954a3a685869d7f2aaa666040ce94843a1c348634510161120c5c23c",
        ),
        (
            "continuum_msgs/msg/ShoulderControllerState",
            "RIHS01_c91df87d1b58377386e3217b7182c5b6a5e7ecf901f129e5d33272eda05746dd",
        ),
        (
            "continuum_msgs/msg/RodControllerState",
            "RIHS01_78bf3b2ee4f878f2bd7d150a10176cad5e4039f22bbadbe8d8421ef437ada8e7",
        ),
        (
            "continuum_msgs/msg/BackboneSetpoint",
            "RIHS01_4e841d2d4cc11d5e34e0d8d9f8a14e85aef1b0f65defd3aef5dc853b56989aaf",
        ),
        (
            "continuum_msgs/msg/ModuleWrenches",
            "RIHS01_ff24adb08347e8719333180f55c4a13448c6389afb8b864c530731c15c80ab0c",
        ),
        (
            "continuum_msgs/msg/SpatialSetpoint",
            "RIHS01_2946417b94524322f6e56e0213f9221df3af27a7dc414fbbdfd9a02891771376",
        ),
        (
            "continuum_msgs/msg/SpatialModuleWrenches",
            "RIHS01_515dbd03a44f17788e656928a679111e6fffd74c55218781b0ebb34b515394c5",
        ),
    ];

    #[test]
    fn generated_hashes_equal_the_hand_checked_table() {
        for (name, want) in CHECKED_BY_HAND {
            assert_eq!(find(name).map(|d| d.type_hash), Some(*want), "{name}");
        }
        for (name, _) in crate::bus::typehash::TYPE_HASHES
            .iter()
            .filter(|(n, _)| n.contains("/msg/"))
        {
            assert!(find(name).is_some(), "{name}: a .msg file not in DEFS");
        }
    }
}
