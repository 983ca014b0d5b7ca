//! REP 2011 type descriptions of `.msg` files and their canonical JSON, the input of the RIHS01 type hash.
//!
//! What `rosidl_generator_type_description` does for a message (`serialize_individual_type_description`,
//! `extract_full_type_description`, `calculate_type_hash`), for the subset of the `.msg` language our types use:
//! a `.msg` text becomes one individual description (`type_name`, and per field its `name` and `type` =
//! `type_id` (`type_description_interfaces/msg/FieldType`), `capacity`, `string_capacity`,
//! `nested_type_name`); constants, comments and default values are not part of it. The full description of a
//! type is its own description plus every type it references, transitively, sorted by name; the hash is
//! `RIHS01_` + the hex SHA-256 of that, written as Python's `json.dumps(..., separators=(", ", ": "))` writes it.
//!
//! This file has no dependencies: `build.rs` includes it (`#[path]`) to compute the table of hashes the crate
//! embeds ([`crate::bus::record::defs`]), and the crate compiles it as a module for its unit tests.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

/// One field of an individual type description.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    /// The field name.
    pub name: String,
    /// `FieldType` id (e.g. 11 = double, 159 = unbounded sequence of double).
    pub type_id: u8,
    /// Size of a fixed array or bound of a bounded sequence, else 0.
    pub capacity: u64,
    /// Bound of a bounded string (or of the strings of an array of them), else 0.
    pub string_capacity: u64,
    /// `pkg/msg/Type` of a nested type, else empty.
    pub nested_type_name: String,
}

/// The individual type description of one message type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TypeDesc {
    /// `pkg/msg/Type`.
    pub type_name: String,
    /// The fields, in `.msg` order.
    pub fields: Vec<Field>,
}

/// `FieldType` id of a `.msg` primitive (rosidl_adapter's `.msg` → IDL mapping: `char` is `uint8`, `byte` is
/// `octet`), `None` for a nested type.
fn primitive_id(base: &str) -> Option<u8> {
    Some(match base {
        "int8" => 2,
        "uint8" | "char" => 3,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "bool" => 15,
        "byte" => 16,
        "string" => 17,
        "wstring" => 18,
        _ => return None,
    })
}

fn parse_bound(s: &str, what: &str) -> Result<u64, String> {
    s.trim()
        .parse::<u64>()
        .map_err(|e| format!("{what} `{s}`: {e}"))
}

/// The [`Field`] of a `.msg` field type (`float64[3]`, `string<=8[]`, `Header`, `geometry_msgs/Point[<=4]`)
/// in package `pkg`.
pub fn field_type(type_string: &str, pkg: &str, name: &str) -> Result<Field, String> {
    // array suffix: [] unbounded sequence, [N] array, [<=N] bounded sequence
    let (base, suffix, capacity) = match type_string.find('[') {
        Some(i) => {
            let inner = type_string[i + 1..]
                .strip_suffix(']')
                .ok_or_else(|| format!("field {name}: bad array type `{type_string}`"))?;
            let (add, cap) = if inner.is_empty() {
                (144, 0)
            } else if let Some(b) = inner.strip_prefix("<=") {
                (96, parse_bound(b, "sequence bound")?)
            } else {
                (48, parse_bound(inner, "array size")?)
            };
            (&type_string[..i], add, cap)
        }
        None => (type_string, 0, 0),
    };
    let (base, string_capacity) = match base.split_once("<=") {
        Some((b, bound)) => {
            if b != "string" && b != "wstring" {
                return Err(format!(
                    "field {name}: only strings can be bounded: `{type_string}`"
                ));
            }
            (b, parse_bound(bound, "string bound")?)
        }
        None => (base, 0),
    };
    let (value_id, nested_type_name) = match primitive_id(base) {
        Some(id) if string_capacity > 0 => (id + 4, String::new()), // 21 / 22: bounded (w)string
        Some(id) => (id, String::new()),
        None => {
            let full = match base.split('/').collect::<Vec<_>>().as_slice() {
                [ty] => format!("{pkg}/msg/{ty}"),
                [p, ty] => format!("{p}/msg/{ty}"),
                [p, "msg", ty] => format!("{p}/msg/{ty}"),
                _ => return Err(format!("field {name}: bad type `{type_string}`")),
            };
            (1, full)
        }
    };
    Ok(Field {
        name: name.to_string(),
        type_id: value_id + suffix,
        capacity,
        string_capacity,
        nested_type_name,
    })
}

