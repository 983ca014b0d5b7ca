//! The type hashes generated at build time (`build.rs`, `typehash::TYPE_HASHES`) against the ones rosidl generated
//! for the installed ROS 2 packages: `share/<pkg>/msg/<Type>.json` (`srv/` for services) of the wheels in the
//! ROS venv (`launch_scripts/setup_ros_env.sh`) and of the colcon-built `continuum_msgs` (`target/ros/install`),
//! each file's `type_hashes` list (the type and every type it references).
//!
//! Where the share directories are looked for: `AMENT_PREFIX_PATH` (set by `launch_scripts/ros_env.sh`), else
//! `CONTINUUM_ROS_VENV` or `~/.cache/continuum_control/ros-venv` and `target/ros/install/continuum_msgs`. With
//! none of them installed the test says so and checks nothing (the Rust-only table check is
//! `defs::tests::generated_hashes_equal_the_hand_checked_table`).

use continuum_control::bus::typehash::TYPE_HASHES;
use std::path::PathBuf;

fn prefixes() -> Vec<PathBuf> {
    if let Ok(p) = std::env::var("AMENT_PREFIX_PATH") {
        return p
            .split(':')
            .filter(|s| !s.is_empty())
            .map(PathBuf::from)
            .collect();
    }
    let venv = std::env::var_os("CONTINUUM_ROS_VENV")
        .map(PathBuf::from)
        .or_else(|| {
            std::env::var_os("HOME")
                .map(|h| PathBuf::from(h).join(".cache/continuum_control/ros-venv"))
        });
    let ours = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/ros/install/continuum_msgs");
    venv.into_iter()
        .chain([ours])
        .filter(|p| p.is_dir())
        .collect()
}

#[test]
fn generated_hashes_equal_the_installed_packages_json() {
    let prefixes = prefixes();
    let json_of = |name: &str| -> Option<PathBuf> {
        let mut it = name.split('/');
        let (pkg, kind, ty) = (it.next()?, it.next()?, it.next()?);
        // a service's _Request / _Response / _Event types are in the service's file
        let file = if kind == "srv" {
            ty.split('_').next()?
        } else {
            ty
        };
        prefixes
            .iter()
            .map(|p| p.join(format!("share/{pkg}/{kind}/{file}.json")))
            .find(|p| p.is_file())
    };
    if TYPE_HASHES.iter().all(|(n, _)| json_of(n).is_none()) {
        eprintln!("no installed ROS 2 packages found ({prefixes:?}): nothing to compare with");
        return;
    }
    let mut checked = 0;
    let mut wrong = Vec::new();
    for (name, hash) in TYPE_HASHES {
        let path =
            json_of(name).unwrap_or_else(|| panic!("{name}: no installed JSON in {prefixes:?}"));
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let want = v["type_hashes"]
            .as_array()
            .unwrap_or_else(|| panic!("{}: no type_hashes", path.display()))
            .iter()
            .find(|h| h["type_name"] == *name)
            .and_then(|h| h["hash_string"].as_str())
            .unwrap_or_else(|| panic!("{name} not in {}", path.display()));
        if want != *hash {
            wrong.push(format!(
                "{name}: generated {hash}, installed {want} ({})",
                path.display()
            ));
        }
        checked += 1;
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    assert_eq!(checked, TYPE_HASHES.len());
    eprintln!("{checked} generated hashes equal the installed packages'");
}
