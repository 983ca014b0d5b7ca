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

fn rows(v: &serde_json::Value) -> Vec<Vec<f64>> {
    v.as_array().unwrap().iter().map(floats).collect()
}

fn helix_args<'a>(coeffs: &'a str, rates: &'a str, accels: &'a str, n: &'a str) -> Vec<&'a str> {
    vec![
        "torques",
        "--param",
        "helix",
        "--coeffs",
        coeffs,
        "--rates",
        rates,
        "--accels",
        accels,
        "--modules",
        n,
        "--density",
        "1.5",
        "--payload",
        "0.2",
        "--json",
    ]
}

/// The planar helix (ω = (0, 0, a1), 1 + e = a2) through the CLI equals the planar arc through the CLI with the
/// default gravity of each: forces, moments, no out-of-plane components; its 6n Stewart legs are finite.
#[test]
fn planar_helix_equals_the_arc_from_the_command_line() {
    let arc = json(&[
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
    ]);
    let hel = json(&helix_args(
        "0,0,-0.8,-0.1",
        "0,0,0.7,-0.2",
        "0,0,1.5,2",
        "5",
    ));
    let (fa, ma) = (rows(&arc["force"]), floats(&arc["moment"]));
    let (fh, mh) = (rows(&hel["force"]), rows(&hel["moment"]));
    assert_eq!(
        (fh.len(), mh.len(), floats(&hel["member_forces"]).len()),
        (5, 5, 30)
    );
    let sf = fa.iter().map(|f| f[0].hypot(f[1])).fold(0.0, f64::max);
    let sm = ma.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for i in 0..5 {
        assert!(
            (fh[i][0] - fa[i][0]).abs() < 1e-9 * sf
                && (fh[i][1] - fa[i][1]).abs() < 1e-9 * sf
                && fh[i][2].abs() < 1e-9 * sf,
            "cut {i}: {:?} vs {:?}",
            fh[i],
            fa[i]
        );
        assert!(
            (mh[i][2] - ma[i]).abs() < 1e-9 * sm
                && mh[i][0].abs() < 1e-9 * sm
                && mh[i][1].abs() < 1e-9 * sm,
            "cut {i}: {:?} vs {}",
            mh[i],
            ma[i]
        );
    }
    assert!(floats(&hel["member_forces"]).iter().all(|f| f.is_finite()));
    assert!(hel["singular_cuts"].as_array().unwrap().is_empty());
}

/// Helix statics through the CLI: the base force is the total weight (ρ + m_p)·(−g) for a 3-D gravity, every cut
/// carries the weight of what is distal of it; closed form = quadrature; the plate chain is within O(1/n).
#[test]
fn helix_statics_and_methods_from_the_command_line() {
    let mut base = helix_args("0.7,-1.1,2.3,0.15", "0,0,0,0", "0,0,0,0", "8");
    base.extend(["--gravity", "0.5,-9.81,2"]);
    let v = json(&base);
    let f = rows(&v["force"]);
    let g = [0.5, -9.81, 2.0];
    for (i, fi) in f.iter().enumerate() {
        let w = 1.5 * (1.0 - i as f64 / 8.0) + 0.2;
        for k in 0..3 {
            assert!((fi[k] + w * g[k]).abs() < 1e-12, "cut {i}: {fi:?}");
        }
    }
    let moving = helix_args(
        "0.7,-1.1,2.3,0.15",
        "0.4,-0.8,0.3,0.2",
        "-1,0.5,2,-0.3",
        "8",
    );
    let cf = json(&moving);
    let mut q = moving.clone();
    q.extend(["--method", "quadrature"]);
    let q = json(&q);
    let mut ne = moving.clone();
    ne.extend(["--method", "newton-euler"]);
    let ne = json(&ne);
    let (mc, mq, mn) = (rows(&cf["moment"]), rows(&q["moment"]), rows(&ne["moment"]));
    let sm = mc.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut e_ne = 0.0f64;
    for i in 0..8 {
        for k in 0..3 {
            assert!((mc[i][k] - mq[i][k]).abs() < 1e-11 * sm, "cut {i}");
            e_ne = e_ne.max((mc[i][k] - mn[i][k]).abs() / sm);
        }
    }
    let (lc, lq) = (floats(&cf["member_forces"]), floats(&q["member_forces"]));
    let sl = lq.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(lc.iter().zip(&lq).all(|(x, y)| (x - y).abs() < 1e-10 * sl));
    // the chain lumps each module at its distal face: a first-order difference, well below 1 and above rounding
    assert!(e_ne > 1e-3 && e_ne < 0.5, "{e_ne}");
}

/// `backbone shape --param helix` with ω = (0, 0, a1), 1 + e = a2 has the arc's points (z = 0) and module frames
/// whose quaternions are rotations about z by θ = a1·s.
#[test]
fn planar_helix_shape_equals_the_arc_shape() {
    let arc = json(&[
        "backbone",
        "shape",
        "--param",
        "arc",
        "--coeffs",
        "1.2,1.1",
        "--modules",
        "4",
        "--samples",
        "9",
        "--json",
    ]);
    let hel = json(&[
        "backbone",
        "shape",
        "--param",
        "helix",
        "--coeffs",
        "0,0,1.2,0.1",
        "--modules",
        "4",
        "--samples",
        "9",
        "--json",
    ]);
    let (pa, ph) = (rows(&arc["points"]), rows(&hel["points"]));
    for (a, h) in pa.iter().zip(&ph) {
        assert!((a[0] - h[0]).abs() < 1e-14 && (a[1] - h[1]).abs() < 1e-14 && h[2] == 0.0);
    }
    let fa = rows(&arc["module_frames"]);
    for (i, fr) in hel["module_frames"].as_array().unwrap().iter().enumerate() {
        let (p, q) = (floats(&fr["position"]), floats(&fr["orientation"]));
        let th = fa[i][2];
        assert!((p[0] - fa[i][0]).abs() < 1e-14 && (p[1] - fa[i][1]).abs() < 1e-14);
        let sg = if q[3] < 0.0 { -1.0 } else { 1.0 }; // q and −q are the same rotation
        assert!(
            q[0].abs() < 1e-15
                && q[1].abs() < 1e-15
                && (sg * q[2] - (0.5 * th).sin()).abs() < 1e-14
                && (sg * q[3] - (0.5 * th).cos()).abs() < 1e-14,
            "{q:?} vs θ = {th}"
        );
    }
    assert_eq!(floats(&hel["leg_lengths"]).len(), 24);
}

#[test]
fn bad_helix_input_names_the_field_and_the_range() {
    for (args, field) in [
        (vec!["--coeffs", "1,1,1", "--density", "1"], "--coeffs"),
        (vec!["--coeffs", "1,1,1,-1", "--density", "1"], "--coeffs"),
        (
            vec![
                "--coeffs",
                "1,1,1,0",
                "--density",
                "1",
                "--gravity",
                "0,-9.81",
            ],
            "--gravity",
        ),
        (
            vec!["--coeffs", "1,1,1,0", "--density", "1", "--radius", "0"],
            "--radius",
        ),
        (
            vec!["--coeffs", "1,1,1,0", "--density", "1", "--rates", "0,0"],
            "--rates",
        ),
    ] {
        let mut all = vec!["torques", "--param", "helix", "--accels", "0,0,0,0"];
        if !args.contains(&"--rates") {
            all.extend(["--rates", "0,0,0,0"]);
        }
        all.extend(args);
        let out = run(&all);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{all:?}: {err}");
        assert!(err.contains(field), "{all:?}: {err}");
    }
}
