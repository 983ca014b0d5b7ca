//! A bad parameter stops a node at start-up with a message naming the parameter, its value and the allowed range
//! (and `continuum launch` reports it as a node that cannot start). No DDS traffic is needed for these: the
//! parameters are validated before the participant is created.

use std::process::Command;

const CTL: &str = env!("CARGO_BIN_EXE_shoulder_controller");
const HW: &str = env!("CARGO_BIN_EXE_fake_hardware");

fn run(bin: &str, args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(bin)
        .args(args)
        .env("ROS_DOMAIN_ID", "0")
        .output()
        .expect("spawn");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

fn config(file: &str) -> String {
    format!("{}/config/{file}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn out_of_range_parameter_is_named_with_value_and_range() {
    let (code, err) = run(CTL, &["--ros-args", "-p", "kp:=-3.0"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("kp") && err.contains("-3") && err.contains("[0, 1000000]"),
        "message: {err}"
    );
}

#[test]
fn unknown_parameter_and_bad_choice_are_refused() {
    let (code, err) = run(CTL, &["--ros-args", "-p", "kq:=1.0"]);
    assert_eq!(code, Some(1));
    assert!(
        err.contains("kq") && err.contains("kp"),
        "expected a did-you-mean: {err}"
    );
    let (code, err) = run(CTL, &["--ros-args", "-p", "mode:=warp"]);
    assert_eq!(code, Some(1));
    assert!(
        err.contains("mode") && err.contains("computed_torque"),
        "message: {err}"
    );
}

#[test]
fn cross_field_check_and_params_file_errors() {
    let (code, err) = run(
        CTL,
        &[
            "--ros-args",
            "--params-file",
            &config("shoulder.yaml"),
            "-p",
            "force_min:=2000.0",
        ],
    );
    assert_eq!(code, Some(1));
    assert!(
        err.contains("force_min") && err.contains("force_max"),
        "message: {err}"
    );
    let dir = std::env::temp_dir().join(format!("cc_bad_params_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("bad.yaml");
    std::fs::write(
        &f,
        "shoulder_hardware:\n  ros__parameters:\n    mass_scale: 50.0\n",
    )
    .unwrap();
    let (code, err) = run(
        HW,
        &[
            "--ros-args",
            "-r",
            "__node:=shoulder_hardware",
            "--params-file",
            f.to_str().unwrap(),
        ],
    );
    assert_eq!(code, Some(1));
    assert!(
        err.contains("mass_scale") && err.contains("50") && err.contains("bad.yaml"),
        "message: {err}"
    );
    // geometry that makes the Jacobian singular is refused by the model's own validation
    let (code, err) = run(CTL, &["--ros-args", "-p", "geometry.platform_offset:=0.05"]);
    assert_eq!(code, Some(1));
    assert!(err.contains("platform_offset"), "message: {err}");
}

#[test]
fn the_shipped_config_is_valid_for_both_nodes() {
    // --help-like dry start is not available; instead check the file parses for each node by asking for a
    // parameter that does not exist *after* the file: the error must be about that parameter, not the file.
    for (bin, node) in [(CTL, "shoulder_controller"), (HW, "shoulder_hardware")] {
        let (code, err) = run(
            bin,
            &[
                "--ros-args",
                "-r",
                &format!("__node:={node}"),
                "--params-file",
                &config("shoulder.yaml"),
                "-p",
                "no_such_param:=1",
            ],
        );
        assert_eq!(code, Some(1));
        assert!(
            err.contains("no_such_param") && !err.contains("shoulder.yaml"),
            "{node}: {err}"
        );
    }
}
