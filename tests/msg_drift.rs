//! The Rust wire structs must match `msg/msg/*.msg` and the upstream standard definitions (the verbatim copies in
//! `src/bus/record/defs/<pkg>/`, checked against the installed ROS 2 wheels by `tests/rclpy/test_recorder.py`)
//! field for field: names, order, types and fixed array sizes. `serde-reflection` traces each struct's format
//! from its `Deserialize` implementation (what the wire decoder runs; no sample values needed); the `.msg` text is
//! parsed independently; the two must be equal. Renaming, reordering, retyping or resizing a field on either side
//! fails this test.

use continuum_control::bus::lifecycle;
use continuum_control::bus::msgs::*;
use serde_reflection::{ContainerFormat, Format, Registry, Samples, Tracer, TracerConfig};

/// A flattened field type.
#[derive(Debug, Clone, PartialEq)]
enum Ty {
    Prim(&'static str),
    Fixed(Box<Ty>, usize),
    Seq(Box<Ty>),
    Struct(Vec<(String, Ty)>),
}

fn flatten(f: &Format, reg: &Registry) -> Ty {
    match f {
        Format::TypeName(n) => match reg.get(n) {
            Some(ContainerFormat::Struct(fields)) => Ty::Struct(
                fields
                    .iter()
                    .map(|nf| (nf.name.clone(), flatten(&nf.value, reg)))
                    .collect(),
            ),
            other => panic!("{n}: not a struct on the wire: {other:?}"),
        },
        Format::Seq(inner) => Ty::Seq(Box::new(flatten(inner, reg))),
        Format::TupleArray { content, size } => Ty::Fixed(Box::new(flatten(content, reg)), *size),
        Format::Bool => Ty::Prim("bool"),
        Format::I8 => Ty::Prim("int8"),
        Format::I16 => Ty::Prim("int16"),
        Format::I32 => Ty::Prim("int32"),
        Format::I64 => Ty::Prim("int64"),
        Format::U8 => Ty::Prim("uint8"),
        Format::U16 => Ty::Prim("uint16"),
        Format::U32 => Ty::Prim("uint32"),
        Format::U64 => Ty::Prim("uint64"),
        Format::F32 => Ty::Prim("float32"),
        Format::F64 => Ty::Prim("float64"),
        Format::Str => Ty::Prim("string"),
        other => panic!("no ROS wire type for serde format {other:?}"),
    }
}

/// The wire format of `T`, traced through its `Deserialize`.
fn rec<T: for<'de> serde::Deserialize<'de>>() -> Ty {
    let mut tracer = Tracer::new(TracerConfig::default());
    let samples = Samples::new();
    let (format, _) = tracer.trace_type::<T>(&samples).expect("trace");
    let reg = tracer.registry().expect("registry");
    flatten(&format, &reg)
}

fn msg_text(pkg_type: &str) -> String {
    let (pkg, ty) = pkg_type.split_once('/').expect("pkg/Type");
    let root = env!("CARGO_MANIFEST_DIR");
    let path = if pkg == "continuum_msgs" {
        format!("{root}/msg/msg/{ty}.msg")
    } else {
        format!("{root}/src/bus/record/defs/{pkg}/{ty}.msg")
    };
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The fields of a `.msg` text (constants are not on the wire; a default value after the name is ignored).
fn parse_fields(text: &str, pkg: &str) -> Ty {
    let mut fields = vec![];
    for line in text.lines() {
        let line = line.split('#').next().unwrap().trim();
        if line.is_empty() {
            continue;
        }
        let mut it = line.split_whitespace();
        let ty = it.next().unwrap();
        let rest: String = it.collect::<Vec<_>>().join(" ");
        if rest.contains('=') {
            continue; // a constant: not on the wire
        }
        let name = rest.split_whitespace().next().expect("field name");
        fields.push((name.to_string(), parse_type(ty, pkg)));
    }
    if fields.is_empty() {
        // rosidl gives an empty structure one member (what goes on the wire)
        fields.push((
            "structure_needs_at_least_one_member".into(),
            Ty::Prim("uint8"),
        ));
    }
    Ty::Struct(fields)
}

fn parse_msg(pkg_type: &str) -> Ty {
    let pkg = pkg_type.split('/').next().unwrap();
    parse_fields(&msg_text(pkg_type), pkg)
}

/// The request and response of `pkg/Srv`.
fn parse_srv(pkg_type: &str) -> (Ty, Ty) {
    let (pkg, ty) = pkg_type.split_once('/').expect("pkg/Type");
    let path = format!(
        "{}/src/bus/record/defs/{pkg}/{ty}.srv",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let at = text
        .lines()
        .position(|l| l.trim() == "---")
        .expect("--- in a .srv");
    let lines: Vec<&str> = text.lines().collect();
    (
        parse_fields(&lines[..at].join("\n"), pkg),
        parse_fields(&lines[at + 1..].join("\n"), pkg),
    )
}

fn parse_type(t: &str, pkg: &str) -> Ty {
    if let Some(base) = t.strip_suffix("[]") {
        return Ty::Seq(Box::new(parse_type(base, pkg)));
    }
    if let Some((base, n)) = t.strip_suffix(']').and_then(|s| s.split_once('[')) {
        assert!(
            !n.starts_with("<="),
            "bounded arrays are not used here: {t}"
        );
        return Ty::Fixed(
            Box::new(parse_type(base, pkg)),
            n.parse().expect("array size"),
        );
    }
    match t {
        "bool" | "int8" | "int16" | "int32" | "int64" | "uint8" | "uint16" | "uint32"
        | "uint64" | "float32" | "float64" | "string" => Ty::Prim(match t {
            "bool" => "bool",
            "int8" => "int8",
            "int16" => "int16",
            "int32" => "int32",
            "int64" => "int64",
            "uint8" => "uint8",
            "uint16" => "uint16",
            "uint32" => "uint32",
            "uint64" => "uint64",
            "float32" => "float32",
            "float64" => "float64",
            _ => "string",
        }),
        // ROS 2 maps `byte` and `char` to octet / uint8 in CDR.
        "byte" | "char" => Ty::Prim("uint8"),
        "Header" => parse_msg("std_msgs/Header"),
        "time" => parse_msg("builtin_interfaces/Time"),
        "duration" => parse_msg("builtin_interfaces/Duration"),
        other if other.contains('/') => parse_msg(other),
        other => parse_msg(&format!("{pkg}/{other}")),
    }
}

fn check<T: for<'de> serde::Deserialize<'de>>(pkg_type: &str) {
    let rust = rec::<T>();
    let msg = parse_msg(pkg_type);
    assert_eq!(
        rust, msg,
        "{pkg_type}: Rust struct and .msg definition differ\nrust: {rust:#?}\nmsg: {msg:#?}"
    );
}

#[test]
fn standard_types_match_their_upstream_definitions() {
    assert_eq!(
        (JointState::PACKAGE, JointState::NAME),
        ("sensor_msgs", "JointState")
    );
    check::<JointState>("sensor_msgs/JointState");
    check::<DiagnosticArray>("diagnostic_msgs/DiagnosticArray");
    check::<Marker>("visualization_msgs/Marker");
    check::<Float64>("std_msgs/Float64");
    check::<PointStamped>("geometry_msgs/PointStamped");
    check::<Clock>("rosgraph_msgs/Clock");
}

#[test]
fn lifecycle_types_match_lifecycle_msgs() {
    check::<lifecycle::TransitionEvent>("lifecycle_msgs/TransitionEvent");
    check::<lifecycle::TransitionDescription>("lifecycle_msgs/TransitionDescription");
    let pairs = [
        (
            "lifecycle_msgs/ChangeState",
            rec::<lifecycle::ChangeStateRequest>(),
            rec::<lifecycle::ChangeStateResponse>(),
        ),
        (
            "lifecycle_msgs/GetState",
            rec::<lifecycle::EmptyRequest>(),
            rec::<lifecycle::GetStateResponse>(),
        ),
        (
            "lifecycle_msgs/GetAvailableStates",
            rec::<lifecycle::EmptyRequest>(),
            rec::<lifecycle::GetAvailableStatesResponse>(),
        ),
        (
            "lifecycle_msgs/GetAvailableTransitions",
            rec::<lifecycle::EmptyRequest>(),
            rec::<lifecycle::GetAvailableTransitionsResponse>(),
        ),
    ];
    for (srv, req, resp) in pairs {
        let (want_req, want_resp) = parse_srv(srv);
        assert_eq!(req, want_req, "{srv} request");
        assert_eq!(resp, want_resp, "{srv} response");
    }
}

#[test]
fn our_types_match_msg() {
    check::<ShoulderSetpoint>("continuum_msgs/ShoulderSetpoint");
    check::<ShoulderControllerState>("continuum_msgs/ShoulderControllerState");
    check::<RodControllerState>("continuum_msgs/RodControllerState");
    check::<BackboneSetpoint>("continuum_msgs/BackboneSetpoint");
    check::<ModuleWrenches>("continuum_msgs/ModuleWrenches");
    check::<SpatialSetpoint>("continuum_msgs/SpatialSetpoint");
    check::<SpatialModuleWrenches>("continuum_msgs/SpatialModuleWrenches");
}

/// `uint8 NAME=value` for every (name, value) in the `.msg` text of `pkg_type`, and no other constant.
fn constants_are(pkg_type: &str, want: &[(&str, u8)]) {
    let text = msg_text(pkg_type);
    let consts: Vec<(String, u8)> = text
        .lines()
        .filter_map(|l| {
            let l = l.split('#').next()?.trim();
            let (lhs, v) = l.split_once('=')?;
            Some((
                lhs.split_whitespace().nth(1)?.to_string(),
                v.trim().parse().ok()?,
            ))
        })
        .collect();
    let mut w: Vec<(String, u8)> = want.iter().map(|(n, v)| (n.to_string(), *v)).collect();
    w.sort();
    w.dedup();
    let mut c = consts.clone();
    c.sort();
    assert_eq!(c, w, "{pkg_type}: constants in the .msg vs in Rust");
}

/// The mode and code constants in Rust equal the constants declared in the `.msg` files (all of them).
#[test]
fn constants_match_msg() {
    use continuum_control::control::spatial::{SPATIAL_PARAM_HELIX, SPATIAL_PARAM_MODAL};
    use continuum_control::model::backbone::trajectory::{param_code, source_code};
    constants_are(
        "continuum_msgs/ShoulderControllerState",
        &[
            ("MODE_DISABLED", shoulder_mode::DISABLED),
            ("MODE_COMPUTED_TORQUE", shoulder_mode::COMPUTED_TORQUE),
            ("MODE_PD", shoulder_mode::PD),
            ("MODE_SAFE", shoulder_mode::SAFE),
        ],
    );
    constants_are(
        "continuum_msgs/RodControllerState",
        &[
            ("MODE_DISABLED", rod_mode::DISABLED),
            ("MODE_ACTIVE", rod_mode::ACTIVE),
            ("MODE_SAFE", rod_mode::SAFE),
        ],
    );
    constants_are(
        "continuum_msgs/BackboneSetpoint",
        &[
            ("PARAM_ARC", param_code::ARC),
            ("PARAM_BESSEL", param_code::BESSEL),
            ("PARAM_TUNNEL", param_code::TUNNEL),
            ("SOURCE_STATIC", source_code::STATIC),
            ("SOURCE_TIP_PATH", source_code::TIP_PATH),
            ("SOURCE_TUNNEL", source_code::TUNNEL),
            ("SOURCE_GOAL", source_code::GOAL),
            ("STATUS_OK", backbone_status::OK),
            ("STATUS_HOLDING", backbone_status::HOLDING),
        ],
    );
    let snake = [
        ("MODE_WAITING", snake_mode::WAITING),
        ("MODE_ACTIVE", snake_mode::ACTIVE),
        ("MODE_HOLD", snake_mode::HOLD),
        ("MODE_SAFE", snake_mode::SAFE),
        ("MODE_DISABLED", snake_mode::DISABLED),
    ];
    constants_are("continuum_msgs/ModuleWrenches", &snake);
    constants_are("continuum_msgs/SpatialModuleWrenches", &snake);
    constants_are(
        "continuum_msgs/SpatialSetpoint",
        &[
            ("PARAM_HELIX", spatial_param::HELIX),
            ("PARAM_HELIX", SPATIAL_PARAM_HELIX),
            ("PARAM_SPATIAL_MODAL", spatial_param::SPATIAL_MODAL),
            ("PARAM_SPATIAL_MODAL", SPATIAL_PARAM_MODAL),
            ("SOURCE_STATIC", source_code::STATIC),
            ("SOURCE_TIP_PATH", source_code::TIP_PATH),
            ("SOURCE_GOAL", source_code::GOAL),
            ("STATUS_OK", backbone_status::OK),
            ("STATUS_HOLDING", backbone_status::HOLDING),
        ],
    );
    // lifecycle ids: the state machine's tables against lifecycle_msgs' constants
    let text = msg_text("lifecycle_msgs/State");
    for (id, label) in lifecycle::STATES {
        if id == 0 {
            assert!(text.contains("uint8 PRIMARY_STATE_UNKNOWN = 0"));
            continue;
        }
        let upper = label.to_uppercase();
        assert!(
            text.contains(&format!("_STATE_{upper} = {id}")),
            "state {label} = {id} not in lifecycle_msgs/State.msg"
        );
    }
}

/// Every .msg file in msg/ has a Rust mirror checked above.
#[test]
fn every_msg_file_is_mirrored() {
    let mirrored = [
        "ShoulderSetpoint",
        "ShoulderControllerState",
        "RodControllerState",
        "BackboneSetpoint",
        "ModuleWrenches",
        "SpatialSetpoint",
        "SpatialModuleWrenches",
    ];
    let dir = format!("{}/msg/msg", env!("CARGO_MANIFEST_DIR"));
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let stem = p.file_stem().unwrap().to_string_lossy().to_string();
        assert!(
            mirrored.contains(&stem.as_str()),
            "{stem}.msg has no drift check in tests/msg_drift.rs"
        );
    }
}

/// The tracer distinguishes what it must (a self-check, so the comparisons above can fail).
#[test]
fn the_tracer_sees_order_sizes_types_and_names() {
    #[derive(serde::Deserialize)]
    #[allow(dead_code)]
    struct A {
        x: [f64; 3],
        y: u8,
        z: Vec<String>,
    }
    #[derive(serde::Deserialize)]
    #[allow(dead_code)]
    struct B {
        y: u8,
        x: [f64; 3],
        z: Vec<String>,
    }
    #[derive(serde::Deserialize)]
    #[allow(dead_code)]
    struct C {
        x: [f64; 4],
        y: u8,
        z: Vec<String>,
    }
    #[derive(serde::Deserialize)]
    #[allow(dead_code)]
    struct D {
        x: [f32; 3],
        y: u8,
        z: Vec<String>,
    }
    #[derive(serde::Deserialize)]
    #[allow(dead_code)]
    struct E {
        x: [f64; 3],
        w: u8,
        z: Vec<String>,
    }
    #[derive(serde::Deserialize)]
    #[allow(dead_code)]
    struct F {
        x: [f64; 3],
        y: u8,
        z: Vec<u8>,
    }
    let a = rec::<A>();
    assert_eq!(a, parse_fields("float64[3] x\nuint8 y\nstring[] z\n", "p"));
    for other in [rec::<B>(), rec::<C>(), rec::<D>(), rec::<E>(), rec::<F>()] {
        assert_ne!(a, other);
    }
}
