//! GJK distance between convex cores.
//!
//! This module owns the Gilbert-Johnson-Keerthi closest-point query between two convex sets
//! given by support mappings (points, segments, boxes, hulls), its simplex solver (point,
//! segment, triangle and tetrahedron, by Voronoi regions with barycentric weights) and the
//! exact closest-point helpers the round-shape routines share (point-segment,
//! segment-segment, point-triangle).
//!
//! GJK here does *not* resolve penetration: when the cores intersect it sets
//! [`GjkResult::overlapping`] and the caller uses its own fallback. For round shapes that
//! fallback (in `round.rs`) is a SAT face query of the polytope against the core: the core
//! only overlaps when a sphere or capsule sinks deeper than its radius, where the face of
//! least penetration is a good enough push-out direction.
//!
//! Both support mappings must be expressed in the same frame; callers work in the frame of
//! one of the shapes so that coordinates (and so rounding) stay at the shapes' own size.

use glam::Vec3;

/// Iteration cap. Cores are polytopes (point, segment, box, hull), on which GJK ends in a few
/// iterations when a support point repeats; the cap only bounds round-off cycling.
const MAX_ITERATIONS: u32 = 64;
/// Relative stop tolerance on the distance: stop when the gap between the upper bound
/// (`|v|`) and the lower bound (`v.w / |v|`) is below this fraction of `|v|`.
const RELATIVE_TOLERANCE: f32 = 1.0e-6;
/// Absolute stop tolerance on that gap, as a fraction of the problem's size (the largest
/// Minkowski-difference point seen): f32 round-off on `v.w` is a few 1e-7 of that size.
const ABSOLUTE_TOLERANCE: f32 = 2.0e-6;
/// A squared distance growing by more than this fraction in one step is a round-off failure.
const NO_PROGRESS: f32 = 1.0e-6;
/// Distances below this fraction of the problem's size count as an overlap of the cores.
const OVERLAP_TOLERANCE: f32 = 1.0e-6;

/// A convex set given by its support mapping.
pub(crate) trait SupportMap {
    /// The point of the set farthest along `dir` (any of them when several tie).
    fn support(&self, dir: Vec3) -> Vec3;
    /// Some point of the set, used to pick the first search direction.
    fn interior_point(&self) -> Vec3;
}

impl SupportMap for Vec3 {
    #[inline]
    fn support(&self, _dir: Vec3) -> Vec3 {
        *self
    }
    #[inline]
    fn interior_point(&self) -> Vec3 {
        *self
    }
}

/// The outcome of [`gjk_closest`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct GjkResult {
    /// Distance between the sets (m); 0 when they overlap. An upper bound of the true
    /// distance (the simplex lies inside the Minkowski difference), tight when GJK converged.
    pub distance: f32,
    /// A lower bound of the distance (m): the farthest support plane found, `v . w / |v|`;
    /// 0 when they overlap. Round-off can stop GJK before the bounds meet (a 100 m box
    /// against a hand touching it: 35 mm apart by `distance`, 0 in truth), so a decision that
    /// the sets are apart must use this one.
    pub lower_bound: f32,
    /// Closest point on A.
    pub point_a: Vec3,
    /// Closest point on B.
    pub point_b: Vec3,
    /// Unit direction from A to B (`(point_b - point_a) / distance`); zero when overlapping.
    pub normal: Vec3,
    /// True when the sets intersect (or are closer than the round-off tolerance).
    pub overlapping: bool,
    /// Iterations used.
    pub iterations: u32,
}

/// One simplex vertex: a point `w = a - b` of the Minkowski difference and its two sources.
#[derive(Clone, Copy, Debug, Default)]
struct Vertex {
    w: Vec3,
    a: Vec3,
    b: Vec3,
}

/// Up to four vertices with the barycentric weights of the point closest to the origin.
#[derive(Clone, Copy, Debug, Default)]
struct Simplex {
    vertices: [Vertex; 4],
    weights: [f32; 4],
    len: usize,
}

impl Simplex {
    fn closest(&self) -> Vec3 {
        (0..self.len).fold(Vec3::ZERO, |acc, i| {
            acc + self.weights[i] * self.vertices[i].w
        })
    }

