//! Triangle meshes of physics shapes, for drawing: a character's collision hulls as one
//! mesh with one "bone" per body (so the skinning pipeline moves them with the bodies), and
//! the static scenery (boxes, hulls, spheres, capsules, triangle meshes such as stairs, ramps
//! or terrain from OBJ files) as one mesh with a single identity bone. Planes are the floor,
//! which the ground pipeline draws. Faces are flat-shaded: each triangle has its own
//! vertices and normal.

use glam::{Mat4, Vec3};
use marionette_physics::collider::Collider;
use marionette_physics::{Pose, RigidBody, Shape};
use marionette_rig::SkinnedMesh;
use marionette_rig::model::MAX_INFLUENCES;

/// Lines of latitude and longitude of a tessellated sphere or capsule cap.
const SEGMENTS: u32 = 16;

/// Appends the triangles of `shape` at `pose` (local to whatever frame the mesh is in).
/// Planes add nothing.
pub fn shape_triangles(shape: &Shape, pose: &Pose, out: &mut Vec<[Vec3; 3]>) {
    match shape {
        Shape::Cuboid { half_extents } => {
            let hull = marionette_physics::ConvexHull::cuboid(*half_extents);
            hull_triangles(&hull, pose, out);
        }
        Shape::ConvexHull(hull) => hull_triangles(hull, pose, out),
        Shape::Sphere { radius } => round_triangles(0.0, *radius, pose, out),
        Shape::Capsule {
            half_height,
            radius,
        } => round_triangles(*half_height, *radius, pose, out),
        Shape::TriMesh(mesh) => {
            for i in 0..mesh.triangle_count() as u32 {
                out.push(mesh.triangle(i).map(|p| pose.transform_point(p)));
            }
        }
        Shape::Plane { .. } => {}
    }
}

fn hull_triangles(hull: &marionette_physics::ConvexHull, pose: &Pose, out: &mut Vec<[Vec3; 3]>) {
    let v = hull.vertices();
    for f in 0..hull.faces().len() {
        let loop_ = hull.face_vertices(f);
        // Faces are convex and wound counter-clockwise seen from outside: a fan.
        for k in 1..loop_.len().saturating_sub(1) {
            out.push(
                [loop_[0], loop_[k], loop_[k + 1]].map(|i| pose.transform_point(v[i as usize])),
            );
        }
    }
}

/// A sphere (`half_height == 0`) or a capsule along local Y, as latitude bands: the upper
/// cap's rings at `+half_height`, the lower cap's at `-half_height`, and for a capsule the
/// equator twice, so that the band between the two is the cylinder.
fn round_triangles(half_height: f32, radius: f32, pose: &Pose, out: &mut Vec<[Vec3; 3]>) {
    let rings = SEGMENTS / 2;
    let mut latitudes: Vec<(f32, f32)> = Vec::with_capacity(rings as usize + 2);
    for k in 0..=rings {
        let theta = std::f32::consts::PI * k as f32 / rings as f32;
        if 2 * k <= rings {
            latitudes.push((theta, half_height));
        }
        if 2 * k >= rings && !(2 * k == rings && half_height == 0.0) {
            latitudes.push((theta, -half_height));
        }
    }
    let point = |(theta, offset): (f32, f32), seg: u32| {
        let phi = std::f32::consts::TAU * seg as f32 / SEGMENTS as f32;
        let (r, y) = (theta.sin(), theta.cos());
        pose.transform_point(Vec3::new(r * phi.cos(), y, r * phi.sin()) * radius + Vec3::Y * offset)
    };
    for band in latitudes.windows(2) {
        for seg in 0..SEGMENTS {
            let (a, b) = (point(band[0], seg), point(band[0], seg + 1));
            let (c, d) = (point(band[1], seg), point(band[1], seg + 1));
            // Counter-clockwise seen from outside; the pole rows give one real triangle each.
            out.push([a, b, d]);
            out.push([a, d, c]);
        }
    }
}

/// A flat-shaded mesh of `triangles`, each weighted fully to its bone.
pub fn mesh_of(triangles: &[([Vec3; 3], u32)]) -> SkinnedMesh {
    let mut mesh = SkinnedMesh::default();
    for (t, bone) in triangles {
        let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or(Vec3::Y);
        let first = mesh.positions.len() as u32;
        for p in t {
            mesh.positions.push(*p);
            mesh.normals.push(n);
            let mut inf = [(0u32, 0.0f32); MAX_INFLUENCES];
            inf[0] = (*bone, 1.0);
            mesh.influences.push(inf);
        }
        mesh.triangles.push([first, first + 1, first + 2]);
    }
    mesh
}

