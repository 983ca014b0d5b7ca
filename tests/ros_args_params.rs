//! `--ros-args` → `ParamTable::apply_startup` end to end, with real parameter files.

use std::path::PathBuf;

use continuum_control::bus::params::{ParamError, ParamSpec, ParamTable, ParamValue};
use continuum_control::bus::ros_args;

fn write(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("continuum_params_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn table() -> ParamTable {
    ParamTable::new(vec![
        ParamSpec::double("kp", 100.0, 0.0..=1e6, "position gain, N·m/rad"),
        ParamSpec::double("gains.kd", 5.0, 0.0..=1e3, "N·m·s/rad"),
        ParamSpec::int("n_modules", 4, 1..=32, "modules").read_only(),
        ParamSpec::double_array("q_home", vec![0.0; 2], Some(2), -3.2..=3.2, "rad"),
        ParamSpec::string("mode", "position", &["position", "torque"], "control mode"),
    ])
    .unwrap()
}

#[test]
fn files_then_overrides_win_in_order() {
    let a = write(
        "a.yaml",
        "/**:\n  ros__parameters:\n    use_sim_time: true\n    kp: 1.0\n\
         ctrl:\n  ros__parameters:\n    kp: 2.0\n    n_modules: 8\n    gains: {kd: 7}\n",
    );
    let b = write(
        "b.yaml",
        "/robot/ctrl:\n  ros__parameters:\n    kp: 3\n    q_home: [0.5, -0.5]\n",
    );
    let args = ros_args::parse(
        [
            "--ros-args",
            "-r",
            "__node:=ctrl",
            "-r",
            "__ns:=/robot",
            "--params-file",
            a.to_str().unwrap(),
            "--params-file",
            b.to_str().unwrap(),
            "-p",
            "mode:=torque",
        ]
        .map(String::from),
    )
    .unwrap();
    let mut t = table();
    t.apply_startup(&args.params_files, &args.params, &args.node_fqn("default"))
        .unwrap();
    assert_eq!(t.get_f64("kp").unwrap(), 3.0); // b.yaml (int accepted for a double) beats a.yaml
    assert_eq!(t.get_f64("gains.kd").unwrap(), 7.0);
    assert_eq!(t.get_i64("n_modules").unwrap(), 8); // read-only params can be set at start-up
    assert_eq!(t.get_f64_array("q_home").unwrap(), &[0.5, -0.5]);
    assert_eq!(t.get_str("mode").unwrap(), "torque");

    // -p beats the files
    let mut t2 = table();
    t2.apply_startup(
        &args.params_files,
        &[("kp".into(), ParamValue::Int(9))],
        "/robot/ctrl",
    )
    .unwrap();
    assert_eq!(t2.get_f64("kp").unwrap(), 9.0);
}

#[test]
fn unknown_parameter_in_own_section_fails_and_changes_nothing() {
    let f = write(
        "typo.yaml",
        "/robot/ctrl:\n  ros__parameters:\n    kp: 5.0\n    kdd: 1.0\n",
    );
    let mut t = table();
    let e = t
        .apply_startup(std::slice::from_ref(&f), &[], "/robot/ctrl")
        .unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("typo.yaml"), "{msg}");
    assert!(
        msg.contains("node `/robot/ctrl` has no parameter `kdd`"),
        "{msg}"
    );
    assert!(msg.contains("did you mean `gains.kd`"), "{msg}");
    assert_eq!(t.get_f64("kp").unwrap(), 100.0, "nothing applied on error");

    let e = t
        .apply_startup(
            &[],
            &[("kpp".into(), ParamValue::Double(1.0))],
            "/robot/ctrl",
        )
        .unwrap_err();
    assert!(
        matches!(e, ParamError::Unknown { ref suggestion, .. } if suggestion.as_deref() == Some("kp"))
    );
}

#[test]
fn out_of_range_in_file_names_file_and_value() {
    let f = write("range.yaml", "ctrl:\n  ros__parameters:\n    kp: -3\n");
    let e = table()
        .apply_startup(&[f], &[], "/ctrl")
        .unwrap_err()
        .to_string();
    assert!(
        e.ends_with("parameter `kp` = -3 is outside the allowed range [0, 1000000]"),
        "{e}"
    );
    assert!(e.contains("range.yaml"), "{e}");
}

#[test]
fn bad_yaml_names_file_and_line() {
    let f = write(
        "broken.yaml",
        "ctrl:\n  ros__parameters:\n    kp: [1.0, 2.0\n    kd: 1\n",
    );
    let e = table().apply_startup(&[f], &[], "/ctrl").unwrap_err();
    match e {
        ParamError::Yaml { file, line, .. } => {
            assert!(file.ends_with("broken.yaml"));
            assert!(line.is_some());
        }
        other => panic!("{other}"),
    }
    let e = table()
        .apply_startup(&[PathBuf::from("/nonexistent/x.yaml")], &[], "/ctrl")
        .unwrap_err();
    assert!(matches!(e, ParamError::Io { .. }), "{e}");
}

#[test]
fn sections_for_other_nodes_are_ignored() {
    let f = write(
        "other.yaml",
        "other_node:\n  ros__parameters:\n    whatever: 1\n    kp: 55.0\n",
    );
    let mut t = table();
    t.apply_startup(&[f], &[], "/ctrl").unwrap();
    assert_eq!(t.get_f64("kp").unwrap(), 100.0);
}