    fn witnesses(&self) -> (Vec3, Vec3) {
        (0..self.len).fold((Vec3::ZERO, Vec3::ZERO), |(pa, pb), i| {
            let (v, s) = (self.vertices[i], self.weights[i]);
            (pa + s * v.a, pb + s * v.b)
        })
    }

    fn contains(&self, w: Vec3) -> bool {
        self.vertices[..self.len].iter().any(|v| v.w == w)
    }

    /// Keeps the vertices with a positive weight (the feature that holds the closest point).
    fn compact(&mut self) {
        let mut n = 0;
        for i in 0..self.len {
            if self.weights[i] > 0.0 {
                self.vertices[n] = self.vertices[i];
                self.weights[n] = self.weights[i];
                n += 1;
            }
        }
        self.len = n;
    }

    /// Finds the point of the simplex closest to the origin, stores its weights and drops the
    /// vertices it does not need. Returns true when the origin lies inside a tetrahedron.
    fn solve(&mut self) -> bool {
        match self.len {
            1 => {
                self.weights[0] = 1.0;
            }
            2 => {
                let (a, b) = (self.vertices[0].w, self.vertices[1].w);
                let t = segment_parameter(Vec3::ZERO, a, b);
                self.weights[0] = 1.0 - t;
                self.weights[1] = t;
            }
            3 => {
                let (_, bary) = closest_on_triangle(
                    Vec3::ZERO,
                    self.vertices[0].w,
                    self.vertices[1].w,
                    self.vertices[2].w,
                );
                self.weights[..3].copy_from_slice(&bary.to_array());
            }
            4 => return self.solve_tetrahedron(),
            _ => {}
        }
        self.compact();
        false
    }

    fn solve_tetrahedron(&mut self) -> bool {
        let w = [
            self.vertices[0].w,
            self.vertices[1].w,
            self.vertices[2].w,
            self.vertices[3].w,
        ];
        // Faces as (i, j, k, opposite).
        const FACES: [[usize; 4]; 4] = [[0, 1, 2, 3], [0, 2, 3, 1], [0, 3, 1, 2], [1, 3, 2, 0]];
        let mut best: Option<(f32, [usize; 3], Vec3)> = None;
        for [i, j, k, o] in FACES {
            let n = (w[j] - w[i]).cross(w[k] - w[i]);
            let side_origin = -n.dot(w[i]);
            let side_opposite = n.dot(w[o] - w[i]);
            // A flat tetrahedron has no inside: test every face then.
            let flat = side_opposite.abs() <= 1.0e-5 * n.length() * (w[o] - w[i]).length();
            if !(flat || side_origin * side_opposite < 0.0) {
                continue;
            }
            let (p, bary) = closest_on_triangle(Vec3::ZERO, w[i], w[j], w[k]);
            let d2 = p.length_squared();
            if best.is_none_or(|(bd, _, _)| d2 < bd) {
                best = Some((d2, [i, j, k], bary));
            }
        }
        let Some((_, idx, bary)) = best else {
            return true;
        };
        let vertices = self.vertices;
        for (slot, (&i, s)) in idx.iter().zip(bary.to_array()).enumerate() {
            self.vertices[slot] = vertices[i];
            self.weights[slot] = s;
        }
        self.len = 3;
        self.compact();
        false
    }
}

