//! The Rust wire structs must match `msg/msg/*.msg` (and the upstream standard definitions) field for field:
//! names, order, types and fixed array sizes. A schema-recording serde `Serializer` walks a sample value of each
//! struct and yields its field list; the `.msg` text is parsed independently; the two must be equal.
//! Renaming, reordering, retyping or resizing a field on either side fails this test.

use continuum_control::bus::msgs::*;
use serde::ser::{self, Serialize};
use std::fmt;

/// A flattened field type.
#[derive(Debug, Clone, PartialEq)]
enum Ty {
    Prim(&'static str),
    Fixed(Box<Ty>, usize),
    Seq(Box<Ty>),
    Struct(Vec<(String, Ty)>),
}

#[derive(Debug)]
struct SchemaErr(String);
impl fmt::Display for SchemaErr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for SchemaErr {}
impl ser::Error for SchemaErr {
    fn custom<T: fmt::Display>(m: T) -> Self {
        SchemaErr(m.to_string())
    }
}

struct Rec;
struct SeqRec {
    elems: Vec<Ty>,
    fixed: Option<usize>,
}
struct StructRec {
    fields: Vec<(String, Ty)>,
}

fn rec<T: Serialize + ?Sized>(v: &T) -> Ty {
    v.serialize(Rec).expect("schema recording")
}

impl ser::Serializer for Rec {
    type Ok = Ty;
    type Error = SchemaErr;
    type SerializeSeq = SeqRec;
    type SerializeTuple = SeqRec;
    type SerializeTupleStruct = SeqRec;
    type SerializeTupleVariant = ser::Impossible<Ty, SchemaErr>;
    type SerializeMap = ser::Impossible<Ty, SchemaErr>;
    type SerializeStruct = StructRec;
    type SerializeStructVariant = ser::Impossible<Ty, SchemaErr>;
    fn serialize_bool(self, _: bool) -> Result<Ty, SchemaErr> {
        Ok(Ty::Prim("bool"))
    }
    fn serialize_i8(self, _: i8) -> Result<Ty, SchemaErr> {
        Ok(Ty::Prim("int8"))
    }
    fn serialize_i16(self, _: i16) -> Result<Ty, SchemaErr> {
        Ok(Ty::Prim("int16"))
    }
    fn serialize_i32(self, _: i32) -> Result<Ty, SchemaErr> {
        Ok(Ty::Prim("int32"))
    }
    fn serialize_i64(self, _: i64) -> Result<Ty, SchemaErr> {
        Ok(Ty::Prim("int64"))
    }
    fn serialize_u8(self, _: u8) -> Result<Ty, SchemaErr> {
        Ok(Ty::Prim("uint8"))
    }
    fn serialize_u16(self, _: u16) -> Result<Ty, SchemaErr> {
        Ok(Ty::Prim("uint16"))
    }
    fn serialize_u32(self, _: u32) -> Result<Ty, SchemaErr> {
        Ok(Ty::Prim("uint32"))
    }
    fn serialize_u64(self, _: u64) -> Result<Ty, SchemaErr> {
        Ok(Ty::Prim("uint64"))
    }
    fn serialize_f32(self, _: f32) -> Result<Ty, SchemaErr> {
        Ok(Ty::Prim("float32"))
    }
    fn serialize_f64(self, _: f64) -> Result<Ty, SchemaErr> {
        Ok(Ty::Prim("float64"))
    }
    fn serialize_char(self, _: char) -> Result<Ty, SchemaErr> {
        Err(SchemaErr("char has no ROS type".into()))
    }
    fn serialize_str(self, _: &str) -> Result<Ty, SchemaErr> {
        Ok(Ty::Prim("string"))
    }
    fn serialize_bytes(self, _: &[u8]) -> Result<Ty, SchemaErr> {
        Ok(Ty::Seq(Box::new(Ty::Prim("uint8"))))
    }
    fn serialize_none(self) -> Result<Ty, SchemaErr> {
        Err(SchemaErr("Option has no ROS type".into()))
    }
    fn serialize_some<T: Serialize + ?Sized>(self, _: &T) -> Result<Ty, SchemaErr> {
        Err(SchemaErr("Option has no ROS type".into()))
    }
    fn serialize_unit(self) -> Result<Ty, SchemaErr> {
        Err(SchemaErr("unit".into()))
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<Ty, SchemaErr> {
        Err(SchemaErr("unit struct".into()))
    }
    fn serialize_unit_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
    ) -> Result<Ty, SchemaErr> {
        Err(SchemaErr("enum".into()))
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<Ty, SchemaErr> {
        v.serialize(Rec)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<Ty, SchemaErr> {
        Err(SchemaErr("enum".into()))
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<SeqRec, SchemaErr> {
        Ok(SeqRec {
            elems: vec![],
            fixed: None,
        })
    }
    fn serialize_tuple(self, len: usize) -> Result<SeqRec, SchemaErr> {
        Ok(SeqRec {
            elems: vec![],
            fixed: Some(len),
        })
    }
    fn serialize_tuple_struct(self, _: &'static str, len: usize) -> Result<SeqRec, SchemaErr> {
        Ok(SeqRec {
            elems: vec![],
            fixed: Some(len),
        })
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, SchemaErr> {
        Err(SchemaErr("enum".into()))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, SchemaErr> {
        Err(SchemaErr("map has no ROS type".into()))
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<StructRec, SchemaErr> {
        Ok(StructRec { fields: vec![] })
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, SchemaErr> {
        Err(SchemaErr("enum".into()))
    }
}

impl SeqRec {
    fn finish(self) -> Result<Ty, SchemaErr> {
        let first = self.elems.first().cloned().ok_or_else(|| {
            SchemaErr("empty sequence in sample: give every Vec one element".into())
        })?;
        if self.elems.iter().any(|e| *e != first) {
            return Err(SchemaErr("heterogeneous sequence".into()));
        }
        Ok(match self.fixed {
            Some(n) => Ty::Fixed(Box::new(first), n),
            None => Ty::Seq(Box::new(first)),
        })
    }
}
impl ser::SerializeSeq for SeqRec {
    type Ok = Ty;
    type Error = SchemaErr;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), SchemaErr> {
        self.elems.push(v.serialize(Rec)?);
        Ok(())
    }
    fn end(self) -> Result<Ty, SchemaErr> {
        self.finish()
    }
}
impl ser::SerializeTuple for SeqRec {
    type Ok = Ty;
    type Error = SchemaErr;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), SchemaErr> {
        self.elems.push(v.serialize(Rec)?);
        Ok(())
    }
    fn end(self) -> Result<Ty, SchemaErr> {
        self.finish()
    }
}
impl ser::SerializeTupleStruct for SeqRec {
    type Ok = Ty;
    type Error = SchemaErr;
    fn serialize_field<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), SchemaErr> {
        self.elems.push(v.serialize(Rec)?);
        Ok(())
    }
    fn end(self) -> Result<Ty, SchemaErr> {
        self.finish()
    }
}
impl ser::SerializeStruct for StructRec {
    type Ok = Ty;
    type Error = SchemaErr;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        key: &'static str,
        v: &T,
    ) -> Result<(), SchemaErr> {
        self.fields.push((key.to_string(), v.serialize(Rec)?));
        Ok(())
    }
    fn end(self) -> Result<Ty, SchemaErr> {
        Ok(Ty::Struct(self.fields))
    }
}

// ---- the .msg side -------------------------------------------------------------------------------------------

/// Standard definitions we mirror (upstream text, comments and constants dropped).
fn standard(name: &str) -> Option<&'static str> {
    Some(match name {
        "builtin_interfaces/Time" => "int32 sec\nuint32 nanosec\n",
        "std_msgs/Header" => "builtin_interfaces/Time stamp\nstring frame_id\n",
        "sensor_msgs/JointState" => {
            "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
        }
        "diagnostic_msgs/KeyValue" => "string key\nstring value\n",
        "std_msgs/Float64" => "float64 data\n",
        // visualization_msgs/Marker as shipped in the ROS 2 Kilted wheels (constants dropped)
        "visualization_msgs/Marker" => {
            "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\n\
             geometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\n\
             bool frame_locked\ngeometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\n\
             sensor_msgs/CompressedImage texture\nUVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\n\
             MeshFile mesh_file\nbool mesh_use_embedded_materials\n"
        }
        "visualization_msgs/UVCoordinate" => "float32 u\nfloat32 v\n",
        "visualization_msgs/MeshFile" => "string filename\nuint8[] data\n",
        "sensor_msgs/CompressedImage" => "std_msgs/Header header\nstring format\nuint8[] data\n",
        "geometry_msgs/Pose" => "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
        "geometry_msgs/PointStamped" => "std_msgs/Header header\ngeometry_msgs/Point point\n",
        "geometry_msgs/Point" => "float64 x\nfloat64 y\nfloat64 z\n",
        "geometry_msgs/Quaternion" => "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
        "geometry_msgs/Vector3" => "float64 x\nfloat64 y\nfloat64 z\n",
        "std_msgs/ColorRGBA" => "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
        "builtin_interfaces/Duration" => "int32 sec\nuint32 nanosec\n",
        "diagnostic_msgs/DiagnosticStatus" => {
            "byte level\nstring name\nstring message\nstring hardware_id\ndiagnostic_msgs/KeyValue[] values\n"
        }
        "diagnostic_msgs/DiagnosticArray" => "std_msgs/Header header\ndiagnostic_msgs/DiagnosticStatus[] status\n",
        _ => return None,
    })
}

fn msg_text(pkg_type: &str) -> String {
    if let Some(t) = standard(pkg_type) {
        return t.to_string();
    }
    let (pkg, ty) = pkg_type.split_once('/').expect("pkg/Type");
    assert_eq!(pkg, "continuum_msgs", "unknown package in {pkg_type}");
    let path = format!("{}/msg/msg/{ty}.msg", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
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
        other if other.contains('/') => parse_msg(other),
        other => parse_msg(&format!("{pkg}/{other}")),
    }
}

fn parse_msg(pkg_type: &str) -> Ty {
    let pkg = pkg_type.split('/').next().unwrap().to_string();
    let text = msg_text(pkg_type);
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
        fields.push((name.to_string(), parse_type(ty, &pkg)));
    }
    Ty::Struct(fields)
}

fn check<T: Serialize>(sample: &T, pkg_type: &str) {
    let rust = rec(sample);
    let msg = parse_msg(pkg_type);
    assert_eq!(
        rust, msg,
        "{pkg_type}: Rust struct and .msg definition differ\nrust: {rust:#?}\nmsg: {msg:#?}"
    );
}

fn header() -> Header {
    Header {
        stamp: Time { sec: 1, nanosec: 2 },
        frame_id: "base".into(),
    }
}

#[test]
fn joint_state_matches_sensor_msgs() {
    let js = JointState {
        header: header(),
        name: vec!["leg1".into()],
        position: vec![0.1],
        velocity: vec![0.2],
        effort: vec![0.3],
    };
    check(&js, "sensor_msgs/JointState");
    assert_eq!(
        (JointState::PACKAGE, JointState::NAME),
        ("sensor_msgs", "JointState")
    );
}

#[test]
fn diagnostic_array_matches_diagnostic_msgs() {
    let d = DiagnosticArray {
        header: header(),
        status: vec![DiagnosticStatus {
            level: 0,
            name: "n".into(),
            message: "m".into(),
            hardware_id: "h".into(),
            values: vec![KeyValue {
                key: "k".into(),
                value: "v".into(),
            }],
        }],
    };
    check(&d, "diagnostic_msgs/DiagnosticArray");
}

#[test]
fn shoulder_setpoint_matches_msg() {
    check(
        &ShoulderSetpoint {
            header: header(),
            ..Default::default()
        },
        "continuum_msgs/ShoulderSetpoint",
    );
}

#[test]
fn shoulder_controller_state_matches_msg() {
    check(
        &ShoulderControllerState {
            header: header(),
            ..Default::default()
        },
        "continuum_msgs/ShoulderControllerState",
    );
}

#[test]
fn marker_matches_visualization_msgs() {
    let m = Marker {
        header: header(),
        points: vec![Point::default()],
        colors: vec![ColorRGBA::default()],
        texture: CompressedImage {
            header: header(),
            format: "png".into(),
            data: vec![0],
        },
        uv_coordinates: vec![UVCoordinate::default()],
        mesh_file: MeshFile {
            filename: "f".into(),
            data: vec![0],
        },
        ..Default::default()
    };
    check(&m, "visualization_msgs/Marker");
}

#[test]
fn rod_controller_state_and_float64_match() {
    check(
        &RodControllerState {
            header: header(),
            ..Default::default()
        },
        "continuum_msgs/RodControllerState",
    );
    check(&Float64 { data: 1.0 }, "std_msgs/Float64");
    let text = msg_text("continuum_msgs/RodControllerState");
    for (n, v) in [
        ("MODE_DISABLED", rod_mode::DISABLED),
        ("MODE_ACTIVE", rod_mode::ACTIVE),
        ("MODE_SAFE", rod_mode::SAFE),
    ] {
        assert!(
            text.contains(&format!("uint8 {n}={v}")),
            "{n} = {v} not in RodControllerState.msg"
        );
    }
}

/// The mode constants in Rust equal the constants declared in the .msg.
#[test]
fn shoulder_mode_constants_match_msg() {
    let text = msg_text("continuum_msgs/ShoulderControllerState");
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
    let want = [
        ("MODE_DISABLED", shoulder_mode::DISABLED),
        ("MODE_COMPUTED_TORQUE", shoulder_mode::COMPUTED_TORQUE),
        ("MODE_PD", shoulder_mode::PD),
        ("MODE_SAFE", shoulder_mode::SAFE),
    ];
    assert_eq!(consts.len(), want.len(), "constants in .msg: {consts:?}");
    for (n, v) in want {
        assert!(
            consts.contains(&(n.to_string(), v)),
            "{n} = {v} not in .msg: {consts:?}"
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

/// The recorder itself distinguishes what it must (a self-check, so the comparisons above can fail).
#[test]
fn recorder_sees_order_sizes_and_types() {
    #[derive(serde::Serialize)]
    struct A {
        x: [f64; 3],
        y: u8,
    }
    #[derive(serde::Serialize)]
    struct B {
        y: u8,
        x: [f64; 3],
    }
    #[derive(serde::Serialize)]
    struct C {
        x: [f64; 4],
        y: u8,
    }
    #[derive(serde::Serialize)]
    struct D {
        x: [f32; 3],
        y: u8,
    }
    let a = rec(&A { x: [0.0; 3], y: 0 });
    assert_ne!(a, rec(&B { y: 0, x: [0.0; 3] }));
    assert_ne!(a, rec(&C { x: [0.0; 4], y: 0 }));
    assert_ne!(a, rec(&D { x: [0.0; 3], y: 0 }));
}

#[test]
fn backbone_setpoint_and_point_stamped_match() {
    use continuum_control::model::backbone::trajectory::{param_code, source_code};
    check(
        &BackboneSetpoint {
            header: header(),
            coefficients: vec![1.0],
            rates: vec![1.0],
            accelerations: vec![1.0],
            frame_x: vec![1.0],
            frame_y: vec![1.0],
            frame_theta: vec![1.0],
            leg_lengths: vec![1.0],
            tunnel_segment_lengths: vec![1.0],
            tunnel_segment_curvatures: vec![1.0],
            ..Default::default()
        },
        "continuum_msgs/BackboneSetpoint",
    );
    check(
        &PointStamped {
            header: header(),
            ..Default::default()
        },
        "geometry_msgs/PointStamped",
    );
    let text = msg_text("continuum_msgs/BackboneSetpoint");
    for (n, v) in [
        ("PARAM_ARC", param_code::ARC),
        ("PARAM_BESSEL", param_code::BESSEL),
        ("PARAM_TUNNEL", param_code::TUNNEL),
        ("SOURCE_STATIC", source_code::STATIC),
        ("SOURCE_TIP_PATH", source_code::TIP_PATH),
        ("SOURCE_TUNNEL", source_code::TUNNEL),
        ("SOURCE_GOAL", source_code::GOAL),
        ("STATUS_OK", backbone_status::OK),
        ("STATUS_HOLDING", backbone_status::HOLDING),
    ] {
        assert!(
            text.contains(&format!("uint8 {n}={v}\n")),
            "{n} = {v} not in BackboneSetpoint.msg"
        );
    }
}

#[test]
fn module_wrenches_match_msg() {
    check(
        &ModuleWrenches {
            header: header(),
            force_x: vec![1.0],
            force_y: vec![1.0],
            moment: vec![1.0],
            leg_forces: vec![1.0],
            desired_lengths: vec![1.0],
            desired_rates: vec![1.0],
            cut_status: vec![1],
            ..Default::default()
        },
        "continuum_msgs/ModuleWrenches",
    );
    let text = msg_text("continuum_msgs/ModuleWrenches");
    for (n, v) in [
        ("MODE_WAITING", snake_mode::WAITING),
        ("MODE_ACTIVE", snake_mode::ACTIVE),
        ("MODE_HOLD", snake_mode::HOLD),
        ("MODE_SAFE", snake_mode::SAFE),
        ("MODE_DISABLED", snake_mode::DISABLED),
    ] {
        assert!(
            text.contains(&format!("uint8 {n}={v}\n")),
            "{n} = {v} not in ModuleWrenches.msg"
        );
    }
}

#[test]
fn spatial_setpoint_matches_msg() {
    use continuum_control::control::spatial::{SPATIAL_PARAM_HELIX, SPATIAL_PARAM_MODAL};
    use continuum_control::model::backbone::trajectory::source_code;
    check(
        &SpatialSetpoint {
            header: header(),
            coefficients: vec![1.0],
            rates: vec![1.0],
            accelerations: vec![1.0],
            frames: vec![Pose::default()],
            leg_lengths: vec![1.0],
            ..Default::default()
        },
        "continuum_msgs/SpatialSetpoint",
    );
    let text = msg_text("continuum_msgs/SpatialSetpoint");
    for (n, v) in [
        ("PARAM_HELIX", spatial_param::HELIX),
        ("PARAM_HELIX", SPATIAL_PARAM_HELIX),
        ("PARAM_SPATIAL_MODAL", spatial_param::SPATIAL_MODAL),
        ("PARAM_SPATIAL_MODAL", SPATIAL_PARAM_MODAL),
        ("SOURCE_STATIC", source_code::STATIC),
        ("SOURCE_TIP_PATH", source_code::TIP_PATH),
        ("SOURCE_GOAL", source_code::GOAL),
        ("STATUS_OK", backbone_status::OK),
        ("STATUS_HOLDING", backbone_status::HOLDING),
    ] {
        assert!(
            text.contains(&format!("uint8 {n}={v}\n")),
            "{n} = {v} not in SpatialSetpoint.msg"
        );
    }
}

#[test]
fn spatial_module_wrenches_match_msg() {
    check(
        &SpatialModuleWrenches {
            header: header(),
            force: vec![Vector3::default()],
            moment: vec![Vector3::default()],
            leg_forces: vec![1.0],
            desired_lengths: vec![1.0],
            desired_rates: vec![1.0],
            cut_status: vec![1],
            ..Default::default()
        },
        "continuum_msgs/SpatialModuleWrenches",
    );
    let text = msg_text("continuum_msgs/SpatialModuleWrenches");
    for (n, v) in [
        ("MODE_WAITING", snake_mode::WAITING),
        ("MODE_ACTIVE", snake_mode::ACTIVE),
        ("MODE_HOLD", snake_mode::HOLD),
        ("MODE_SAFE", snake_mode::SAFE),
        ("MODE_DISABLED", snake_mode::DISABLED),
    ] {
        assert!(
            text.contains(&format!("uint8 {n}={v}\n")),
            "{n} = {v} not in SpatialModuleWrenches.msg"
        );
    }
}