/// The collision hulls of `bodies` as one mesh: bone `i` is body `i`, vertices in the body's
/// frame, so the body's world pose ([`hull_skinning`]) is the skinning matrix.
pub fn hull_mesh(world: &hecs::World, bodies: &[hecs::Entity]) -> SkinnedMesh {
    let mut tris = Vec::new();
    let mut scratch = Vec::new();
    for (i, &e) in bodies.iter().enumerate() {
        let Ok(c) = world.get::<&Collider>(e) else {
            continue;
        };
        scratch.clear();
        shape_triangles(&c.shape, &c.local_pose, &mut scratch);
        tris.extend(scratch.iter().map(|t| (*t, i as u32)));
    }
    mesh_of(&tris)
}

/// The skinning matrices of a [`hull_mesh`]: each body's world pose (identity for a body
/// that is gone).
pub fn hull_skinning(world: &hecs::World, bodies: &[hecs::Entity], out: &mut Vec<Mat4>) {
    out.clear();
    out.extend(bodies.iter().map(|&e| {
        world.get::<&Pose>(e).map_or(Mat4::IDENTITY, |p| {
            Mat4::from_rotation_translation(p.rotation, p.position)
        })
    }));
}

/// Every static collider of the world that is not a plane, in world coordinates, as one
/// mesh with one identity bone. Empty when there is no scenery.
pub fn scenery_mesh(world: &hecs::World) -> SkinnedMesh {
    let mut tris = Vec::new();
    let mut scratch = Vec::new();
    let mut q = world.query::<(&RigidBody, &Pose, &Collider)>();
    let mut items: Vec<_> = q
        .iter()
        .filter(|(b, _, _)| !b.is_dynamic())
        .map(|(_, p, c)| (c.world_pose(p), c.shape.clone()))
        .collect();
    // hecs iterates archetypes in a stable order, but sort anyway: the mesh should not depend
    // on spawn history.
    items.sort_by(|a, b| {
        a.0.position
            .to_array()
            .partial_cmp(&b.0.position.to_array())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    for (pose, shape) in &items {
        scratch.clear();
        shape_triangles(shape, pose, &mut scratch);
        tris.extend(scratch.iter().map(|t| (*t, 0)));
    }
    mesh_of(&tris)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The signed volume of a closed mesh from its triangles (divergence theorem): right
    /// only if every face is there and wound outward.
    fn volume(tris: &[[Vec3; 3]]) -> f32 {
        tris.iter().map(|t| t[0].dot(t[1].cross(t[2])) / 6.0).sum()
    }

    #[test]
    fn closed_outward_meshes_have_the_shapes_volume() {
        let pose = Pose::new(Vec3::new(1.0, 2.0, 3.0), glam::Quat::from_rotation_z(0.4));
        let cases = [
            (Shape::cuboid(Vec3::new(0.5, 0.2, 0.1)), 0.08, 1e-4),
            // The inscribed tessellation loses a little: 16 segments by 8 bands keep 94 % of
            // a sphere (a 16-gon alone keeps 97.4 % of a circle's area).
            (
                Shape::sphere(0.3),
                4.0 / 3.0 * std::f32::consts::PI * 0.027,
                0.07,
            ),
            (
                Shape::capsule(0.4, 0.1),
                std::f32::consts::PI * 0.01 * 0.8 + 4.0 / 3.0 * std::f32::consts::PI * 0.001,
                0.07,
            ),
        ];
        for (shape, expected, rel) in cases {
            let mut tris = Vec::new();
            shape_triangles(&shape, &pose, &mut tris);
            let v = volume(&tris);
            // Inscribed: never more than the shape, and only a little less.
            assert!(
                v <= expected * 1.0001 && v >= (1.0 - rel) * expected,
                "{shape:?}: volume {v}, expected {expected}"
            );
        }
    }

    #[test]
    fn planes_add_nothing_and_meshes_weight_one_bone() {
        let mut tris = Vec::new();
        shape_triangles(&Shape::plane(Vec3::Y), &Pose::IDENTITY, &mut tris);
        assert!(tris.is_empty());
        shape_triangles(&Shape::cuboid(Vec3::splat(0.5)), &Pose::IDENTITY, &mut tris);
        let mesh = mesh_of(&tris.iter().map(|t| (*t, 3)).collect::<Vec<_>>());
        assert_eq!(mesh.triangles.len(), 12);
        assert!(mesh.influences.iter().all(|i| i[0] == (3, 1.0)));
    }
}
