//! `continuum torques` as a user runs it: JSON shape, statics against the exact weight of the distal arc and its
//! moment (classical arc centroid), closed form = quadrature, and bad input naming the field and the range.

use std::process::Command;

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_continuum"))
        .args(args)
        .output()
        .expect("run continuum")
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = run(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn statics_are_the_weight_of_the_distal_arc() {
    let (a1, a2, rho, n) = (1.2f64, 1.1f64, 2.0f64, 8usize);
    let v = json(&[
        "torques",
        "--param",
        "arc",
        "--coeffs",
        "1.2,1.1",
        "--rates",
        "0,0",
        "--accels",
        "0,0",
        "--modules",
        "8",
        "--density",
        "2",
        "--gravity",
        "0,-9.81",
        "--width",
        "0.05",
        "--json",
    ]);
    let force = v["force"].as_array().unwrap();
    let moment = floats(&v["moment"]);
    let legs = floats(&v["member_forces"]);
    assert_eq!((force.len(), moment.len(), legs.len()), (n, n, 3 * n));
    assert!(legs.iter().all(|f| f.is_finite()));
    let r = a2 / a1;
    for i in 0..n {
        let sigma = i as f64 / n as f64;
        let w = rho * (1.0 - sigma) * 9.81; // weight of the distal part (N), pointing −y
        let f = floats(&force[i]);
        assert!(
            f[0].abs() < 1e-12 && (f[1] - w).abs() < 1e-12,
            "cut {i}: {f:?}"
        );
        // centroid of the arc from angle a1σ to a1 about the centre (0, R): R sin(Δ/2)/(Δ/2) along the bisector
        let (pm, half) = (0.5 * a1 * (1.0 + sigma), 0.5 * a1 * (1.0 - sigma));
        let cx = r * pm.sin() * half.sin() / half;
        let xs = r * (a1 * sigma).sin();
        // M = −(c − x_σ) × (0, −w) = (c_x − x_σ) w
        assert!(
            (moment[i] - (cx - xs) * w).abs() < 1e-12,
            "cut {i}: {} vs {}",
            moment[i],
            (cx - xs) * w
        );
    }
}

#[test]
fn closed_form_equals_quadrature_from_the_command_line() {
    let base = [
        "torques",
        "--param",
        "arc",
        "--coeffs",
        "-0.8,0.9",
        "--rates",
        "0.7,-0.2",
        "--accels",
        "1.5,2",
        "--modules",
        "5",
        "--density",
        "1.5",
        "--payload",
        "0.2",
        "--json",
    ];
    let cf = json(&base);
    let mut q = base.to_vec();
    q.extend(["--method", "quadrature"]);
    let q = json(&q);
    let (mc, mq) = (floats(&cf["moment"]), floats(&q["moment"]));
    for (x, y) in mc.iter().zip(&mq) {
        assert!((x - y).abs() < 1e-12 * (1.0 + x.abs()), "{x} vs {y}");
    }
}

#[test]
fn bad_input_names_the_field_and_the_range() {
    for (args, field) in [
        (vec!["--coeffs", "1,1", "--density", "-1"], "--density"),
        (
            vec!["--coeffs", "1,1", "--density", "1", "--modules", "0"],
            "--modules",
        ),
        (
            vec!["--coeffs", "1,1", "--density", "1", "--width", "0"],
            "--width",
        ),
        (vec!["--coeffs", "1,-1", "--density", "1"], "--coeffs"),
    ] {
        let mut all = vec![
            "torques", "--param", "arc", "--rates", "0,0", "--accels", "0,0",
        ];
        all.extend(args);
        let out = run(&all);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{all:?}: {err}");
        assert!(
            err.contains(field) && err.contains("allowed"),
            "{all:?}: {err}"
        );
    }
}
