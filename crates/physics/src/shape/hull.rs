//! Convex polytopes: vertices, faces and edges, with the topology the SAT narrowphase needs.
//!
//! This module owns the [`ConvexHull`] type, its constructors and its mass properties. Every
//! constructor ends in [`ConvexHull::from_face_loops`], the one place where planes, edges and
//! mass are computed; building hulls from point clouds (quickhull, face merging, vertex
//! reduction) lives in `quickhull.rs`.

use glam::{Mat3, Vec3, Vec4};
use thiserror::Error;

use super::{Aabb, quickhull};

/// Why a point set does not make a convex hull.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum HullError {
    /// Fewer than 4 points that are not all on one plane.
    #[error("degenerate hull: {0}")]
    Degenerate(String),
    /// A point had a NaN or infinite coordinate.
    #[error("hull point {index} is not finite: {point:?}")]
    NonFinite {
        /// Index of the point in the input.
        index: usize,
        /// The offending point.
        point: Vec3,
    },
}

/// One face of a hull: its plane and its vertex loop (counter-clockwise seen from outside).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HullFace {
    /// Outward unit normal (local frame).
    pub normal: Vec3,
    /// Plane offset: points `x` on the face satisfy `normal.dot(x) == distance` (m).
    pub distance: f32,
    /// Start of this face's loop in the hull's shared index list (read it with
    /// [`ConvexHull::face_vertices`]).
    pub first: u32,
    /// Number of vertices of the face (at least 3).
    pub count: u32,
}

/// One edge of a hull, with the two faces that meet there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HullEdge {
    /// The edge's end vertices (indices into [`ConvexHull::vertices`]).
    pub vertices: [u32; 2],
    /// The two adjacent faces (indices into [`ConvexHull::faces`]).
    pub faces: [u32; 2],
}

/// Four vertices side by side (coordinates and indices as lanes), for the support scan.
#[derive(Clone, Copy, Debug)]
pub(crate) struct VertexLanes {
    x: Vec4,
    y: Vec4,
    z: Vec4,
    /// The vertices' indices (exact in f32 far beyond any hull's size).
    index: Vec4,
}

/// A convex polytope in its local frame.
#[derive(Clone, Debug)]
pub struct ConvexHull {
    pub(crate) vertices: Vec<Vec3>,
    /// The vertices four at a time, the last group padded with vertex 0 (index 0 too, so a
    /// pad never wins a tie against a real vertex).
    pub(crate) lanes: Vec<VertexLanes>,
    pub(crate) faces: Vec<HullFace>,
    pub(crate) face_vertex_indices: Vec<u32>,
    pub(crate) edges: Vec<HullEdge>,
    pub(crate) aabb: Aabb,
    pub(crate) volume: f32,
    pub(crate) centroid: Vec3,
    pub(crate) unit_inertia: Mat3,
}

impl ConvexHull {
    /// The local bounding box.
    pub fn local_aabb(&self) -> Aabb {
        self.aabb
    }
    /// Volume (m^3).
    pub fn volume(&self) -> f32 {
        self.volume
    }
    /// Volume centroid (m).
    pub fn centroid(&self) -> Vec3 {
        self.centroid
    }
    /// Inertia about the centroid at unit density (m^5).
    pub fn unit_inertia(&self) -> Mat3 {
        self.unit_inertia
    }
    /// Support point in local direction `dir`.
    pub fn support(&self, dir: Vec3) -> Vec3 {
        let mut best = self.vertices[0];
        let mut best_d = best.dot(dir);
        for &v in &self.vertices[1..] {
            let d = v.dot(dir);
            if d > best_d {
                best_d = d;
                best = v;
            }
        }
        best
    }
}