/// The closest points between two convex sets (GJK). Both support mappings use one frame.
pub(crate) fn gjk_closest<A: SupportMap + ?Sized, B: SupportMap + ?Sized>(
    a: &A,
    b: &B,
) -> GjkResult {
    let vertex = |dir: Vec3| {
        let (pa, pb) = (a.support(dir), b.support(-dir));
        Vertex {
            w: pa - pb,
            a: pa,
            b: pb,
        }
    };
    let start = a.interior_point() - b.interior_point();
    let first_dir = if start.length_squared() > 0.0 {
        -start
    } else {
        Vec3::X
    };
    let mut simplex = Simplex::default();
    simplex.vertices[0] = vertex(first_dir);
    simplex.weights[0] = 1.0;
    simplex.len = 1;
    let mut v = simplex.vertices[0].w;
    let mut size_sq = v.length_squared().max(start.length_squared());
    let mut lower_bound = 0.0f32;
    let mut iterations = 0;
    while iterations < MAX_ITERATIONS {
        iterations += 1;
        let vv = v.length_squared();
        if vv <= OVERLAP_TOLERANCE * OVERLAP_TOLERANCE * size_sq {
            return overlap(&simplex, iterations);
        }
        let next = vertex(-v);
        size_sq = size_sq.max(next.w.length_squared());
        // Every point of the difference lies beyond the plane through `next` normal to `v`.
        let v_len = vv.sqrt();
        let vw = v.dot(next.w);
        lower_bound = lower_bound.max(vw / v_len);
        if simplex.contains(next.w) || simplex.len >= 4 {
            // A repeated support point: the simplex holds the closest feature. (A full
            // simplex cannot happen for finite input: a solved one keeps at most 3 vertices.)
            break;
        }
        // |v| * (upper bound - lower bound) of the distance.
        let gap = vv - vw;
        let tolerance = v_len * (RELATIVE_TOLERANCE * v_len + ABSOLUTE_TOLERANCE * size_sq.sqrt());
        let converged = gap <= tolerance;
        // Even when converged, add the new vertex: the distance no longer changes, but on a
        // short feature the closest point can still move sideways by gap / feature length.
        let previous = simplex;
        simplex.vertices[simplex.len] = next;
        simplex.len += 1;
        if simplex.solve() {
            // The previous simplex lies in `v.x >= |v|^2 > 0`: the origin can only be inside
            // the new one if the new vertex is past it. Otherwise this is round-off.
            if vw <= 0.0 {
                return overlap(&simplex, iterations);
            }
            simplex = previous;
            break;
        }
        let v_next = simplex.closest();
        let vv_next = v_next.length_squared();
        if simplex.len == 0 || vv_next.is_nan() || vv_next > vv * (1.0 + NO_PROGRESS) {
            // Round-off made things worse: the previous simplex is the best answer.
            simplex = previous;
            break;
        }
        // `vv_next >= vv`: the distance cannot shrink any more in f32.
        if converged || vv_next >= vv {
            break;
        }
        v = v_next;
    }
    let v = simplex.closest();
    let distance = v.length();
    if distance <= OVERLAP_TOLERANCE * size_sq.sqrt() || distance.is_nan() {
        return overlap(&simplex, iterations);
    }
    let (point_a, point_b) = simplex.witnesses();
    GjkResult {
        distance,
        lower_bound: lower_bound.min(distance),
        point_a,
        point_b,
        normal: -v / distance,
        overlapping: false,
        iterations,
    }
}

fn overlap(simplex: &Simplex, iterations: u32) -> GjkResult {
    let (point_a, point_b) = simplex.witnesses();
    GjkResult {
        distance: 0.0,
        lower_bound: 0.0,
        point_a,
        point_b,
        normal: Vec3::ZERO,
        overlapping: true,
        iterations,
    }
}

/// The parameter `t` in `[0, 1]` of the point of segment `a + t (b - a)` closest to `p`.
#[inline]
pub(crate) fn segment_parameter(p: Vec3, a: Vec3, b: Vec3) -> f32 {
    let ab = b - a;
    let len_sq = ab.length_squared();
    if len_sq <= f32::MIN_POSITIVE {
        return 0.0;
    }
    ((p - a).dot(ab) / len_sq).clamp(0.0, 1.0)
}

