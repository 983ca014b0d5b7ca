//! No import circle between the crate's modules (`launch_scripts/module_cycles.py`: a module A uses B and B uses
//! A, directly or through a chain; a parent and its own children excepted), and the checker does find one.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn checker(src: &Path, extra: &[&str]) -> Output {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("launch_scripts/module_cycles.py");
    Command::new("python3")
        .arg(&script)
        .args(extra)
        .arg(src)
        .output()
        .unwrap_or_else(|e| panic!("python3 {}: {e}", script.display()))
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The crate has no import circle. (`model::backbone`'s `error -> tunnel -> quadrature -> error` is being
/// taken apart by the [robots] model work: tolerated here until it lands.)
#[test]
fn no_import_circle_between_modules() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let o = checker(&src, &["--allow", "model::backbone"]);
    assert!(o.status.success(), "{}", text(&o));
}

fn fixture(files: &[(&str, &str)]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "cc_module_cycles_{}_{}",
        std::process::id(),
        files.len()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    for (path, body) in files {
        let p = dir.join(path);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, body).unwrap();
    }
    dir
}

/// A circle through a `use` and a path in code is found and named; a parent using its children's items and a
/// child using its parent's is not a circle (only with `--strict`); comments and tests do not count.
#[test]
fn the_checker_finds_a_circle() {
    let dir = fixture(&[
        ("lib.rs", "pub mod a;\npub mod b;\npub mod p;\n"),
        ("a.rs", "use crate::b::B;\npub struct A(pub B);\n"),
        (
            "b.rs",
            "pub struct B;\npub fn f(_: &crate::a::A) {}\n// crate::p::P in a comment\n",
        ),
        ("p/mod.rs", "pub mod c;\npub use c::C;\npub struct P;\n"),
        (
            "p/c.rs",
            "pub struct C(pub super::P);\n#[cfg(test)]\nmod tests {\n    use crate::a::A;\n}\n",
        ),
    ]);
    let o = checker(&dir, &[]);
    let out = text(&o);
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(
        out.contains("CIRCLE: {a, b}") && out.contains("1 circles"),
        "{out}"
    );
    let o = checker(&dir, &["--strict"]);
    let out = text(&o);
    assert!(out.contains("CIRCLE: {p, p::c}"), "{out}");
    let o = checker(&dir, &["--allow", "a", "--allow", "b"]);
    assert!(o.status.success(), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&dir);
}