impl ConvexHull {
    /// The index of the vertex farthest along `dir`, the first one on ties (vertex 0 when
    /// every product is NaN): what a scan of [`ConvexHull::vertices`] with a strict `>`
    /// finds, bit for bit, four dot products at a time. Each product is summed in the
    /// same order as `Vec3::dot` (x, then y, then z), so the values compared are the same.
    pub(crate) fn support_index(&self, dir: Vec3) -> u32 {
        let (dx, dy, dz) = (Vec4::splat(dir.x), Vec4::splat(dir.y), Vec4::splat(dir.z));
        // Every lane starts at vertex 0, as the scan does: nothing beats a NaN start, and a
        // NaN product never beats anything.
        let first = self.vertices[0].dot(dir);
        let mut best = Vec4::splat(first);
        let mut best_index = Vec4::ZERO;
        for l in &self.lanes {
            let d = l.x * dx + l.y * dy + l.z * dz;
            let better = d.cmpgt(best);
            best = Vec4::select(better, d, best);
            best_index = Vec4::select(better, l.index, best_index);
        }
        // Within a lane the first index with the lane's best value won; across lanes the
        // largest value, ties to the smallest index.
        let (values, indices) = (best.to_array(), best_index.to_array());
        let mut k = 0;
        for j in 1..4 {
            if values[j] > values[k] || (values[j] == values[k] && indices[j] < indices[k]) {
                k = j;
            }
        }
        indices[k] as u32
    }

    /// All vertices (local frame).
    pub fn vertices(&self) -> &[Vec3] {
        &self.vertices
    }

    /// All faces.
    pub fn faces(&self) -> &[HullFace] {
        &self.faces
    }

    /// All edges, each once.
    pub fn edges(&self) -> &[HullEdge] {
        &self.edges
    }

    /// The vertex indices of face `f`, counter-clockwise seen from outside.
    pub fn face_vertices(&self, f: usize) -> &[u32] {
        let face = &self.faces[f];
        &self.face_vertex_indices[face.first as usize..(face.first + face.count) as usize]
    }

    /// The convex hull of a point cloud, by quickhull.
    ///
    /// Points within [`ConvexHull::tolerance_for`]`(points)` of a face (duplicates, interior,
    /// coplanar and nearly coplanar points) are absorbed, coplanar neighbouring triangles are
    /// merged into polygon faces (a box cloud gives 6 quads), and input points that are not
    /// corners of the hull are dropped from [`vertices`](Self::vertices). The result is closed
    /// (every edge shared by two faces), faces are counter-clockwise from outside, and every
    /// input point (so every vertex) lies on or behind every face plane within twice the
    /// tolerance.
    ///
    /// Errors: [`HullError::NonFinite`] for a NaN or infinite coordinate;
    /// [`HullError::Degenerate`] for fewer than 4 points, or points all coincident, collinear
    /// or coplanar within the tolerance.
    pub fn from_points(points: &[Vec3]) -> Result<ConvexHull, HullError> {
        quickhull::hull_from_points(points)
    }

    /// The hull of `points` reduced to at most `max_vertices` vertices (see [`reduced`]).
    ///
    /// [`reduced`]: Self::reduced
    pub fn from_points_reduced(
        points: &[Vec3],
        max_vertices: usize,
    ) -> Result<ConvexHull, HullError> {
        Self::from_points(points)?.reduced(max_vertices)
    }

    /// A hull of at most `max_vertices` of this hull's vertices that keeps its shape, for
    /// cheaper collision (e.g. 32 vertices per bone).
    ///
    /// The rule: start from a tetrahedron of extreme vertices (as quickhull does), add the
    /// vertices extreme along -X, +X, -Y, +Y, -Z, +Z (so the bounding box is kept exactly when
    /// the budget allows), then repeatedly add the vertex that adds the most volume to the
    /// current hull (the cone over the faces it sees, sum of face area x height / 3), until
    /// the budget is spent or no vertex lies outside by more than the tolerance. The chosen
    /// vertices are rebuilt with [`from_points`](Self::from_points). The result is inscribed
    /// in this hull (never larger than the mesh). Even well-spread vertices on a round body
    /// keep only about `1 - 5.4 / n` of its volume (83% at n = 32, 91.5% at 64); this rule
    /// comes within about 2 points of that.
    ///
    /// Returns a clone when this hull already has at most `max_vertices` vertices, and
    /// [`HullError::Degenerate`] when `max_vertices < 4`.
    pub fn reduced(&self, max_vertices: usize) -> Result<ConvexHull, HullError> {
        quickhull::reduce(self, max_vertices)
    }

    /// The distance (m) under which [`from_points`](Self::from_points) treats a point as lying
    /// on a face: `1e-5` of the bounding-box diagonal plus 8 `f32` epsilons of the largest
    /// coordinate magnitude (the input's own rounding). Non-finite points are ignored.
    pub fn tolerance_for(points: &[Vec3]) -> f32 {
        quickhull::tolerance(points)
    }