/// The individual description of `pkg/msg/ty` from its `.msg` text, parsed as rosidl_adapter does: a comment
/// starts at the first `#`; a line is `type name [default]` or a constant `type NAME=value` (skipped); a message
/// without fields gets rosidl's placeholder `uint8 structure_needs_at_least_one_member`.
pub fn parse_msg(pkg: &str, ty: &str, text: &str) -> Result<TypeDesc, String> {
    let type_name = format!("{pkg}/msg/{ty}");
    let mut fields = Vec::new();
    for (no, line) in text.replace('\t', " ").lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim_end();
        let line = line.trim_start();
        if line.is_empty() {
            continue;
        }
        let (type_string, rest) = line.split_once(' ').unwrap_or((line, ""));
        let rest = rest.trim_start();
        if rest.is_empty() {
            return Err(format!("{type_name} line {}: no field name", no + 1));
        }
        if rest.contains('=') {
            continue; // a constant
        }
        let name = rest.split(' ').next().unwrap_or(rest);
        fields.push(
            field_type(type_string, pkg, name)
                .map_err(|e| format!("{type_name} line {}: {e}", no + 1))?,
        );
    }
    if fields.is_empty() {
        fields.push(field_type(
            "uint8",
            pkg,
            "structure_needs_at_least_one_member",
        )?);
    }
    Ok(TypeDesc { type_name, fields })
}

/// The individual descriptions of service `pkg/srv/ty` from its `.srv` text, as rosidl builds them
/// (`add_srv`): the service type (fields `request_message`, `response_message`, `event_message`),
/// `<ty>_Request` and `<ty>_Response` (the two halves of the text around the `---` line) and `<ty>_Event`
/// (`info: service_msgs/msg/ServiceEventInfo`, `request` and `response` as sequences of at most one).
pub fn parse_srv(pkg: &str, ty: &str, text: &str) -> Result<Vec<TypeDesc>, String> {
    let mut halves = vec![String::new()];
    for line in text.lines() {
        if line.trim() == "---" {
            halves.push(String::new());
        } else {
            let h = halves.last_mut().expect("one half");
            h.push_str(line);
            h.push('\n');
        }
    }
    let [request, response] = halves.as_slice() else {
        return Err(format!(
            "{pkg}/srv/{ty}: want one `---` line, found {}",
            halves.len() - 1
        ));
    };
    let name = |suffix: &str| format!("{pkg}/srv/{ty}{suffix}");
    let nested = |field: &str, type_id: u8, capacity: u64, nested: String| Field {
        name: field.to_string(),
        type_id,
        capacity,
        string_capacity: 0,
        nested_type_name: nested,
    };
    let mut req = parse_msg(pkg, &format!("{ty}_Request"), request)?;
    let mut resp = parse_msg(pkg, &format!("{ty}_Response"), response)?;
    req.type_name = name("_Request");
    resp.type_name = name("_Response");
    let event = TypeDesc {
        type_name: name("_Event"),
        fields: vec![
            nested("info", 1, 0, "service_msgs/msg/ServiceEventInfo".into()),
            nested("request", 97, 1, name("_Request")),
            nested("response", 97, 1, name("_Response")),
        ],
    };
    let srv = TypeDesc {
        type_name: name(""),
        fields: vec![
            nested("request_message", 1, 0, name("_Request")),
            nested("response_message", 1, 0, name("_Response")),
            nested("event_message", 1, 0, name("_Event")),
        ],
    };
    Ok(vec![srv, req, resp, event])
}

fn json_str(out: &mut String, s: &str) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 || (c as u32) > 0x7e => {
                // ensure_ascii: \uXXXX (UTF-16 units)
                let mut buf = [0u16; 2];
                for u in c.encode_utf16(&mut buf) {
                    let _ = write!(out, "\\u{u:04x}");
                }
            }
            c => out.push(c),
        }
    }
    out.push('"');
}

fn json_individual(out: &mut String, d: &TypeDesc) {
    out.push_str("{\"type_name\": ");
    json_str(out, &d.type_name);
    out.push_str(", \"fields\": [");
    for (i, f) in d.fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        out.push_str("{\"name\": ");
        json_str(out, &f.name);
        let _ = write!(
            out,
            ", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \"nested_type_name\": ",
            f.type_id, f.capacity, f.string_capacity
        );
        json_str(out, &f.nested_type_name);
        out.push_str("}}");
    }
    out.push_str("]}");
}