/// The closest points between segments `p0 p1` and `q0 q1`, as parameters `(s, t)` in
/// `[0, 1]`. Robust for parallel and zero-length segments (then one valid pair of the many).
pub(crate) fn segment_segment(p0: Vec3, p1: Vec3, q0: Vec3, q1: Vec3) -> (f32, f32) {
    let d1 = p1 - p0;
    let d2 = q1 - q0;
    let r = p0 - q0;
    let a = d1.length_squared();
    let e = d2.length_squared();
    let f = d2.dot(r);
    let tiny = f32::MIN_POSITIVE;
    if a <= tiny && e <= tiny {
        return (0.0, 0.0);
    }
    if a <= tiny {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = d1.dot(r);
    if e <= tiny {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = d1.dot(d2);
    // a e - b^2 = |d1 x d2|^2: below round-off the lines are parallel and any s works.
    let denom = a * e - b * b;
    let mut s = if denom > 1.0e-6 * a * e {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

/// The point of triangle `a b c` closest to `p`, and its barycentric weights (for `a`, `b`,
/// `c`; exactly zero for the vertices off the closest feature). Voronoi regions of the
/// vertices, then the edges, then the face; degenerate triangles fall back to their edges.
pub(crate) fn closest_on_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> (Vec3, Vec3) {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, Vec3::X);
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, Vec3::Y);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let t = d1 / (d1 - d3);
        return (a + t * ab, Vec3::new(1.0 - t, t, 0.0));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, Vec3::Z);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let t = d2 / (d2 - d6);
        return (a + t * ac, Vec3::new(1.0 - t, 0.0, t));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        let t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + t * (c - b), Vec3::new(0.0, 1.0 - t, t));
    }
    // va + vb + vc = |ab x ac|^2: near zero the triangle is a segment or a point.
    let sum = va + vb + vc;
    if sum <= 1.0e-7 * ab.length_squared() * ac.length_squared() || !sum.is_finite() {
        return closest_on_degenerate_triangle(p, a, b, c);
    }
    closest_inside_triangle(p, [a, b, c])
}

/// The projection of `p` on the plane of a triangle known to hold it, with its weights.
/// The region weights above cancel badly on thin triangles (a GJK simplex across a short
/// capsule core and a long box edge), so this solves the 2x2 normal equations from the
/// vertex opposite the longest edge, where the two edges meet at the widest angle and the
/// Gram determinant does not cancel.
fn closest_inside_triangle(p: Vec3, v: [Vec3; 3]) -> (Vec3, Vec3) {
    let len = [
        (v[2] - v[1]).length_squared(),
        (v[0] - v[2]).length_squared(),
        (v[1] - v[0]).length_squared(),
    ];
    let o = if len[0] >= len[1] && len[0] >= len[2] {
        0
    } else if len[1] >= len[2] {
        1
    } else {
        2
    };
    let (i, j) = ((o + 1) % 3, (o + 2) % 3);
    let (e1, e2) = (v[i] - v[o], v[j] - v[o]);
    let r = p - v[o];
    let (g11, g12, g22) = (e1.length_squared(), e1.dot(e2), e2.length_squared());
    let (r1, r2) = (e1.dot(r), e2.dot(r));
    let det = g11 * g22 - g12 * g12;
    let s = ((r1 * g22 - r2 * g12) / det).clamp(0.0, 1.0);
    let t = ((g11 * r2 - g12 * r1) / det).clamp(0.0, 1.0 - s);
    let mut w = [0.0; 3];
    w[o] = 1.0 - s - t;
    w[i] = s;
    w[j] = t;
    (v[o] + s * e1 + t * e2, Vec3::from_array(w))
}