    /// A box as a hull (8 vertices, 6 faces, 12 edges).
    pub fn cuboid(half_extents: Vec3) -> ConvexHull {
        let h = half_extents;
        let vertices: Vec<Vec3> = (0..8)
            .map(|i| {
                Vec3::new(
                    if i & 1 != 0 { h.x } else { -h.x },
                    if i & 2 != 0 { h.y } else { -h.y },
                    if i & 4 != 0 { h.z } else { -h.z },
                )
            })
            .collect();
        let loops: [&[u32]; 6] = [
            &[1, 3, 7, 5],
            &[0, 4, 6, 2],
            &[2, 6, 7, 3],
            &[0, 1, 5, 4],
            &[4, 5, 7, 6],
            &[0, 2, 3, 1],
        ];
        Self::from_face_loops(vertices, &loops).expect("a box is a valid hull")
    }

    /// Builds a hull from its vertices and its faces' vertex loops (counter-clockwise seen
    /// from outside, every edge shared by exactly two faces). Computes planes, edges and mass
    /// properties. Used by quickhull and by hand-made hulls.
    pub fn from_face_loops(vertices: Vec<Vec3>, loops: &[&[u32]]) -> Result<ConvexHull, HullError> {
        let mut faces = Vec::with_capacity(loops.len());
        let mut face_vertex_indices = Vec::new();
        for lp in loops {
            if lp.len() < 3 || lp.iter().any(|&i| i as usize >= vertices.len()) {
                return Err(HullError::Degenerate(format!(
                    "face with {} valid vertices",
                    lp.len()
                )));
            }
            // Newell's method: a robust normal for a polygon that may be slightly non-planar.
            // In f64 and about the loop's centroid: in absolute f32 coordinates the sum
            // cancels badly for small faces far from the origin (errors of 1e-3 rad seen).
            let c = lp
                .iter()
                .map(|&i| vertices[i as usize].as_dvec3())
                .sum::<glam::DVec3>()
                / lp.len() as f64;
            let mut n = glam::DVec3::ZERO;
            for k in 0..lp.len() {
                let a = vertices[lp[k] as usize].as_dvec3() - c;
                let b = vertices[lp[(k + 1) % lp.len()] as usize].as_dvec3() - c;
                n += a.cross(b);
            }
            let normal = n
                .try_normalize()
                .ok_or_else(|| HullError::Degenerate("face of zero area".into()))?;
            let distance = normal.dot(c) as f32;
            let normal = normal.as_vec3();
            faces.push(HullFace {
                normal,
                distance,
                first: face_vertex_indices.len() as u32,
                count: lp.len() as u32,
            });
            face_vertex_indices.extend_from_slice(lp);
        }
        // Edges: each directed edge (a, b) of face f meets its twin (b, a) in another face.
        let mut directed: Vec<(u32, u32, u32)> = Vec::new();
        for (f, lp) in loops.iter().enumerate() {
            for k in 0..lp.len() {
                directed.push((lp[k], lp[(k + 1) % lp.len()], f as u32));
            }
        }
        directed.sort_unstable();
        let mut edges = Vec::new();
        for &(a, b, f) in &directed {
            if a < b {
                let twin = directed
                    .binary_search_by(|&(x, y, _)| (x, y).cmp(&(b, a)))
                    .map_err(|_| HullError::Degenerate(format!("edge {a}-{b} has one face")))?;
                edges.push(HullEdge {
                    vertices: [a, b],
                    faces: [f, directed[twin].2],
                });
            }
        }
        let (volume, centroid, unit_inertia) = polyhedron_mass(&vertices, loops);
        // Not finite covers NaN.
        if !volume.is_finite() || volume <= 0.0 {
            return Err(HullError::Degenerate(format!("volume {volume} m^3")));
        }
        let aabb = Aabb::from_points(&vertices);
        let lanes = vertex_lanes(&vertices);
        Ok(ConvexHull {
            vertices,
            lanes,
            faces,
            face_vertex_indices,
            edges,
            aabb,
            volume,
            centroid,
            unit_inertia,
        })
    }
}

