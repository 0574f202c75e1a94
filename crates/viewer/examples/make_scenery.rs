//! Writes the OBJ scenery the playground scene uses (`assets/scenes/stairs.obj`,
//! `assets/scenes/terrain.obj`): a flight of five steps and a gently rolling patch of ground,
//! both generated here so the project ships only what its own tools made.
//!
//! `cargo run -p marionette-viewer --example make_scenery`

use std::fmt::Write as _;
use std::path::Path;

/// Stairs along +Z: `steps` boxes of `width` x `rise` x `going`, each reaching the floor.
fn stairs(steps: u32, width: f32, rise: f32, going: f32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let mut v = Vec::new();
    let mut f = Vec::new();
    for k in 0..steps {
        let (x0, x1) = (-0.5 * width, 0.5 * width);
        let (y0, y1) = (0.0, rise * (k + 1) as f32);
        let (z0, z1) = (going * k as f32, going * (k + 1) as f32);
        let base = v.len() as u32;
        for i in 0..8u32 {
            v.push([
                if i & 1 != 0 { x1 } else { x0 },
                if i & 2 != 0 { y1 } else { y0 },
                if i & 4 != 0 { z1 } else { z0 },
            ]);
        }
        // Six faces, counter-clockwise seen from outside.
        let quads = [
            [0, 4, 6, 2], // -X
            [1, 3, 7, 5], // +X
            [0, 1, 5, 4], // -Y
            [2, 6, 7, 3], // +Y
            [0, 2, 3, 1], // -Z
            [4, 5, 7, 6], // +Z
        ];
        for q in quads {
            f.push([base + q[0], base + q[1], base + q[2]]);
            f.push([base + q[0], base + q[2], base + q[3]]);
        }
    }
    (v, f)
}

/// A `size` x `size` patch of `cells` x `cells` squares, centred on the origin, with bumps
/// up to `amplitude` high that fall to zero at the edges (so it meets the floor).
fn terrain(size: f32, cells: u32, amplitude: f32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let n = cells + 1;
    let mut v = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let (u, w) = (i as f32 / cells as f32, j as f32 / cells as f32);
            let edge = (std::f32::consts::PI * u).sin() * (std::f32::consts::PI * w).sin();
            let bumps = 0.6 + 0.4 * (7.0 * u).sin() * (5.0 * w + 1.0).cos();
            v.push([(u - 0.5) * size, amplitude * edge * bumps, (w - 0.5) * size]);
        }
    }
    let mut f = Vec::new();
    for j in 0..cells {
        for i in 0..cells {
            let a = j * n + i;
            let (b, c, d) = (a + 1, a + n, a + n + 1);
            // Up-facing: counter-clockwise seen from +Y.
            f.push([a, c, d]);
            f.push([a, d, b]);
        }
    }
    (v, f)
}

fn write_obj(path: &Path, what: &str, v: &[[f32; 3]], f: &[[u32; 3]]) {
    let mut s =
        format!("# {what}\n# Made by `cargo run -p marionette-viewer --example make_scenery`.\n");
    for p in v {
        let _ = writeln!(s, "v {:.4} {:.4} {:.4}", p[0], p[1], p[2]);
    }
    for t in f {
        let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    std::fs::write(path, s).unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
    println!(
        "wrote {} ({} vertices, {} triangles)",
        path.display(),
        v.len(),
        f.len()
    );
}

fn main() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    let (v, f) = stairs(5, 1.2, 0.15, 0.3);
    write_obj(
        &dir.join("stairs.obj"),
        "Five steps, 1.2 m wide, 0.15 m rise, 0.3 m going, climbing along +Z (m).",
        &v,
        &f,
    );
    let (v, f) = terrain(4.0, 24, 0.25);
    write_obj(
        &dir.join("terrain.obj"),
        "A 4 m x 4 m patch of rolling ground, up to 0.25 m high, meeting the floor at its edges (m).",
        &v,
        &f,
    );
}