fn closest_on_degenerate_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> (Vec3, Vec3) {
    let mut best = (a, Vec3::X);
    let mut best_d2 = (a - p).length_squared();
    for (u, v, iu, iv) in [(a, b, 0, 1), (b, c, 1, 2), (a, c, 0, 2)] {
        let t = segment_parameter(p, u, v);
        let q = u + t * (v - u);
        let d2 = (q - p).length_squared();
        if d2 < best_d2 {
            let mut bary = [0.0; 3];
            bary[iu] = 1.0 - t;
            bary[iv] = t;
            best = (q, Vec3::from_array(bary));
            best_d2 = d2;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Pose;
    use crate::shape::ConvexHull;
    use glam::Quat;

    /// A box or hull placed in the world, for testing GJK on its own.
    struct Placed<'a> {
        hull: &'a ConvexHull,
        pose: Pose,
    }

    impl SupportMap for Placed<'_> {
        fn support(&self, dir: Vec3) -> Vec3 {
            let local = self.hull.support(self.pose.inverse_transform_vector(dir));
            self.pose.transform_point(local)
        }
        fn interior_point(&self) -> Vec3 {
            self.pose.transform_point(self.hull.centroid())
        }
    }

    /// The segment from `a` to `b` (a capsule core).
    #[derive(Clone, Copy, Debug, PartialEq)]
    struct Segment {
        a: Vec3,
        b: Vec3,
    }

    impl SupportMap for Segment {
        #[inline]
        fn support(&self, dir: Vec3) -> Vec3 {
            if (self.b - self.a).dot(dir) > 0.0 {
                self.b
            } else {
                self.a
            }
        }
        #[inline]
        fn interior_point(&self) -> Vec3 {
            0.5 * (self.a + self.b)
        }
    }

    /// A small deterministic generator of numbers in [-1, 1].
    struct Lcg(u64);

    impl Lcg {
        fn next(&mut self) -> f32 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        }
        fn vec(&mut self) -> Vec3 {
            Vec3::new(self.next(), self.next(), self.next())
        }
    }

    fn check_witnesses(r: &GjkResult, tol: f32) {
        assert!(!r.overlapping);
        assert!(((r.point_b - r.point_a).length() - r.distance).abs() < tol);
        assert!((r.point_a + r.normal * r.distance - r.point_b).length() < tol);
        assert!((r.normal.length() - 1.0).abs() < 1e-5);
    }

    #[test]
    fn point_to_box_regions() {
        let cube = ConvexHull::cuboid(Vec3::splat(0.5));
        let b = Placed {
            hull: &cube,
            pose: Pose::IDENTITY,
        };
        // Face, edge and vertex regions of the unit cube, distances by Pythagoras.
        let cases = [
            (Vec3::new(0.2, 1.5, -0.1), 1.0, Vec3::new(0.2, 0.5, -0.1)),
            (
                Vec3::new(1.5, 1.5, 0.3),
                2.0f32.sqrt(),
                Vec3::new(0.5, 0.5, 0.3),
            ),
            (Vec3::new(1.5, -2.5, 2.5), 3.0, Vec3::new(0.5, -0.5, 0.5)),
        ];
        for (p, d, q) in cases {
            let r = gjk_closest(&p, &b);
            check_witnesses(&r, 1e-5);
            assert!((r.distance - d).abs() < 1e-5, "{r:?}");
            assert!((r.point_b - q).length() < 1e-5, "{r:?}");
        }
    }

    #[test]
    fn box_to_box_distance() {
        let a_hull = ConvexHull::cuboid(Vec3::new(1.0, 0.5, 0.5));
        let b_hull = ConvexHull::cuboid(Vec3::splat(0.5));
        let a = Placed {
            hull: &a_hull,
            pose: Pose::new(Vec3::new(10.0, -3.0, 2.0), Quat::IDENTITY),
        };
        // B rotated 45 deg about Z, its edge pointing at A's +X face across a 0.3 m gap:
        // the edge lies at x = 1 + 0.3, the centre sqrt(2)/2 further.
        let h = 0.5 * 2.0f32.sqrt();
        let b = Placed {
            hull: &b_hull,
            pose: Pose::new(
                Vec3::new(10.0 + 1.3 + h, -3.0 + 0.1, 2.0),
                Quat::from_rotation_z(std::f32::consts::FRAC_PI_4),
            ),
        };
        let r = gjk_closest(&a, &b);
        check_witnesses(&r, 1e-4);
        assert!((r.distance - 0.3).abs() < 1e-4, "{r:?}");
        assert!((r.normal - Vec3::X).length() < 1e-3, "{r:?}");
        assert!((r.point_a.x - 11.0).abs() < 1e-4);
        // Overlapping boxes are reported as such.
        let b2 = Placed {
            hull: &b_hull,
            pose: Pose::from_translation(Vec3::new(11.2, -3.0, 2.0)),
        };
        assert!(gjk_closest(&a, &b2).overlapping);
    }

    #[test]
    fn segment_to_hull_distance() {
        // A tetrahedron with its base on y = 0 and apex at y = 1.
        let verts = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let loops: [&[u32]; 4] = [&[0, 1, 2], &[0, 3, 1], &[0, 2, 3], &[1, 3, 2]];
        let tet = ConvexHull::from_face_loops(verts, &loops).unwrap();
        let b = Placed {
            hull: &tet,
            pose: Pose::IDENTITY,
        };
        // A segment below the base, parallel to it: distance 0.4 to the base plane.
        let seg = Segment {
            a: Vec3::new(0.1, -0.4, 0.2),
            b: Vec3::new(0.3, -0.4, 0.1),
        };
        let r = gjk_closest(&seg, &b);
        check_witnesses(&r, 1e-5);
        assert!((r.distance - 0.4).abs() < 1e-5, "{r:?}");
        assert!((r.normal - Vec3::Y).length() < 1e-4);
        // A segment facing the slanted face x + y + z = 1 (normal (1,1,1)/sqrt 3), parallel to
        // it, offset by 0.5 along the normal from points of that face.
        let n = Vec3::ONE / 3.0f32.sqrt();
        let on_face_0 = Vec3::new(0.5, 0.25, 0.25);
        let on_face_1 = Vec3::new(0.25, 0.25, 0.5);
        let seg = Segment {
            a: on_face_0 + 0.5 * n,
            b: on_face_1 + 0.5 * n,
        };
        let r = gjk_closest(&seg, &b);
        check_witnesses(&r, 1e-5);
        assert!((r.distance - 0.5).abs() < 1e-5, "{r:?}");
        assert!((r.normal + n).length() < 1e-4);
        // A segment through the hull overlaps it.
        let seg = Segment {
            a: Vec3::new(0.2, -1.0, 0.2),
            b: Vec3::new(0.2, 2.0, 0.2),
        };
        assert!(gjk_closest(&seg, &b).overlapping);
    }

    /// Against a 100 m floor box GJK's f32 simplex can stop short (its upper bound `distance`
    /// then says centimetres apart); `lower_bound` never exceeds the true distance and
    /// `distance` never falls below it. Small rotated boxes from touching to 2 cm above.
    #[test]
    fn bounds_bracket_the_distance_against_a_huge_box() {
        let floor = ConvexHull::cuboid(Vec3::new(100.0, 1.0, 100.0));
        let floor = Placed {
            hull: &floor,
            pose: Pose::from_translation(Vec3::new(0.0, -1.0, 0.0)),
        };
        let small = ConvexHull::cuboid(Vec3::new(0.04, 0.02, 0.09));
        let mut rng = Lcg(11);
        let mut stopped_short = 0;
        for k in 0..400 {
            let rotation = Quat::from_euler(
                glam::EulerRot::XYZ,
                rng.next() * 3.0,
                rng.next() * 3.0,
                rng.next() * 3.0,
            );
            let lowest = small
                .vertices()
                .iter()
                .map(|v| (rotation * *v).y)
                .fold(f32::INFINITY, f32::min);
            let gap = 0.02 * (k % 20) as f32 / 19.0;
            let pose = Pose::new(Vec3::new(rng.next(), gap - lowest, rng.next()), rotation);
            let r = gjk_closest(&floor, &Placed { hull: &small, pose });
            // Rounding of coordinates up to 100 m in f32 (ulp 7.6e-6 m).
            let tol = 2e-5;
            assert!(r.lower_bound <= gap + tol, "lower bound {r:?} above {gap}");
            assert!(
                r.overlapping || r.distance >= gap - tol,
                "{r:?} below {gap}"
            );
            if r.distance > gap + 1e-3 {
                stopped_short += 1;
            }
        }
        // The case this guards against does occur here (reported, not required).
        println!("{stopped_short} of 400 runs stopped more than 1 mm short");
    }

    #[test]
    fn random_segments_against_boxes_match_a_line_search() {
        // Reference: the distance from the box along the segment is convex in the segment
        // parameter, so a golden-section search finds its minimum independently of GJK.
        let mut rng = Lcg(7);
        let mut separated = 0;
        for _ in 0..400 {
            let half = Vec3::new(rng.next(), rng.next(), rng.next()).abs() * 0.8 + Vec3::splat(0.2);
            let hull = ConvexHull::cuboid(half);
            let pose = Pose::new(
                rng.vec() * 2.0,
                Quat::from_euler(
                    glam::EulerRot::XYZ,
                    rng.next() * 3.0,
                    rng.next() * 3.0,
                    rng.next() * 3.0,
                ),
            );
            let seg = Segment {
                a: rng.vec() * 3.0,
                b: rng.vec() * 3.0,
            };
            let (la, lb) = (
                pose.inverse_transform_point(seg.a),
                pose.inverse_transform_point(seg.b),
            );
            let dist = |t: f32| {
                let p = la.lerp(lb, t);
                (p - p.clamp(-half, half)).length()
            };
            let (mut lo, mut hi) = (0.0f32, 1.0f32);
            let g = 0.618_034f32;
            for _ in 0..80 {
                let (m1, m2) = (hi - g * (hi - lo), lo + g * (hi - lo));
                if dist(m1) <= dist(m2) {
                    hi = m2;
                } else {
                    lo = m1;
                }
            }
            let reference = dist(0.5 * (lo + hi)).min(dist(0.0)).min(dist(1.0));
            let r = gjk_closest(&seg, &Placed { hull: &hull, pose });
            if reference > 1e-4 {
                separated += 1;
                check_witnesses(&r, 1e-5);
                assert!(
                    (r.distance - reference).abs() < 1e-5,
                    "{r:?} vs {reference}"
                );
                // The witness on the box is on its surface (local clamp leaves it in place).
                let q = pose.inverse_transform_point(r.point_b);
                assert!((q - q.clamp(-half, half)).length() < 1e-5);
            } else if reference == 0.0 {
                assert!(r.overlapping || r.distance < 1e-5, "{r:?}");
            }
        }
        assert!(separated > 100);
    }

    #[test]
    fn non_finite_input_does_not_panic() {
        let cube = ConvexHull::cuboid(Vec3::splat(0.5));
        let b = Placed {
            hull: &cube,
            pose: Pose::IDENTITY,
        };
        let r = gjk_closest(&Vec3::NAN, &b);
        assert!(r.overlapping || !r.distance.is_finite() || r.point_a.is_nan());
    }

    #[test]
    fn segment_to_segment_cases() {
        // Crossed at right angles, 0.5 apart.
        let (s, t) = segment_segment(
            -Vec3::X,
            Vec3::X,
            Vec3::new(0.0, 0.5, -1.0),
            Vec3::new(0.0, 0.5, 1.0),
        );
        assert!((s - 0.5).abs() < 1e-6 && (t - 0.5).abs() < 1e-6);
        // Parallel and overlapping: any pair at the true distance.
        let (p0, p1) = (Vec3::ZERO, Vec3::new(2.0, 0.0, 0.0));
        let (q0, q1) = (Vec3::new(1.0, 0.3, 0.0), Vec3::new(3.0, 0.3, 0.0));
        let (s, t) = segment_segment(p0, p1, q0, q1);
        let d = (p0.lerp(p1, s) - q0.lerp(q1, t)).length();
        assert!((d - 0.3).abs() < 1e-6);
        // Parallel, disjoint along the line: the facing ends.
        let (s, t) = segment_segment(p0, p1, Vec3::new(3.0, 0.3, 0.0), Vec3::new(4.0, 0.3, 0.0));
        assert!((s - 1.0).abs() < 1e-6 && t.abs() < 1e-6);
        // Zero-length segment.
        let (_, t) = segment_segment(Vec3::Y, Vec3::Y, p0, p1);
        assert!(t.abs() < 1e-6);
    }

    #[test]
    fn triangle_regions() {
        let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::Y);
        let (q, w) = closest_on_triangle(Vec3::new(0.25, 0.25, 1.0), a, b, c);
        assert!((q - Vec3::new(0.25, 0.25, 0.0)).length() < 1e-6);
        assert!((w - Vec3::new(0.5, 0.25, 0.25)).length() < 1e-6);
        let (q, w) = closest_on_triangle(Vec3::new(0.5, -1.0, 0.3), a, b, c);
        assert!((q - Vec3::new(0.5, 0.0, 0.0)).length() < 1e-6 && w.z == 0.0);
        let (q, _) = closest_on_triangle(Vec3::new(2.0, -1.0, 0.0), a, b, c);
        assert!((q - b).length() < 1e-6);
        let (q, _) = closest_on_triangle(Vec3::new(1.0, 1.0, 0.0), a, b, c);
        assert!((q - Vec3::new(0.5, 0.5, 0.0)).length() < 1e-6);
        // Collinear "triangle": the closest point of the segment it spans.
        let (q, _) = closest_on_triangle(Vec3::new(0.5, 1.0, 0.0), a, Vec3::X, 2.0 * Vec3::X);
        assert!((q - Vec3::new(0.5, 0.0, 0.0)).length() < 1e-6);
    }
}