/// The canonical JSON of the full type description of `root` (the text whose SHA-256 is the RIHS01 hash):
/// `{"type_description": <root>, "referenced_type_descriptions": [<every referenced type, sorted by name>]}`,
/// default values left out. `types` must hold `root` and everything it references.
pub fn hashable_json(root: &str, types: &BTreeMap<String, TypeDesc>) -> Result<String, String> {
    let top = types
        .get(root)
        .ok_or_else(|| format!("no description of {root}"))?;
    let mut refs = BTreeSet::new();
    let mut queue: Vec<&str> = top
        .fields
        .iter()
        .map(|f| f.nested_type_name.as_str())
        .filter(|n| !n.is_empty())
        .collect();
    while let Some(n) = queue.pop() {
        if refs.insert(n.to_string()) {
            let d = types
                .get(n)
                .ok_or_else(|| format!("no description of {n} (referenced by {root})"))?;
            queue.extend(
                d.fields
                    .iter()
                    .map(|f| f.nested_type_name.as_str())
                    .filter(|n| !n.is_empty()),
            );
        }
    }
    let mut out = String::from("{\"type_description\": ");
    json_individual(&mut out, top);
    out.push_str(", \"referenced_type_descriptions\": [");
    for (i, n) in refs.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        json_individual(&mut out, &types[n]);
    }
    out.push_str("]}");
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_types_follow_field_type_msg() {
        let f = |t: &str| field_type(t, "p", "x").unwrap();
        assert_eq!(f("float64").type_id, 11);
        assert_eq!(f("char").type_id, 3);
        assert_eq!(f("byte").type_id, 16);
        let a = f("float64[3]");
        assert_eq!((a.type_id, a.capacity), (59, 3));
        let s = f("string[]");
        assert_eq!((s.type_id, s.capacity), (161, 0));
        let b = f("string<=8[<=4]");
        assert_eq!((b.type_id, b.capacity, b.string_capacity), (117, 4, 8));
        assert_eq!(f("wstring<=3").type_id, 22);
        let n = f("Header");
        assert_eq!(
            (n.type_id, n.nested_type_name.as_str()),
            (1, "p/msg/Header")
        );
        let m = f("std_msgs/Header[]");
        assert_eq!(
            (m.type_id, m.nested_type_name.as_str()),
            (145, "std_msgs/msg/Header")
        );
        assert!(field_type("int32<=3", "p", "x").is_err());
    }

    #[test]
    fn constants_comments_and_defaults_are_not_fields() {
        let d = parse_msg(
            "p",
            "T",
            "# c\nuint8 A=1\nint32 B = 2\nstring S='#'\nfloat64 x 1.5 # d\n\tint8 y\n",
        )
        .unwrap();
        let names: Vec<&str> = d.fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["x", "y"]);
        let empty = parse_msg("p", "E", "# only a comment\nint8 C=1\n").unwrap();
        assert_eq!(empty.fields[0].name, "structure_needs_at_least_one_member");
    }

    #[test]
    fn json_is_pythons_with_sorted_references() {
        let mut types = BTreeMap::new();
        for (ty, text) in [
            ("A", "p/C c\np/B b\n"),
            ("B", "int32 i\n"),
            ("C", "B[] bs\n"),
        ] {
            let d = parse_msg("p", ty, text).unwrap();
            types.insert(d.type_name.clone(), d);
        }
        let j = hashable_json("p/msg/A", &types).unwrap();
        assert!(j.starts_with(
            "{\"type_description\": {\"type_name\": \"p/msg/A\", \"fields\": [{\"name\": \"c\", \"type\": \
             {\"type_id\": 1, \"capacity\": 0, \"string_capacity\": 0, \"nested_type_name\": \"p/msg/C\"}}"
        ));
        let b = j.find("\"type_name\": \"p/msg/B\"").unwrap();
        let c = j.find("\"type_name\": \"p/msg/C\"").unwrap();
        assert!(b < c, "{j}");
        assert!(
            j.ends_with("\"nested_type_name\": \"p/msg/B\"}}]}]}"),
            "{j}"
        );
        assert!(hashable_json("p/msg/X", &types).is_err());
    }

    #[test]
    fn a_service_is_four_types() {
        let v = parse_srv("p", "S", "string[] names\n---\nParameterValue[] values\n").unwrap();
        let names: Vec<&str> = v.iter().map(|d| d.type_name.as_str()).collect();
        assert_eq!(
            names,
            [
                "p/srv/S",
                "p/srv/S_Request",
                "p/srv/S_Response",
                "p/srv/S_Event"
            ]
        );
        assert_eq!(v[2].fields[0].nested_type_name, "p/msg/ParameterValue");
        assert_eq!((v[3].fields[1].type_id, v[3].fields[1].capacity), (97, 1));
        assert!(parse_srv("p", "S", "int8 a\n").is_err());
    }
}
