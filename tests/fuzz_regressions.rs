//! Every input the fuzz targets ever crashed on (`fuzz/regressions/<target>/`), replayed through
//! the same harness function the target runs (`fuzz/harness.rs`): each must now end in a typed
//! error or a clean run, never a panic. The fuzzing itself is `fuzz/run` (nightly, not in
//! `cargo test`).

#[path = "../fuzz/harness.rs"]
mod harness;

use std::path::Path;

fn replay(target: &str, run: fn(&[u8])) -> usize {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/regressions")
        .join(target);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return 0;
    };
    let mut files: Vec<_> = entries.map(|e| e.unwrap().path()).collect();
    files.sort();
    for file in &files {
        let data = std::fs::read(file).unwrap();
        let outcome = std::panic::catch_unwind(|| run(&data));
        assert!(
            outcome.is_ok(),
            "fuzz regression {} panicked again (replay: cargo +nightly fuzz run -O {target} {})",
            file.display(),
            file.display()
        );
    }
    files.len()
}

#[test]
fn gltf_regressions() {
    println!("gltf: {} inputs", replay("gltf", harness::gltf));
}

#[test]
fn obj_regressions() {
    println!("obj: {} inputs", replay("obj", harness::obj));
}

#[test]
fn limits_regressions() {
    println!("limits: {} inputs", replay("limits", harness::limits));
}

#[test]
fn properties_regressions() {
    println!(
        "properties: {} inputs",
        replay("properties", harness::properties)
    );
}

#[test]
fn names_regressions() {
    println!("names: {} inputs", replay("names", harness::names));
}

#[test]
fn world_regressions() {
    println!("world: {} inputs", replay("world", harness::world));
}

#[test]
fn scene_regressions() {
    println!("scene: {} inputs", replay("scene", harness::scene));
}

/// The regression folders are not empty by accident: the first crash found is there.
#[test]
fn the_first_crash_is_kept() {
    assert!(replay("gltf", harness::gltf) >= 1);
}