/// The vertices in groups of four lanes (see [`ConvexHull::lanes`]).
fn vertex_lanes(vertices: &[Vec3]) -> Vec<VertexLanes> {
    vertices
        .chunks(4)
        .enumerate()
        .map(|(c, chunk)| {
            let lane = |k: usize| {
                chunk
                    .get(k)
                    .map_or((vertices[0], 0.0), |&v| (v, (4 * c + k) as f32))
            };
            let l = [lane(0), lane(1), lane(2), lane(3)];
            VertexLanes {
                x: Vec4::new(l[0].0.x, l[1].0.x, l[2].0.x, l[3].0.x),
                y: Vec4::new(l[0].0.y, l[1].0.y, l[2].0.y, l[3].0.y),
                z: Vec4::new(l[0].0.z, l[1].0.z, l[2].0.z, l[3].0.z),
                index: Vec4::new(l[0].1, l[1].1, l[2].1, l[3].1),
            }
        })
        .collect()
}

/// Volume, centroid and inertia about the centroid (unit density) of a closed polyhedron,
/// summed over tetrahedra from a reference point inside it (fan-triangulated faces).
fn polyhedron_mass(vertices: &[Vec3], loops: &[&[u32]]) -> (f32, Vec3, Mat3) {
    // Work relative to the vertex mean to keep the sums well conditioned.
    let reference = vertices.iter().copied().sum::<Vec3>() / vertices.len().max(1) as f32;
    let mut volume = 0.0f64;
    let mut first = glam::DVec3::ZERO;
    let mut second = glam::DMat3::ZERO;
    for lp in loops {
        let v0 = (vertices[lp[0] as usize] - reference).as_dvec3();
        for k in 1..lp.len() - 1 {
            let v1 = (vertices[lp[k] as usize] - reference).as_dvec3();
            let v2 = (vertices[lp[k + 1] as usize] - reference).as_dvec3();
            let det = v0.dot(v1.cross(v2));
            volume += det / 6.0;
            first += det / 24.0 * (v0 + v1 + v2);
            let s = v0 + v1 + v2;
            let outer = |a: glam::DVec3| glam::DMat3::from_cols(a * a.x, a * a.y, a * a.z);
            second += (outer(v0) + outer(v1) + outer(v2) + outer(s)) * (det / 120.0);
        }
    }
    if volume.abs() < 1e-18 {
        return (0.0, reference, Mat3::ZERO);
    }
    let c = first / volume;
    // Covariance about the centroid, then inertia = tr(C) I - C.
    let cc = glam::DMat3::from_cols(c * c.x, c * c.y, c * c.z) * volume;
    let cov = second - cc;
    let tr = cov.x_axis.x + cov.y_axis.y + cov.z_axis.z;
    let inertia = glam::DMat3::from_diagonal(glam::DVec3::splat(tr)) - cov;
    (volume as f32, reference + c.as_vec3(), inertia.as_mat3())
}

#[cfg(test)]
mod cuboid_tests {
    use super::*;

    #[test]
    fn cuboid_topology_and_mass() {
        let h = ConvexHull::cuboid(Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(h.faces().len(), 6);
        assert_eq!(h.edges().len(), 12);
        assert!((h.volume() - 48.0).abs() < 1e-3);
        assert!(h.centroid().length() < 1e-5);
        // I_xx = m (b^2 + c^2) / 12 with full sizes (2, 4, 6), m = 48.
        let ixx = 48.0 * (16.0 + 36.0) / 12.0;
        assert!((h.unit_inertia().x_axis.x - ixx).abs() < 1e-2 * ixx);
        for (f, face) in h.faces().iter().enumerate() {
            for &v in h.face_vertices(f) {
                assert!((face.normal.dot(h.vertices()[v as usize]) - face.distance).abs() < 1e-5);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::PI;

    /// The support scan four lanes at a time answers exactly what the plain scan does
    /// (first index on ties, vertex 0 under NaN), on random hulls of 4 to 64 vertices (every
    /// padding of the last group), random directions, the axes (a box's ties) and non-finite
    /// directions.
    #[test]
    fn support_index_matches_the_plain_scan() {
        let plain = |h: &ConvexHull, dir: Vec3| {
            let mut best = (0u32, h.vertices[0].dot(dir));
            for (i, v) in h.vertices.iter().enumerate().skip(1) {
                if v.dot(dir) > best.1 {
                    best = (i as u32, v.dot(dir));
                }
            }
            best.0
        };
        let mut rng = Lcg(7);
        let mut hulls = vec![ConvexHull::cuboid(Vec3::new(0.1, 0.2, 0.3))];
        for n in [4usize, 5, 6, 7, 9, 13, 30, 64, 200] {
            let points: Vec<Vec3> = (0..n).map(|_| rng.in_ball()).collect();
            hulls.push(ConvexHull::from_points_reduced(&points, 64).unwrap());
        }
        let mut counts = std::collections::BTreeSet::new();
        let mut dirs = vec![
            Vec3::X,
            -Vec3::Y,
            Vec3::Z,
            Vec3::ZERO,
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::NAN,
            Vec3::new(f32::INFINITY, 0.0, 0.0),
            Vec3::new(f32::NAN, 1.0, 0.0),
        ];
        dirs.extend((0..500).map(|_| rng.in_ball()));
        for h in &hulls {
            counts.insert(h.vertices.len() % 4);
            for &dir in &dirs {
                assert_eq!(
                    h.support_index(dir),
                    plain(h, dir),
                    "{} vertices, {dir}",
                    h.vertices.len()
                );
            }
        }
        assert_eq!(counts.len(), 4, "every padding of the last group is tested");
    }

    /// A fixed-seed linear congruential generator (Knuth's MMIX constants), uniform in [0, 1).
    struct Lcg(u64);

    impl Lcg {
        fn next(&mut self) -> f32 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            // The top 24 bits are the best mixed and fit an f32 mantissa exactly.
            (self.0 >> 40) as f32 / (1u64 << 24) as f32
        }

        fn range(&mut self, lo: f32, hi: f32) -> f32 {
            lo + (hi - lo) * self.next()
        }

        /// Uniform in the unit ball, by rejection.
        fn in_ball(&mut self) -> Vec3 {
            loop {
                let p = Vec3::new(
                    self.range(-1.0, 1.0),
                    self.range(-1.0, 1.0),
                    self.range(-1.0, 1.0),
                );
                if p.length_squared() <= 1.0 {
                    return p;
                }
            }
        }
    }

    /// `n` nearly uniform points on the unit sphere (Fibonacci spiral).
    fn fibonacci_sphere(n: usize) -> Vec<Vec3> {
        let golden = PI * (3.0 - 5f32.sqrt());
        (0..n)
            .map(|i| {
                let y = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
                let r = (1.0 - y * y).sqrt();
                let phi = golden * i as f32;
                Vec3::new(r * phi.cos(), y, r * phi.sin())
            })
            .collect()
    }

    /// Largest signed distance of any point above any face plane (m); <= 0 means inside.
    fn max_outside(hull: &ConvexHull, points: &[Vec3]) -> f32 {
        let mut worst = f32::NEG_INFINITY;
        for face in hull.faces() {
            for p in points {
                worst = worst.max(face.normal.dot(*p) - face.distance);
            }
        }
        worst
    }

    /// The invariants every built hull must satisfy: closed two-manifold with Euler
    /// characteristic 2, faces planar, CCW from outside, convex, no unused vertex.
    fn check_valid(hull: &ConvexHull, tol: f32) {
        let (v, e, f) = (
            hull.vertices().len(),
            hull.edges().len(),
            hull.faces().len(),
        );
        assert_eq!(
            v as i64 - e as i64 + f as i64,
            2,
            "Euler: V {v}, E {e}, F {f}"
        );
        let directed: usize = hull.faces().iter().map(|f| f.count as usize).sum();
        assert_eq!(directed, 2 * e, "every edge shared by exactly two faces");
        let mut used = vec![0; v];
        for fi in 0..f {
            let face = hull.faces()[fi];
            assert!((face.normal.length() - 1.0).abs() < 1e-5);
            // Outward: the face lies on the far side of its plane from the centroid.
            assert!(face.distance - face.normal.dot(hull.centroid()) > 0.0);
            let lp = hull.face_vertices(fi);
            for k in 0..lp.len() {
                used[lp[k] as usize] += 1;
                // CCW seen from outside: consecutive edges turn around the outward normal.
                let a = hull.vertices()[lp[k] as usize];
                let b = hull.vertices()[lp[(k + 1) % lp.len()] as usize];
                let c = hull.vertices()[lp[(k + 2) % lp.len()] as usize];
                let turn = (b - a).cross(c - b).dot(face.normal);
                let scale = (b - a).length() * (c - b).length();
                assert!(
                    turn >= -tol * scale.sqrt(),
                    "face {fi} is not CCW / convex at {k}"
                );
            }
        }
        assert!(
            used.iter().all(|&n| n >= 3),
            "every vertex is a corner of 3+ faces"
        );
        assert!(
            max_outside(hull, hull.vertices()) <= tol,
            "convex within {tol}"
        );
    }

    #[test]
    fn cube_with_duplicates_and_face_points() {
        let mut points = Vec::new();
        for i in 0..8 {
            let c = Vec3::new(
                if i & 1 == 0 { -0.5 } else { 0.5 },
                if i & 2 == 0 { -0.5 } else { 0.5 },
                if i & 4 == 0 { -0.5 } else { 0.5 },
            );
            points.extend([c, c, c]);
        }
        for axis in [Vec3::X, Vec3::Y, Vec3::Z] {
            points.extend([0.5 * axis, -0.5 * axis]);
        }
        points.push(Vec3::ZERO);
        let hull = ConvexHull::from_points(&points).unwrap();
        assert_eq!(hull.vertices().len(), 8);
        assert_eq!(hull.faces().len(), 6);
        assert_eq!(hull.edges().len(), 12);
        assert!(hull.faces().iter().all(|f| f.count == 4));
        // Exactly representable cube: volume 1 up to f32 rounding of the sums.
        assert!(
            (hull.volume() - 1.0).abs() < 1e-6,
            "volume {}",
            hull.volume()
        );
        check_valid(&hull, 1e-6);
    }

    #[test]
    fn random_ball_cloud_is_enclosed_and_convex() {
        let mut rng = Lcg(7);
        let points: Vec<Vec3> = (0..2000).map(|_| rng.in_ball()).collect();
        let tol = ConvexHull::tolerance_for(&points);
        let hull = ConvexHull::from_points(&points).unwrap();
        check_valid(&hull, 2.0 * tol);
        assert!(max_outside(&hull, &points) <= 2.0 * tol);
        // Every hull vertex is an input point.
        assert!(hull.vertices().iter().all(|v| points.contains(v)));
    }

    #[test]
    fn near_flat_box_is_degenerate_thin_box_is_valid() {
        let box_cloud = |thickness: f32| {
            let mut rng = Lcg(11);
            let mut points: Vec<Vec3> = (0..8)
                .map(|i| {
                    Vec3::new(
                        if i & 1 == 0 { 0.0 } else { 1.0 },
                        if i & 2 == 0 { 0.0 } else { 1.0 },
                        if i & 4 == 0 { 0.0 } else { thickness },
                    )
                })
                .collect();
            points.extend(
                (0..200).map(|_| Vec3::new(rng.next(), rng.next(), thickness * rng.next())),
            );
            points
        };
        match ConvexHull::from_points(&box_cloud(1e-7)) {
            Err(HullError::Degenerate(msg)) => assert!(msg.contains("coplanar"), "{msg}"),
            other => panic!("expected a coplanar error, got {other:?}"),
        }
        let hull = ConvexHull::from_points(&box_cloud(1e-3)).unwrap();
        assert_eq!(hull.vertices().len(), 8);
        assert_eq!(hull.faces().len(), 6);
        assert!((hull.volume() - 1e-3).abs() < 1e-3 * 1e-5);
        check_valid(&hull, 1e-6);
    }

    #[test]
    fn other_degenerate_inputs() {
        let p = Vec3::new(1.0, 2.0, 3.0);
        let expect = |points: &[Vec3], word: &str| match ConvexHull::from_points(points) {
            Err(HullError::Degenerate(msg)) => assert!(msg.contains(word), "{msg}"),
            other => panic!("expected '{word}', got {other:?}"),
        };
        expect(&[p, p, p], "at least 4");
        expect(&[p; 10], "coincide");
        expect(&[p, p + Vec3::splat(1e-7), p, p], "coincide");
        let line: Vec<Vec3> = (0..10).map(|i| p + Vec3::X * i as f32).collect();
        expect(&line, "collinear");
        let plane: Vec<Vec3> = (0..10)
            .map(|i| Vec3::new(i as f32, (i * i) as f32, 0.0))
            .collect();
        expect(&plane, "coplanar");
    }

    #[test]
    fn non_finite_input_is_reported() {
        let mut points = ConvexHull::cuboid(Vec3::ONE).vertices().to_vec();
        points.insert(3, Vec3::new(0.0, f32::NAN, 0.0));
        assert!(matches!(
            ConvexHull::from_points(&points),
            Err(HullError::NonFinite { index: 3, .. })
        ));
        points[3] = Vec3::new(f32::INFINITY, 0.0, 0.0);
        assert!(matches!(
            ConvexHull::from_points(&points),
            Err(HullError::NonFinite { index: 3, .. })
        ));
    }

    /// Points on a cylinder of radius 0.1 and length 0.4 along `axis`: `sides` rim points per
    /// ring on 5 rings, plus concentric rings on both caps (many coplanar points).
    fn cylinder_cloud(sides: usize, axis: glam::Quat) -> Vec<Vec3> {
        let (r, h) = (0.1, 0.2);
        let mut points = Vec::new();
        for k in 0..sides {
            let a = 2.0 * PI * k as f32 / sides as f32;
            let (s, c) = a.sin_cos();
            for ring in 0..5 {
                points.push(Vec3::new(r * c, -h + 2.0 * h * ring as f32 / 4.0, r * s));
            }
            for inner in 1..4 {
                let ri = r * inner as f32 / 4.0;
                points.push(Vec3::new(ri * c, h, ri * s));
                points.push(Vec3::new(ri * c, -h, ri * s));
            }
        }
        points.push(Vec3::new(0.0, h, 0.0));
        points.push(Vec3::new(0.0, -h, 0.0));
        points.iter().map(|&p| axis * p).collect()
    }

    #[test]
    fn cylinder_caps_merge_into_one_face_each() {
        let sides = 24;
        // Aligned (caps exactly coplanar) and rotated (caps coplanar up to f32 rounding).
        for rotation in [
            glam::Quat::IDENTITY,
            glam::Quat::from_euler(glam::EulerRot::XYZ, 0.3, 0.7, -1.1),
        ] {
            let points = cylinder_cloud(sides, rotation);
            let tol = ConvexHull::tolerance_for(&points);
            let hull = ConvexHull::from_points(&points).unwrap();
            check_valid(&hull, 2.0 * tol);
            assert!(max_outside(&hull, &points) <= 2.0 * tol);
            let axis = rotation * Vec3::Y;
            let caps: Vec<&HullFace> = hull
                .faces()
                .iter()
                .filter(|f| f.normal.dot(axis).abs() > 0.999)
                .collect();
            assert_eq!(caps.len(), 2, "one face per cap");
            assert!(caps.iter().all(|f| f.count as usize == sides));
            // Rim: 2 * sides corners; sides quads + 2 caps.
            assert_eq!(hull.vertices().len(), 2 * sides);
            assert_eq!(hull.faces().len(), sides + 2);
            assert_eq!(hull.edges().len(), 3 * sides);
            // Prism volume: the regular polygon area times the length.
            let expect = 0.5 * sides as f32 * 0.01 * (2.0 * PI / sides as f32).sin() * 0.4;
            assert!(
                (hull.volume() - expect).abs() < 1e-5 * expect,
                "{} vs {expect}",
                hull.volume()
            );
        }
    }

    #[test]
    fn ten_thousand_points() {
        // A skin-like cloud: points on a bumpy ellipsoid, some duplicated, plus interior ones.
        let mut rng = Lcg(2024);
        let mut points = Vec::with_capacity(10_000);
        while points.len() < 10_000 {
            let d = rng.in_ball().normalize_or(Vec3::X);
            let bump = 1.0 + 0.02 * rng.next();
            let p = Vec3::new(0.15, 0.4, 0.1) * d * bump;
            points.push(p);
            if points.len() % 10 == 0 {
                points.push(p);
                points.push(0.5 * p);
            }
        }
        let tol = ConvexHull::tolerance_for(&points);
        let hull = ConvexHull::from_points(&points).unwrap();
        check_valid(&hull, 2.0 * tol);
        assert!(max_outside(&hull, &points) <= 2.0 * tol);
    }

    #[test]
    fn sphere_cloud_mass_matches_analytic_sphere() {
        // Points on the unit sphere: the hull is inscribed, so it lies inside the unit ball B(1)
        // and contains the ball B(r_in) of its nearest face plane. Each face's vertices lie on a
        // small circle of the sphere bounding an empty cap (no sample inside), of radius rho at
        // most the spacing's covering radius; then r_in = sqrt(1 - rho^2). On a hexagonal
        // spacing of area 4 pi / N per point, rho = sqrt(4 pi / N * 2 / (3 sqrt 3)); the
        // Fibonacci spiral is close to that, allow twice.
        let n = 2000;
        let points = fibonacci_sphere(n);
        let hull = ConvexHull::from_points(&points).unwrap();
        check_valid(&hull, 2.0 * ConvexHull::tolerance_for(&points));
        assert_eq!(hull.vertices().len(), n, "all points are corners");
        let rho = 2.0 * (4.0 * PI / n as f32 * 2.0 / (3.0 * 3f32.sqrt())).sqrt();
        let r_in_bound = (1.0 - rho * rho).sqrt();
        let r_in = hull
            .faces()
            .iter()
            .map(|f| f.distance)
            .fold(f32::INFINITY, f32::min);
        assert!(r_in >= r_in_bound, "inradius {r_in} < {r_in_bound}");
        // Inclusion B(r_in) <= hull <= B(1) bounds volume and the origin moments.
        let ball_volume = |r: f32| 4.0 / 3.0 * PI * r.powi(3);
        let ball_inertia = |r: f32| 8.0 * PI / 15.0 * r.powi(5);
        let v = hull.volume();
        assert!(
            v <= ball_volume(1.0) && v >= ball_volume(r_in),
            "volume {v}"
        );
        // Centroid: the missing shell (volume below V(1) - V(r_in)) within radius 1 moves it at
        // most that much over the hull volume.
        let c = hull.centroid();
        assert!(c.length() <= (ball_volume(1.0) - v) / v, "centroid {c}");
        // Inertia about the origin from the one about the centroid (parallel axes).
        let i = hull.unit_inertia()
            + (Mat3::from_diagonal(Vec3::splat(c.length_squared()))
                - glam::Mat3::from_cols(c * c.x, c * c.y, c * c.z))
                * v;
        let shell = ball_inertia(1.0) - ball_inertia(r_in);
        for k in 0..3 {
            let d = i.col(k)[k];
            assert!(
                d <= ball_inertia(1.0) && d >= ball_inertia(r_in),
                "I[{k}{k}] = {d}"
            );
            for l in 0..3 {
                if l != k {
                    // |int x y| over the missing shell <= half its int (x^2 + y^2).
                    assert!(
                        i.col(k)[l].abs() <= 0.5 * shell,
                        "I[{k}{l}] = {}",
                        i.col(k)[l]
                    );
                }
            }
        }
    }

    #[test]
    fn reduced_ellipsoid_keeps_shape() {
        // An inscribed polytope with n well-spread vertices on a sphere has 2n - 4 triangles of
        // side s, with sqrt(3)/4 s^2 = 2 pi / n; each leaves a cap of mean depth s^2 / 8, so it
        // keeps about 1 - 3 pi / (sqrt(3) n) of the volume: 83% at n = 32, 91.5% at n = 64.
        // The ratio is affine invariant, so it holds for an ellipsoid too. 90% at 32 vertices is
        // out of reach for any inscribed choice; the greedy rule must come within 3 points.
        let semi = Vec3::new(0.12, 0.35, 0.08);
        let points: Vec<Vec3> = fibonacci_sphere(2000).iter().map(|&p| p * semi).collect();
        let full = ConvexHull::from_points(&points).unwrap();
        let tol = ConvexHull::tolerance_for(&points);
        for budget in [32, 64] {
            let reduced = full.reduced(budget).unwrap();
            assert!(reduced.vertices().len() <= budget);
            check_valid(&reduced, 2.0 * tol);
            // Inscribed: every reduced vertex is a vertex of the full hull.
            assert!(
                reduced
                    .vertices()
                    .iter()
                    .all(|v| full.vertices().contains(v))
            );
            let ratio = reduced.volume() / full.volume();
            let estimate = 1.0 - 3.0 * PI / (3f32.sqrt() * budget as f32);
            assert!(
                ratio <= 1.0 && ratio >= estimate - 0.03,
                "{budget}: ratio {ratio}"
            );
            // The axis extremes are kept, so the bounding box is the full hull's.
            let (a, b) = (full.local_aabb(), reduced.local_aabb());
            assert!(a.min.abs_diff_eq(b.min, 1e-6) && a.max.abs_diff_eq(b.max, 1e-6));
        }
        // Small hulls are returned as they are; a budget under 4 is an error.
        let reduced = full.reduced(32).unwrap();
        assert_eq!(reduced.reduced(40).unwrap().vertices(), reduced.vertices());
        assert!(matches!(full.reduced(3), Err(HullError::Degenerate(_))));
        let direct = ConvexHull::from_points_reduced(&points, 32).unwrap();
        assert_eq!(direct.vertices(), reduced.vertices());
    }
}
