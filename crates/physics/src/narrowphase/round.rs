//! Sphere and capsule contacts.
//!
//! This module owns every contact whose first shape is round: a sphere or a capsule against
//! a sphere, capsule, box, hull, plane or triangle. A round shape is a *core* (a point or a
//! segment) plus a radius, so each routine finds the closest points between the cores and
//! subtracts the radii. Sphere and capsule pairs are closed form; boxes and hulls use GJK on
//! the core in the polytope's local frame, with a SAT face query as the fallback when the
//! core itself penetrates (deeper than the radius). A capsule lying along a face, a triangle
//! or another capsule gets two points (the ends of the clipped segment), each with its own
//! separation, so it rests flat instead of see-sawing on one point.
//!
//! Everything here works on the stack: no allocation on this, the ragdoll's hottest path.
//!
//! Feature ids: bits 0-1 name the feature of the round shape's core (0 = the sphere centre or
//! the capsule's first end, 1 = its second end, 2 = inside the segment; for two clipped
//! points, 0 and 1 are the ends towards the first and second capsule end); bits 2 and up name
//! B's feature: for a sphere or capsule the same code (3 = a parallel capsule pair), for a
//! box or hull the index of the face that carries or faces the contact, for a triangle
//! 0 = its face, 1-3 = the edge opposite vertex 0-2, 4-6 = vertex 0-2.

use glam::Vec3;

use super::gjk::{self, GjkResult, SupportMap};
use super::{ContactManifold, ContactPoint, MAX_MANIFOLD_POINTS};
use crate::math::{Pose, orthonormal_basis};
use crate::shape::{ConvexHull, Shape};

/// A capsule axis counts as parallel to a face (or to another axis) when the sine of the
/// angle between them is below this (about 5.7 deg). Generous on purpose: each clipped point
/// carries its own exact separation, and points beyond the margin are dropped anyway.
const PARALLEL_SIN: f32 = 0.1;
/// A face carries a capsule's two-point contact only when the closest-point normal is within
/// this cosine of the face normal (2 deg): the capsule is over the face (the normal is then
/// the face normal up to round-off), not tipping over one of its edges. Just past an edge,
/// the clipped interval is stretched to hold the exact closest point, whose height above the
/// face plane understates its separation by at most `distance * (1 - FACE_COS)`.
const FACE_COS: f32 = 0.9994;
/// Two points need the clipped part of the segment to exceed this fraction of its length;
/// below it the single closest point says the same.
const MIN_CLIP_FRACTION: f32 = 1.0e-3;
/// A segment parameter this close to 0 or 1 is at that end (for feature ids).
const END_PARAMETER: f32 = 1.0e-5;
/// Closest points closer than this fraction of the shapes' size have no usable direction.
const DIRECTION_TOLERANCE: f32 = 1.0e-6;

/// B feature code of a parallel capsule pair.
const PARALLEL_PAIR: u32 = 3;

/// The core of a round shape: a point (sphere) or a segment (capsule).
#[derive(Clone, Copy, Debug)]
enum Core {
    Point(Vec3),
    Segment(Vec3, Vec3),
}

impl Core {
    fn map(self, f: impl Fn(Vec3) -> Vec3) -> Core {
        match self {
            Core::Point(p) => Core::Point(f(p)),
            Core::Segment(a, b) => Core::Segment(f(a), f(b)),
        }
    }

    /// Feature code (bits 0-1 of an id) of the core point nearest to `p`.
    fn feature_at(&self, p: Vec3) -> u32 {
        match *self {
            Core::Point(_) => 0,
            Core::Segment(a, b) => parameter_feature(gjk::segment_parameter(p, a, b)),
        }
    }
}

impl SupportMap for Core {
    #[inline]
    fn support(&self, dir: Vec3) -> Vec3 {
        match *self {
            Core::Point(p) => p,
            Core::Segment(a, b) => {
                if (b - a).dot(dir) > 0.0 {
                    b
                } else {
                    a
                }
            }
        }
    }
    #[inline]
    fn interior_point(&self) -> Vec3 {
        match *self {
            Core::Point(p) => p,
            Core::Segment(a, b) => 0.5 * (a + b),
        }
    }
}

#[inline]
fn parameter_feature(t: f32) -> u32 {
    if t <= END_PARAMETER {
        0
    } else if t >= 1.0 - END_PARAMETER {
        1
    } else {
        2
    }
}

/// The core of a round shape in world axes relative to `origin`, with its radius; `None`
/// for other shapes. Coordinates relative to a nearby origin keep round-off at the shapes'
/// size rather than at their distance from the world origin.
/// The radius of a sphere or capsule's bounding sphere about its pose's position (m).
#[inline]
fn round_reach(shape: &Shape) -> Option<f32> {
    match *shape {
        Shape::Sphere { radius } => Some(radius.max(0.0)),
        Shape::Capsule {
            half_height,
            radius,
        } => Some(half_height.max(0.0) + radius.max(0.0)),
        _ => None,
    }
}

fn round_core(shape: &Shape, pose: &Pose, origin: Vec3) -> Option<(Core, f32)> {
    let centre = pose.position - origin;
    match *shape {
        Shape::Sphere { radius } => Some((Core::Point(centre), radius.max(0.0))),
        Shape::Capsule {
            half_height,
            radius,
        } => {
            if half_height > 0.0 {
                let h = pose.rotation * Vec3::new(0.0, half_height, 0.0);
                Some((Core::Segment(centre - h, centre + h), radius.max(0.0)))
            } else {
                Some((Core::Point(centre), radius.max(0.0)))
            }
        }
        _ => None,
    }
}

// ---------------------------------------------------------------------------------------
// Manifold filling.

#[inline]
fn begin(out: &mut ContactManifold, normal: Vec3) {
    out.normal = normal;
    out.count = 0;
}

#[inline]
fn push(out: &mut ContactManifold, point: Vec3, separation: f32, id: u32) {
    let i = out.count as usize;
    if i < MAX_MANIFOLD_POINTS {
        out.points[i] = ContactPoint {
            point,
            separation,
            id,
        };
        out.count += 1;
    }
}

/// Drops everything when a NaN or infinity crept in (bad poses); true when points remain.
fn finish(out: &mut ContactManifold) -> bool {
    let finite = out.normal.is_finite()
        && out
            .points()
            .iter()
            .all(|p| p.point.is_finite() && p.separation.is_finite());
    if !finite {
        out.count = 0;
    }
    out.count > 0
}

#[inline]
fn nothing(out: &mut ContactManifold) -> bool {
    out.count = 0;
    false
}

/// The point midway between A's surface (`core_a + normal * radius_a`) and B's surface point.
#[inline]
fn midpoint(core_a: Vec3, normal: Vec3, radius_a: f32, surface_b: Vec3) -> Vec3 {
    0.5 * (core_a + normal * radius_a + surface_b)
}

// ---------------------------------------------------------------------------------------
// Entry points.

/// A sphere or capsule `a` against any convex shape `b` (sphere, capsule, cuboid, hull).
/// Normal from A to B. Returns true when `out` holds at least one point.
pub(crate) fn round_shape(
    a: &Shape,
    pose_a: &Pose,
    b: &Shape,
    pose_b: &Pose,
    margin: f32,
    out: &mut ContactManifold,
) -> bool {
    if margin.is_nan() || !pose_a.is_finite() || !pose_b.is_finite() {
        return nothing(out);
    }
    match b {
        Shape::Sphere { .. } | Shape::Capsule { .. } => {
            // Bounding spheres first: most round pairs the broadphase hands over are apart
            // (limbs whose boxes overlap), and the exact test costs a segment-segment query.
            if let (Some(reach_a), Some(reach_b)) = (round_reach(a), round_reach(b)) {
                let reach = reach_a + reach_b + margin;
                // Skip only when the exact separation is surely >= margin: the centre distance
                // minus the reaches bounds it from below, and the slack covers the rounding of
                // the exact routine (relative 1e-5 of the sizes involved).
                let slack = 1e-5 * (reach.abs() + 1.0);
                let d2 = (pose_b.position - pose_a.position).length_squared();
                let far = reach + slack;
                if far > 0.0 && d2 > far * far {
                    return nothing(out);
                }
            }
            let origin = pose_a.position;
            let (Some((core_a, ra)), Some((core_b, rb))) =
                (round_core(a, pose_a, origin), round_core(b, pose_b, origin))
            else {
                return nothing(out);
            };
            round_round(core_a, ra, core_b, rb, origin, margin, out)
        }
        Shape::Cuboid { half_extents } => round_polytope(
            a,
            pose_a,
            Polytope::Cuboid(half_extents.abs()),
            pose_b,
            margin,
            out,
        ),
        Shape::ConvexHull(hull) => {
            round_polytope(a, pose_a, Polytope::Hull(hull), pose_b, margin, out)
        }
        Shape::Plane { .. } | Shape::TriMesh(_) => nothing(out),
    }
}

/// A sphere or capsule against the plane `dot(plane_normal, x) = plane_offset` (world; the
/// solid side is below). Normal from the shape to the plane, i.e. `-plane_normal`.
pub(crate) fn round_plane(
    a: &Shape,
    pose_a: &Pose,
    plane_normal: Vec3,
    plane_offset: f32,
    margin: f32,
    out: &mut ContactManifold,
) -> bool {
    if margin.is_nan() || !pose_a.is_finite() || !plane_normal.is_finite() {
        return nothing(out);
    }
    // Relative to the plane point nearest the world origin, like the other routines.
    let origin = plane_normal * plane_offset;
    let Some((core, radius)) = round_core(a, pose_a, origin) else {
        return nothing(out);
    };
    let normal = -plane_normal;
    begin(out, normal);
    let mut add = |p: Vec3, id: u32| {
        let height = plane_normal.dot(p);
        let separation = height - radius;
        if separation < margin {
            let on_plane = p - plane_normal * height;
            push(
                out,
                origin + midpoint(p, normal, radius, on_plane),
                separation,
                id,
            );
        }
    };
    match core {
        Core::Point(p) => add(p, 0),
        Core::Segment(p0, p1) => {
            add(p0, 0);
            add(p1, 1);
        }
    }
    finish(out)
}

/// A sphere or capsule against one world triangle (two-sided). Normal from the shape to the
/// triangle.
pub(crate) fn round_triangle(
    a: &Shape,
    pose_a: &Pose,
    triangle: [Vec3; 3],
    margin: f32,
    out: &mut ContactManifold,
) -> bool {
    if margin.is_nan() || !pose_a.is_finite() || !triangle.iter().all(|v| v.is_finite()) {
        return nothing(out);
    }
    let origin = pose_a.position;
    let Some((core, radius)) = round_core(a, pose_a, origin) else {
        return nothing(out);
    };
    let tri = triangle.map(|v| v - origin);
    let Some(tri_normal) = (tri[1] - tri[0]).cross(tri[2] - tri[0]).try_normalize() else {
        // Zero area: no face to touch; its edges belong to the neighbouring triangles.
        return nothing(out);
    };
    let size = radius + (tri[1] - tri[0]).length() + (tri[2] - tri[0]).length();
    let tolerance = DIRECTION_TOLERANCE * size;
    match core {
        Core::Point(p) => {
            let (q, bary) = gjk::closest_on_triangle(p, tri[0], tri[1], tri[2]);
            let d = q - p;
            let distance = d.length();
            let normal = if distance > tolerance {
                d / distance
            } else {
                // Centre on the triangle: push out to the side it is on (front if exactly on).
                side_normal(tri_normal, tri_normal.dot(p - tri[0]))
            };
            let separation = distance - radius;
            if separation >= margin {
                return nothing(out);
            }
            begin(out, normal);
            push(
                out,
                origin + midpoint(p, normal, radius, q),
                separation,
                triangle_feature(bary) << 2,
            );
            finish(out)
        }
        Core::Segment(p0, p1) => segment_triangle(
            p0, p1, radius, &tri, tri_normal, tolerance, origin, margin, out,
        ),
    }
}

/// The normal from a shape on the `side` (signed height) of a triangle towards the triangle.
#[inline]
fn side_normal(tri_normal: Vec3, side: f32) -> Vec3 {
    if side >= 0.0 { -tri_normal } else { tri_normal }
}

/// Feature code of a triangle point from its barycentric weights (exact zeros off the
/// feature): 0 face, 1-3 edge opposite vertex 0-2, 4-6 vertex 0-2.
fn triangle_feature(bary: Vec3) -> u32 {
    let w = bary.to_array();
    let zeros = w.iter().filter(|&&x| x == 0.0).count();
    match zeros {
        0 => 0,
        1 => 1 + w.iter().position(|&x| x == 0.0).unwrap_or(0) as u32,
        _ => 4 + w.iter().position(|&x| x != 0.0).unwrap_or(0) as u32,
    }
}

// ---------------------------------------------------------------------------------------
// Sphere and capsule pairs, closed form.

/// Two round cores relative to `origin` (world axes).
fn round_round(
    core_a: Core,
    ra: f32,
    core_b: Core,
    rb: f32,
    origin: Vec3,
    margin: f32,
    out: &mut ContactManifold,
) -> bool {
    // The closest core points, their segment parameters, and a fallback direction for when
    // the cores touch.
    let (pa, pb, sa, sb, fallback) = match (core_a, core_b) {
        (Core::Point(pa), Core::Point(pb)) => (pa, pb, 0.0, 0.0, Vec3::Y),
        (Core::Point(pa), Core::Segment(b0, b1)) => {
            let t = gjk::segment_parameter(pa, b0, b1);
            (pa, b0.lerp(b1, t), 0.0, t, perpendicular(b1 - b0))
        }
        (Core::Segment(a0, a1), Core::Point(pb)) => {
            let s = gjk::segment_parameter(pb, a0, a1);
            (a0.lerp(a1, s), pb, s, 0.0, perpendicular(a1 - a0))
        }
        (Core::Segment(a0, a1), Core::Segment(b0, b1)) => {
            let (s, t) = gjk::segment_segment(a0, a1, b0, b1);
            let centres = 0.5 * (b0 + b1 - a0 - a1);
            let crossed = (a1 - a0).cross(b1 - b0);
            // Crossing cores: push along the common perpendicular, towards B's centre.
            let fallback = match crossed.try_normalize() {
                Some(n) if n.dot(centres) < 0.0 => -n,
                Some(n) => n,
                None => perpendicular(a1 - a0),
            };
            (a0.lerp(a1, s), b0.lerp(b1, t), s, t, fallback)
        }
    };
    let d = pb - pa;
    let distance = d.length();
    let tolerance = DIRECTION_TOLERANCE * (ra + rb + distance);
    let normal = if distance > tolerance {
        d / distance
    } else {
        fallback
    };
    let separation = d.dot(normal) - ra - rb;
    if separation >= margin {
        return nothing(out);
    }
    begin(out, normal);
    if let (Core::Segment(a0, a1), Core::Segment(b0, b1)) = (core_a, core_b)
        && parallel_pair(a0, a1, b0, b1, normal, ra, rb, origin, margin, out)
    {
        return finish(out);
    }
    begin(out, normal);
    push(
        out,
        origin + midpoint(pa, normal, ra, pb - normal * rb),
        separation,
        parameter_feature(sa) | parameter_feature(sb) << 2,
    );
    finish(out)
}

/// Some unit vector perpendicular to `axis` (any unit vector when `axis` is zero).
fn perpendicular(axis: Vec3) -> Vec3 {
    orthonormal_basis(axis.try_normalize().unwrap_or(Vec3::Y)).0
}

/// Two capsule cores that are nearly parallel and overlap along their length: one point at
/// each end of the overlap. Returns false (writing nothing) when they are not such a pair.
#[allow(clippy::too_many_arguments)]
fn parallel_pair(
    a0: Vec3,
    a1: Vec3,
    b0: Vec3,
    b1: Vec3,
    normal: Vec3,
    ra: f32,
    rb: f32,
    origin: Vec3,
    margin: f32,
    out: &mut ContactManifold,
) -> bool {
    let (da, db) = (a1 - a0, b1 - b0);
    let (la2, lb2) = (da.length_squared(), db.length_squared());
    if la2 <= 0.0
        || lb2 <= 0.0
        || da.cross(db).length_squared() > PARALLEL_SIN * PARALLEL_SIN * la2 * lb2
    {
        return false;
    }
    // B's ends projected on A's parameter: the overlap interval.
    let u0 = (b0 - a0).dot(da) / la2;
    let u1 = (b1 - a0).dot(da) / la2;
    let lo = u0.min(u1).max(0.0);
    let hi = u0.max(u1).min(1.0);
    if hi - lo <= MIN_CLIP_FRACTION {
        return false;
    }
    for (k, s) in [(0u32, lo), (1, hi)] {
        let p = a0.lerp(a1, s);
        let q = b0.lerp(b1, gjk::segment_parameter(p, b0, b1));
        let separation = (q - p).dot(normal) - ra - rb;
        if separation < margin {
            push(
                out,
                origin + midpoint(p, normal, ra, q - normal * rb),
                separation,
                k | PARALLEL_PAIR << 2,
            );
        }
    }
    out.count > 0
}

// ---------------------------------------------------------------------------------------
// Against boxes and hulls.

/// A box (centred, half-extents) or a hull, in its local frame. Box faces are numbered like
/// [`ConvexHull::cuboid`]'s: +X, -X, +Y, -Y, +Z, -Z.
#[derive(Clone, Copy)]
enum Polytope<'a> {
    Cuboid(Vec3),
    Hull(&'a ConvexHull),
}

impl SupportMap for Polytope<'_> {
    #[inline]
    fn support(&self, dir: Vec3) -> Vec3 {
        match self {
            Polytope::Cuboid(h) => Vec3::new(
                h.x.copysign(dir.x),
                h.y.copysign(dir.y),
                h.z.copysign(dir.z),
            ),
            Polytope::Hull(hull) => hull.support(dir),
        }
    }
    #[inline]
    fn interior_point(&self) -> Vec3 {
        match self {
            Polytope::Cuboid(_) => Vec3::ZERO,
            Polytope::Hull(hull) => hull.centroid(),
        }
    }
}

impl Polytope<'_> {
    fn face_count(&self) -> usize {
        match self {
            Polytope::Cuboid(_) => 6,
            Polytope::Hull(hull) => hull.faces().len(),
        }
    }

    /// Outward unit normal and offset (`normal . x = offset` on the face) of face `i`.
    #[inline]
    fn face_plane(&self, i: usize) -> (Vec3, f32) {
        match self {
            Polytope::Cuboid(h) => {
                let axis = i / 2;
                let sign = if i & 1 == 0 { 1.0 } else { -1.0 };
                let mut n = Vec3::ZERO;
                n[axis] = sign;
                (n, h[axis])
            }
            Polytope::Hull(hull) => {
                let f = &hull.faces()[i];
                (f.normal, f.distance)
            }
        }
    }

    /// The face whose outward normal points most along `dir`.
    fn facing_face(&self, dir: Vec3) -> usize {
        match self {
            Polytope::Cuboid(_) => {
                let a = dir.abs();
                let axis = if a.x >= a.y && a.x >= a.z {
                    0
                } else if a.y >= a.z {
                    1
                } else {
                    2
                };
                2 * axis + usize::from(dir[axis] < 0.0)
            }
            Polytope::Hull(hull) => {
                let mut best = (0, f32::NEG_INFINITY);
                for (i, f) in hull.faces().iter().enumerate() {
                    let d = f.normal.dot(dir);
                    if d > best.1 {
                        best = (i, d);
                    }
                }
                best.0
            }
        }
    }

    /// The face of least penetration of the core (SAT over the face normals): the face
    /// maximising the lowest signed height of the core's points above it.
    fn shallowest_face(&self, p0: Vec3, p1: Vec3) -> usize {
        let mut best = (0, f32::NEG_INFINITY);
        for i in 0..self.face_count() {
            let (n, d) = self.face_plane(i);
            let h = n.dot(p0).min(n.dot(p1)) - d;
            if h > best.1 {
                best = (i, h);
            }
        }
        best.0
    }

    /// The parameter interval of segment `p0 p1` inside the prism over face `i` (between the
    /// face's side planes); `None` when empty.
    fn clip_to_face(&self, i: usize, p0: Vec3, p1: Vec3) -> Option<(f32, f32)> {
        let mut t = (0.0f32, 1.0f32);
        match self {
            Polytope::Cuboid(h) => {
                let axis = i / 2;
                for j in 0..3 {
                    if j == axis {
                        continue;
                    }
                    if !clip_half_space(&mut t, p0[j] - h[j], p1[j] - h[j])
                        || !clip_half_space(&mut t, -p0[j] - h[j], -p1[j] - h[j])
                    {
                        return None;
                    }
                }
            }
            Polytope::Hull(hull) => {
                let n = hull.faces()[i].normal;
                let loop_ = hull.face_vertices(i);
                let vertices = hull.vertices();
                for k in 0..loop_.len() {
                    let v0 = vertices[loop_[k] as usize];
                    let v1 = vertices[loop_[(k + 1) % loop_.len()] as usize];
                    // Counter-clockwise seen from outside: edge x normal points out of the face.
                    let side = (v1 - v0).cross(n);
                    if !clip_half_space(&mut t, side.dot(p0 - v0), side.dot(p1 - v0)) {
                        return None;
                    }
                }
            }
        }
        Some(t)
    }
}

/// Shrinks the parameter interval `t` of a segment to where the linear function with values
/// `f0`, `f1` at its ends is <= 0. Returns false when nothing is left.
#[inline]
fn clip_half_space(t: &mut (f32, f32), f0: f32, f1: f32) -> bool {
    if f0 > 0.0 && f1 > 0.0 {
        return false;
    }
    if f0 > 0.0 {
        t.0 = t.0.max(f0 / (f0 - f1));
    } else if f1 > 0.0 {
        t.1 = t.1.min(f0 / (f0 - f1));
    }
    t.0 <= t.1
}

/// Closest points of a point and a centred box (exact, cheaper than GJK).
fn point_cuboid(p: Vec3, half_extents: Vec3) -> GjkResult {
    let q = p.clamp(-half_extents, half_extents);
    let d = q - p;
    let distance = d.length();
    let overlapping = distance <= DIRECTION_TOLERANCE * half_extents.max_element();
    GjkResult {
        distance: if overlapping { 0.0 } else { distance },
        lower_bound: if overlapping { 0.0 } else { distance },
        point_a: p,
        point_b: q,
        normal: if overlapping {
            Vec3::ZERO
        } else {
            d / distance
        },
        overlapping,
        iterations: 0,
    }
}

/// Closest points of a segment and a centred box, for a segment within `reach` of it; `None`
/// when it is surely farther. GJK runs on the box clipped to the segment's bounds grown by
/// `reach` (in the box's frame an axis-aligned box again): the closest point of the box
/// within `reach` lies inside those bounds, so the answer is the same, while the clipped
/// box's corners stay near the segment. On the whole box a 100 m floor puts GJK's simplex
/// vertices 141 m out and f32 round-off stops it centimetres short of a capsule touching it.
/// An overlap is reported as by GJK on the whole box (the caller's push-out uses the box).
fn segment_cuboid(p0: Vec3, p1: Vec3, half_extents: Vec3, reach: f32) -> Option<GjkResult> {
    let lo = (p0.min(p1) - Vec3::splat(reach)).max(-half_extents);
    let hi = (p0.max(p1) + Vec3::splat(reach)).min(half_extents);
    if lo.cmpgt(hi).any() {
        return None;
    }
    let centre = 0.5 * (lo + hi);
    let clipped = Polytope::Cuboid(0.5 * (hi - lo));
    let mut r = gjk::gjk_closest(&Core::Segment(p0 - centre, p1 - centre), &clipped);
    r.point_a += centre;
    r.point_b += centre;
    Some(r)
}

/// A round shape against a box or hull at `pose_b`; works in B's local frame.
fn round_polytope(
    a: &Shape,
    pose_a: &Pose,
    poly: Polytope,
    pose_b: &Pose,
    margin: f32,
    out: &mut ContactManifold,
) -> bool {
    let Some((core, radius)) = round_core(a, pose_a, pose_b.position) else {
        return nothing(out);
    };
    let to_local = pose_b.rotation.inverse();
    let core = core.map(|p| to_local * p);
    let closest = match (core, poly) {
        (Core::Point(p), Polytope::Cuboid(h)) => point_cuboid(p, h),
        (Core::Segment(p0, p1), Polytope::Cuboid(h)) => {
            match segment_cuboid(p0, p1, h, radius + margin.max(0.0)) {
                Some(closest) => closest,
                None => return nothing(out),
            }
        }
        _ => gjk::gjk_closest(&core, &poly),
    };
    if !closest.overlapping {
        let separation = closest.distance - radius;
        if separation >= margin {
            return nothing(out);
        }
        let normal = closest.normal;
        let face = poly.facing_face(-normal);
        if let Core::Segment(p0, p1) = core {
            let (face_normal, _) = poly.face_plane(face);
            if -normal.dot(face_normal) >= FACE_COS
                && face_contact(
                    &poly,
                    face,
                    p0,
                    p1,
                    Some(gjk::segment_parameter(closest.point_a, p0, p1)),
                    radius,
                    pose_b,
                    margin,
                    out,
                )
            {
                return finish(out);
            }
        }
        begin(out, pose_b.rotation * normal);
        let mid = midpoint(closest.point_a, normal, radius, closest.point_b);
        push(
            out,
            pose_b.transform_point(mid),
            separation,
            core.feature_at(closest.point_a) | (face as u32) << 2,
        );
        return finish(out);
    }
    // The core penetrates (deeper than the radius): push out through the face of least
    // penetration. Only face normals are tried, not edge-core cross axes: at such depths the
    // face normal is a sound push-out direction, and it keeps this rare path cheap.
    let (p0, p1) = match core {
        Core::Point(p) => (p, p),
        Core::Segment(p0, p1) => (p0, p1),
    };
    let face = poly.shallowest_face(p0, p1);
    let (face_normal, offset) = poly.face_plane(face);
    if matches!(core, Core::Segment(..))
        && face_contact(&poly, face, p0, p1, None, radius, pose_b, margin, out)
    {
        return finish(out);
    }
    let deepest = if face_normal.dot(p0) <= face_normal.dot(p1) {
        p0
    } else {
        p1
    };
    let height = face_normal.dot(deepest) - offset;
    let separation = height - radius;
    if separation >= margin {
        return nothing(out);
    }
    let normal = -face_normal;
    begin(out, pose_b.rotation * normal);
    let mid = midpoint(deepest, normal, radius, deepest - face_normal * height);
    push(
        out,
        pose_b.transform_point(mid),
        separation,
        core.feature_at(deepest) | (face as u32) << 2,
    );
    finish(out)
}

/// Two points for a capsule core `p0 p1` (B's local frame) lying along face `face`: the ends
/// of the segment clipped to the face's side planes (stretched to hold the closest point's
/// parameter `closest`, when given), each with its height above the face.
/// Returns false, with `out` empty, when the segment is not parallel to the face, the clipped
/// part is too short, or no point is within the margin.
#[allow(clippy::too_many_arguments)]
fn face_contact(
    poly: &Polytope,
    face: usize,
    p0: Vec3,
    p1: Vec3,
    closest: Option<f32>,
    radius: f32,
    pose_b: &Pose,
    margin: f32,
    out: &mut ContactManifold,
) -> bool {
    let (face_normal, offset) = poly.face_plane(face);
    let axis = p1 - p0;
    if face_normal.dot(axis).abs() > PARALLEL_SIN * axis.length() {
        return false;
    }
    let Some((mut t0, mut t1)) = poly.clip_to_face(face, p0, p1) else {
        return false;
    };
    if let Some(t) = closest {
        (t0, t1) = (t0.min(t), t1.max(t));
    }
    if t1 - t0 <= MIN_CLIP_FRACTION {
        return false;
    }
    let normal = -face_normal;
    begin(out, pose_b.rotation * normal);
    for (k, t) in [(0u32, t0), (1, t1)] {
        let q = p0.lerp(p1, t);
        let height = face_normal.dot(q) - offset;
        let separation = height - radius;
        if separation < margin {
            let mid = midpoint(q, normal, radius, q - face_normal * height);
            push(
                out,
                pose_b.transform_point(mid),
                separation,
                k | (face as u32) << 2,
            );
        }
    }
    out.count > 0
}

// ---------------------------------------------------------------------------------------
// Capsule against a triangle.

/// True when `x` (on the triangle's plane) is inside the triangle, edges included.
fn inside_triangle(x: Vec3, tri: &[Vec3; 3], tri_normal: Vec3) -> bool {
    (0..3).all(|i| {
        let (v0, v1) = (tri[i], tri[(i + 1) % 3]);
        (v1 - v0).cross(x - v0).dot(tri_normal) >= 0.0
    })
}

/// A capsule core `p0 p1` against a triangle, all relative to `origin`.
#[allow(clippy::too_many_arguments)]
fn segment_triangle(
    p0: Vec3,
    p1: Vec3,
    radius: f32,
    tri: &[Vec3; 3],
    tri_normal: Vec3,
    tolerance: f32,
    origin: Vec3,
    margin: f32,
    out: &mut ContactManifold,
) -> bool {
    let h0 = tri_normal.dot(p0 - tri[0]);
    let h1 = tri_normal.dot(p1 - tri[0]);
    let crosses = ((h0 > 0.0 && h1 < 0.0) || (h0 < 0.0 && h1 > 0.0))
        && inside_triangle(p0.lerp(p1, h0 / (h0 - h1)), tri, tri_normal);
    if !crosses {
        // Disjoint cores: the closest pair involves an end of the segment or an edge of the
        // triangle, so the nearest of these five candidates is exact.
        let mut best = (f32::INFINITY, p0, p0, 0u32);
        for (p, end) in [(p0, 0u32), (p1, 1)] {
            let (q, bary) = gjk::closest_on_triangle(p, tri[0], tri[1], tri[2]);
            let d2 = (q - p).length_squared();
            if d2 < best.0 {
                best = (d2, p, q, end | triangle_feature(bary) << 2);
            }
        }
        for i in 0..3 {
            let (e0, e1) = (tri[i], tri[(i + 1) % 3]);
            let (s, t) = gjk::segment_segment(p0, p1, e0, e1);
            let (p, q) = (p0.lerp(p1, s), e0.lerp(e1, t));
            let d2 = (q - p).length_squared();
            if d2 < best.0 {
                let tri_feature = if t <= END_PARAMETER {
                    4 + i as u32
                } else if t >= 1.0 - END_PARAMETER {
                    4 + ((i + 1) % 3) as u32
                } else {
                    // The edge from vertex i to i+1 is opposite vertex i+2.
                    1 + ((i + 2) % 3) as u32
                };
                best = (d2, p, q, parameter_feature(s) | tri_feature << 2);
            }
        }
        let (d2, p, q, id) = best;
        let distance = d2.sqrt();
        if distance > tolerance {
            let separation = distance - radius;
            if separation >= margin {
                return nothing(out);
            }
            let normal = (q - p) / distance;
            let up = -side_normal(tri_normal, -normal.dot(tri_normal));
            if normal.dot(tri_normal).abs() >= FACE_COS
                && triangle_face_contact(
                    p0,
                    p1,
                    Some(gjk::segment_parameter(p, p0, p1)),
                    radius,
                    tri,
                    tri_normal,
                    up,
                    origin,
                    margin,
                    out,
                )
            {
                return finish(out);
            }
            begin(out, normal);
            push(out, origin + midpoint(p, normal, radius, q), separation, id);
            return finish(out);
        }
    }
    // The core touches or crosses the triangle: push out along the face normal, to the side
    // where most of the segment is.
    let up = -side_normal(tri_normal, h0 + h1);
    if triangle_face_contact(
        p0, p1, None, radius, tri, tri_normal, up, origin, margin, out,
    ) {
        return finish(out);
    }
    let (deepest, end) = if up.dot(p0) <= up.dot(p1) {
        (p0, 0)
    } else {
        (p1, 1)
    };
    let height = up.dot(deepest - tri[0]);
    let separation = height - radius;
    if separation >= margin {
        return nothing(out);
    }
    let normal = -up;
    begin(out, normal);
    push(
        out,
        origin + midpoint(deepest, normal, radius, deepest - up * height),
        separation,
        end,
    );
    finish(out)
}

/// Two points for a capsule core lying along a triangle: the segment clipped to the
/// triangle's side planes (stretched to hold the closest point's parameter `closest`, when
/// given), heights measured along `up` (the triangle normal facing the capsule). False, with
/// `out` empty, when the segment is not parallel or nothing is left.
#[allow(clippy::too_many_arguments)]
fn triangle_face_contact(
    p0: Vec3,
    p1: Vec3,
    closest: Option<f32>,
    radius: f32,
    tri: &[Vec3; 3],
    tri_normal: Vec3,
    up: Vec3,
    origin: Vec3,
    margin: f32,
    out: &mut ContactManifold,
) -> bool {
    let axis = p1 - p0;
    if tri_normal.dot(axis).abs() > PARALLEL_SIN * axis.length() {
        return false;
    }
    let mut t = (0.0f32, 1.0f32);
    for i in 0..3 {
        let (v0, v1) = (tri[i], tri[(i + 1) % 3]);
        // Counter-clockwise about tri_normal: edge x normal points out of the triangle.
        let side = (v1 - v0).cross(tri_normal);
        if !clip_half_space(&mut t, side.dot(p0 - v0), side.dot(p1 - v0)) {
            return false;
        }
    }
    if let Some(c) = closest {
        t = (t.0.min(c), t.1.max(c));
    }
    if t.1 - t.0 <= MIN_CLIP_FRACTION {
        return false;
    }
    let normal = -up;
    begin(out, normal);
    for (k, s) in [(0u32, t.0), (1, t.1)] {
        let q = p0.lerp(p1, s);
        let height = up.dot(q - tri[0]);
        let separation = height - radius;
        if separation < margin {
            push(
                out,
                origin + midpoint(q, normal, radius, q - up * height),
                separation,
                k,
            );
        }
    }
    out.count > 0
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;
    use std::sync::Arc;

    /// A capsule pose whose axis (local Y) points along `axis`.
    fn along(position: Vec3, axis: Vec3) -> Pose {
        Pose::new(position, Quat::from_rotation_arc(Vec3::Y, axis.normalize()))
    }

    fn shape_pair(
        a: &Shape,
        pa: &Pose,
        b: &Shape,
        pb: &Pose,
        margin: f32,
    ) -> Option<ContactManifold> {
        let mut m = ContactManifold::default();
        round_shape(a, pa, b, pb, margin, &mut m).then_some(m)
    }

    fn near(a: Vec3, b: Vec3, tol: f32) -> bool {
        (a - b).length() <= tol
    }

    /// A capsule near a 100 m floor box gets its true height: over many tilts and heights,
    /// from 2 cm deep to 1.5 cm above (inside the 2 cm margin), the deepest point's separation
    /// is the capsule's lowest point over the floor. GJK on the whole box stopped up to
    /// centimetres short (its simplex spans 141 m in f32); the box is clipped near the segment.
    #[test]
    fn capsule_on_a_wide_floor_box_gets_its_true_height() {
        let floor = Shape::cuboid(Vec3::new(100.0, 1.0, 100.0));
        let floor_pose = Pose::from_translation(Vec3::new(3.0, -1.0, -7.0));
        let (half, radius) = (0.15, 0.05);
        let capsule = Shape::capsule(half, radius);
        let mut worst = 0.0f32;
        let mut cases = 0;
        for i in 0..40 {
            let tilt = i as f32 * 0.04; // 0 to 1.56 rad from vertical
            let yaw = i as f32 * 0.7;
            let axis = Vec3::new(tilt.sin() * yaw.cos(), tilt.cos(), tilt.sin() * yaw.sin());
            for k in 0..36 {
                let height = -0.02 + 0.035 * k as f32 / 35.0;
                // The lowest point of the capsule is `half |axis.y| + radius` below its centre.
                let centre_y = height + half * axis.y.abs() + radius;
                let x = 0.37 * i as f32 - 5.0;
                let pose = along(Vec3::new(x, centre_y, 0.11 * k as f32), axis);
                let m = shape_pair(&capsule, &pose, &floor, &floor_pose, 0.02)
                    .unwrap_or_else(|| panic!("tilt {tilt} height {height}: no contact"));
                let deepest = m
                    .points()
                    .iter()
                    .map(|p| p.separation)
                    .fold(f32::INFINITY, f32::min);
                worst = worst.max((deepest - height).abs());
                cases += 1;
            }
        }
        // Rounding of positions of a few metres in f32: micrometres.
        assert!(
            worst < 1e-5,
            "separation off by {worst} m over {cases} poses"
        );
    }

    /// The bounding-sphere early-out is exact where it is tight: two capsules end to end along
    /// one line are as far apart as their bounding spheres, so a gap 0.1 mm inside the margin
    /// must still give a contact, and 0.1 mm beyond it none. Spheres likewise.
    #[test]
    fn bounding_sphere_skip_keeps_contacts_at_the_margin() {
        let margin = 0.02;
        let capsule = Shape::Capsule {
            half_height: 0.2,
            radius: 0.05,
        };
        let sphere = Shape::Sphere { radius: 0.1 };
        for (a, b, reach) in [
            (&capsule, &capsule, 0.5),
            (&capsule, &sphere, 0.35),
            (&sphere, &sphere, 0.2),
        ] {
            for (gap, hit) in [(margin - 1e-4, true), (margin + 1e-4, false)] {
                let pa = along(Vec3::new(10.0, 1.0, -3.0), Vec3::X);
                let pb = along(Vec3::new(10.0 + reach + gap, 1.0, -3.0), Vec3::X);
                let m = shape_pair(a, &pa, b, &pb, margin);
                assert_eq!(m.is_some(), hit, "gap {gap}: {m:?}");
                if let Some(m) = m {
                    assert!((m.points[0].separation - gap).abs() < 1e-5);
                }
            }
        }
    }

    /// The manifold's points sorted by id, for order-free comparisons.
    fn sorted(m: &ContactManifold) -> Vec<ContactPoint> {
        let mut p = m.points().to_vec();
        p.sort_by_key(|c| c.id);
        p
    }

    fn ids(m: &ContactManifold) -> Vec<u32> {
        sorted(m).iter().map(|p| p.id).collect()
    }

    #[test]
    fn sphere_on_sphere() {
        let a = Shape::sphere(0.5);
        let b = Shape::sphere(0.3);
        let pa = Pose::from_translation(Vec3::new(100.0, 2.0, -50.0));
        let pb = Pose::from_translation(pa.position + Vec3::new(0.0, 0.7, 0.0));
        let m = shape_pair(&a, &pa, &b, &pb, 0.0).unwrap();
        assert_eq!(m.count, 1);
        // Centres 0.7 apart, radii 0.8: overlap 0.1; surfaces at +0.5 and +0.4.
        assert!((m.points[0].separation + 0.1).abs() < 1e-5);
        assert!(near(m.normal, Vec3::Y, 1e-6));
        assert!(near(
            m.points[0].point,
            pa.position + Vec3::new(0.0, 0.45, 0.0),
            1e-5
        ));
        // Within the margin: a positive separation equal to the gap.
        let pb = Pose::from_translation(pa.position + Vec3::new(0.0, 0.83, 0.0));
        let m = shape_pair(&a, &pa, &b, &pb, 0.05).unwrap();
        assert!((m.points[0].separation - 0.03).abs() < 1e-5);
        // Beyond it: nothing.
        assert!(shape_pair(&a, &pa, &b, &pb, 0.02).is_none());
        // Concentric: a unit normal and the full overlap.
        let m = shape_pair(&a, &pa, &b, &pa, 0.0).unwrap();
        assert!((m.normal.length() - 1.0).abs() < 1e-6);
        assert!((m.points[0].separation + 0.8).abs() < 1e-6);
    }

    #[test]
    fn sphere_on_capsule() {
        let capsule = Shape::capsule(0.5, 0.25);
        let sphere = Shape::sphere(0.2);
        let pc = Pose::IDENTITY;
        // Beside the cylinder part: 0.4 from the axis, radii 0.45.
        let ps = Pose::from_translation(Vec3::new(0.4, 0.2, 0.0));
        let m = shape_pair(&sphere, &ps, &capsule, &pc, 0.0).unwrap();
        assert!((m.points[0].separation + 0.05).abs() < 1e-6);
        assert!(near(m.normal, -Vec3::X, 1e-6));
        assert!(near(m.points[0].point, Vec3::new(0.225, 0.2, 0.0), 1e-6));
        // Above the top cap: 0.4 from the segment's upper end, B feature "second end".
        let ps = Pose::from_translation(Vec3::new(0.0, 0.9, 0.0));
        let m = shape_pair(&sphere, &ps, &capsule, &pc, 0.0).unwrap();
        assert!((m.points[0].separation + 0.05).abs() < 1e-6);
        assert!(near(m.normal, -Vec3::Y, 1e-6));
        assert_eq!(m.points[0].id, 1 << 2);
        // The other way round: the normal flips.
        let m = shape_pair(&capsule, &pc, &sphere, &ps, 0.0).unwrap();
        assert!(near(m.normal, Vec3::Y, 1e-6));
        assert_eq!(m.points[0].id, 1);
    }

    #[test]
    fn crossed_capsules() {
        let c = Shape::capsule(0.5, 0.25);
        let pa = along(Vec3::ZERO, Vec3::X);
        let pb = along(Vec3::new(0.1, 0.45, -0.2), Vec3::Z);
        let m = shape_pair(&c, &pa, &c, &pb, 0.0).unwrap();
        assert_eq!(m.count, 1);
        assert!((m.points[0].separation + 0.05).abs() < 1e-5);
        assert!(near(m.normal, Vec3::Y, 1e-5));
        assert!(near(m.points[0].point, Vec3::new(0.1, 0.225, 0.0), 1e-5));
        // Both closest points inside their segments.
        assert_eq!(m.points[0].id, 2 | 2 << 2);
        // Crossing cores (deeper than the radii): pushed along the common perpendicular.
        let pb = along(Vec3::new(0.1, 0.0, -0.2), Vec3::Z);
        let m = shape_pair(&c, &pa, &c, &pb, 0.0).unwrap();
        assert!(near(m.normal.abs(), Vec3::Y, 1e-5));
        assert!((m.points[0].separation + 0.5).abs() < 1e-5);
    }

    #[test]
    fn parallel_stacked_capsules() {
        let c = Shape::capsule(0.5, 0.25);
        let pa = along(Vec3::ZERO, Vec3::X);
        // B along X too, shifted by 0.3: the overlap runs over x in [-0.2, 0.5].
        let pb = along(Vec3::new(0.3, 0.45, 0.0), Vec3::X);
        let m = shape_pair(&c, &pa, &c, &pb, 0.0).unwrap();
        assert_eq!(m.count, 2);
        assert!(near(m.normal, Vec3::Y, 1e-5));
        let mut xs: Vec<f32> = m.points().iter().map(|p| p.point.x).collect();
        xs.sort_by(f32::total_cmp);
        assert!(
            (xs[0] + 0.2).abs() < 1e-5 && (xs[1] - 0.5).abs() < 1e-5,
            "{xs:?}"
        );
        for p in m.points() {
            assert!((p.separation + 0.05).abs() < 1e-5);
            assert!((p.point.y - 0.225).abs() < 1e-5);
        }
        assert_ne!(m.points[0].id, m.points[1].id);
        // B tilted by 0.02 rad about Z: still two points, each at its own depth. With B's axis
        // u = (cos a, sin a, 0) through (0.3, 0.45), the vertical gap at A's point x is
        // 0.45 + (x - 0.3) tan a; along the (tilted) normal the gap shrinks by cos a.
        let angle = 0.02f32;
        let u = Vec3::new(angle.cos(), angle.sin(), 0.0);
        let pb_tilted = along(Vec3::new(0.3, 0.45, 0.0), u);
        let m2 = shape_pair(&c, &pa, &c, &pb_tilted, 0.1).unwrap();
        assert_eq!(m2.count, 2);
        assert_eq!(ids(&m), ids(&m2));
        for p in m2.points() {
            let x = p.point.x;
            let gap = (0.45 + (x - 0.3) * angle.tan()) * angle.cos();
            assert!((p.separation - (gap - 0.5)).abs() < 2e-3, "{p:?} {gap}");
        }
        // Tiny pose changes keep the ids.
        let nudged = Pose::new(
            pb.position + Vec3::new(1e-4, -1e-4, 1e-4),
            Quat::from_rotation_y(1e-4) * pb.rotation,
        );
        let m3 = shape_pair(&c, &pa, &c, &nudged, 0.0).unwrap();
        assert_eq!(ids(&m), ids(&m3));
    }

    /// A box floor rotated and moved away from the origin, for frame bugs.
    fn floor() -> (Shape, Pose) {
        (
            Shape::cuboid(Vec3::new(2.0, 0.5, 2.0)),
            Pose::new(Vec3::new(5.0, 1.0, -3.0), Quat::from_rotation_y(0.3)),
        )
    }

    #[test]
    fn capsule_lying_on_box_face() {
        let (floor, pf) = floor();
        let capsule = Shape::capsule(0.5, 0.2);
        let up = pf.transform_vector(Vec3::Y);
        let local_x = pf.transform_vector(Vec3::X);
        // Sunk 0.01 into the top face (y = 0.5), along the box's X.
        let centre = pf.transform_point(Vec3::new(0.3, 0.69, 0.4));
        let pc = along(centre, local_x);
        let m = shape_pair(&capsule, &pc, &floor, &pf, 0.0).unwrap();
        assert_eq!(m.count, 2);
        assert!(near(m.normal, -up, 1e-6));
        for p in m.points() {
            assert!((p.separation + 0.01).abs() < 1e-5, "{p:?}");
            // Midway between the capsule bottom (0.49) and the face (0.5).
            let local = pf.inverse_transform_point(p.point);
            assert!((local.y - 0.495).abs() < 1e-5);
            assert!(((local.x - 0.3).abs() - 0.5).abs() < 1e-5);
        }
        assert_ne!(m.points[0].id, m.points[1].id);
        // The same floor as a hull gives the same manifold.
        let hull = Shape::ConvexHull(Arc::new(ConvexHull::cuboid(Vec3::new(2.0, 0.5, 2.0))));
        let mh = shape_pair(&capsule, &pc, &hull, &pf, 0.0).unwrap();
        assert_eq!(mh.count, 2);
        assert!(near(mh.normal, m.normal, 1e-6));
        for (p, q) in sorted(&m).iter().zip(sorted(&mh).iter()) {
            assert!(near(p.point, q.point, 1e-5) && (p.separation - q.separation).abs() < 1e-5);
            assert_eq!(p.id, q.id);
        }
        // Tiny pose changes keep the ids.
        let nudged = Pose::new(
            pc.position + Vec3::new(1e-4, 2e-4, -1e-4),
            Quat::from_rotation_z(1e-4) * pc.rotation,
        );
        let m2 = shape_pair(&capsule, &nudged, &floor, &pf, 0.0).unwrap();
        assert_eq!(ids(&m), ids(&m2));
    }

    #[test]
    fn tilted_and_overhanging_capsule_on_box() {
        let (floor, pf) = floor();
        let capsule = Shape::capsule(0.5, 0.2);
        // Tilted by a about local Z: the ends sit 0.5 sin a below and above the centre.
        let a = 0.02f32;
        let axis = pf.transform_vector(Vec3::new(a.cos(), a.sin(), 0.0));
        let pc = along(pf.transform_point(Vec3::new(0.0, 0.69, 0.0)), axis);
        let m = shape_pair(&capsule, &pc, &floor, &pf, 0.05).unwrap();
        assert_eq!(m.count, 2);
        let mut seps: Vec<f32> = m.points().iter().map(|p| p.separation).collect();
        seps.sort_by(f32::total_cmp);
        let drop = 0.5 * a.sin();
        assert!((seps[0] - (-0.01 - drop)).abs() < 1e-5, "{seps:?}");
        assert!((seps[1] - (-0.01 + drop)).abs() < 1e-5, "{seps:?}");
        // With a smaller margin the raised end (separation ~0) drops out.
        let m = shape_pair(&capsule, &pc, &floor, &pf, -0.005).unwrap();
        assert_eq!(m.count, 1);
        assert!((m.points[0].separation - (-0.01 - drop)).abs() < 1e-5);
        // Hanging over the +X edge (x = 2): clipped there.
        let pc = along(
            pf.transform_point(Vec3::new(1.8, 0.69, 0.0)),
            pf.transform_vector(Vec3::X),
        );
        let m = shape_pair(&capsule, &pc, &floor, &pf, 0.0).unwrap();
        assert_eq!(m.count, 2);
        let mut xs: Vec<f32> = m
            .points()
            .iter()
            .map(|p| pf.inverse_transform_point(p.point).x)
            .collect();
        xs.sort_by(f32::total_cmp);
        assert!(
            (xs[0] - 1.3).abs() < 1e-5 && (xs[1] - 2.0).abs() < 1e-5,
            "{xs:?}"
        );
        // Above the face within the margin: positive separations equal to the gap.
        let pc = along(
            pf.transform_point(Vec3::new(0.0, 0.73, 0.0)),
            pf.transform_vector(Vec3::Z),
        );
        let m = shape_pair(&capsule, &pc, &floor, &pf, 0.05).unwrap();
        assert_eq!(m.count, 2);
        assert!(
            m.points()
                .iter()
                .all(|p| (p.separation - 0.03).abs() < 1e-5)
        );
        assert!(shape_pair(&capsule, &pc, &floor, &pf, 0.02).is_none());
    }

    #[test]
    fn capsule_standing_on_box() {
        let (floor, pf) = floor();
        let capsule = Shape::capsule(0.5, 0.2);
        let up = pf.transform_vector(Vec3::Y);
        // Lower end of the core at 0.69: 0.01 into the top face.
        let pc = along(pf.transform_point(Vec3::new(-0.4, 1.19, 0.7)), up);
        let m = shape_pair(&capsule, &pc, &floor, &pf, 0.0).unwrap();
        assert_eq!(m.count, 1);
        assert!((m.points[0].separation + 0.01).abs() < 1e-5);
        assert!(near(m.normal, -up, 1e-5));
        let local = pf.inverse_transform_point(m.points[0].point);
        assert!(near(local, Vec3::new(-0.4, 0.495, 0.7), 1e-5), "{local:?}");
        // First end, top face (+Y is face 2).
        assert_eq!(m.points[0].id, 2 << 2);
        let nudged = Pose::new(
            pc.position + Vec3::splat(1e-4),
            Quat::from_rotation_x(1e-4) * pc.rotation,
        );
        let m2 = shape_pair(&capsule, &nudged, &floor, &pf, 0.0).unwrap();
        assert_eq!(ids(&m), ids(&m2));
    }

    #[test]
    fn capsule_and_sphere_on_box_edge_and_corner() {
        let (floor, pf) = floor();
        let capsule = Shape::capsule(0.5, 0.15);
        // Along Z beside the edge x = 2, y = 0.5, offset (0.05, 0.1) from it.
        let pc = along(
            pf.transform_point(Vec3::new(2.05, 0.6, 0.0)),
            pf.transform_vector(Vec3::Z),
        );
        let m = shape_pair(&capsule, &pc, &floor, &pf, 0.0).unwrap();
        assert_eq!(m.count, 1);
        let d = (0.05f32 * 0.05 + 0.1 * 0.1).sqrt();
        assert!((m.points[0].separation - (d - 0.15)).abs() < 1e-5);
        let expect = pf.transform_vector(-Vec3::new(0.05, 0.1, 0.0) / d);
        assert!(near(m.normal, expect, 1e-5));
        // A sphere off the (+2, +0.5, +2) corner by 0.1 along each axis.
        let sphere = Shape::sphere(0.2);
        let ps = Pose::from_translation(pf.transform_point(Vec3::new(2.1, 0.6, 2.1)));
        let m = shape_pair(&sphere, &ps, &floor, &pf, 0.0).unwrap();
        let d = 0.03f32.sqrt();
        assert!((m.points[0].separation - (d - 0.2)).abs() < 1e-5);
        assert!(near(
            m.normal,
            pf.transform_vector(-Vec3::ONE / 3.0f32.sqrt()),
            1e-5
        ));
        // A capsule end on that corner, tilted: one point, same geometry.
        let axis = pf.transform_vector(Vec3::new(1.0, 1.0, 1.0).normalize());
        let pc = along(
            pf.transform_point(Vec3::new(2.1, 0.6, 2.1)) + axis * 0.5,
            axis,
        );
        // The gap is sqrt(0.03) - 0.15 > 0: a speculative point.
        let m = shape_pair(&capsule, &pc, &floor, &pf, 0.05).unwrap();
        assert_eq!(m.count, 1);
        assert!((m.points[0].separation - (d - 0.15)).abs() < 1e-5);
        assert_eq!(m.points[0].id & 3, 0);
    }

    #[test]
    fn deep_penetration_uses_nearest_face() {
        let (floor, pf) = floor();
        let hull = Shape::ConvexHull(Arc::new(ConvexHull::cuboid(Vec3::new(2.0, 0.5, 2.0))));
        let sphere = Shape::sphere(0.1);
        // Centre 0.2 below the top face, farther from every other face.
        let ps = Pose::from_translation(pf.transform_point(Vec3::new(0.3, 0.3, -0.2)));
        for b in [&floor, &hull] {
            let m = shape_pair(&sphere, &ps, b, &pf, 0.0).unwrap();
            assert_eq!(m.count, 1);
            assert!(near(m.normal, -pf.transform_vector(Vec3::Y), 1e-5));
            assert!((m.points[0].separation + 0.3).abs() < 1e-5);
        }
        // A capsule lying inside: two points through the top face.
        let capsule = Shape::capsule(0.5, 0.1);
        let pc = along(
            pf.transform_point(Vec3::new(0.0, 0.3, 0.0)),
            pf.transform_vector(Vec3::X),
        );
        for b in [&floor, &hull] {
            let m = shape_pair(&capsule, &pc, b, &pf, 0.0).unwrap();
            assert_eq!(m.count, 2);
            assert!(near(m.normal, -pf.transform_vector(Vec3::Y), 1e-5));
            assert!(m.points().iter().all(|p| (p.separation + 0.3).abs() < 1e-5));
        }
    }

    #[test]
    fn capsule_on_slanted_hull_face() {
        // A tetrahedron; its slanted face x + y + z = 1 faces (1,1,1)/sqrt 3.
        let verts = vec![Vec3::ZERO, Vec3::X, Vec3::Z, Vec3::Y];
        let loops: [&[u32]; 4] = [&[0, 1, 2], &[0, 3, 1], &[0, 2, 3], &[1, 3, 2]];
        let tet = Shape::ConvexHull(Arc::new(
            ConvexHull::from_face_loops(verts, &loops).unwrap(),
        ));
        let n = Vec3::ONE / 3.0f32.sqrt();
        let capsule = Shape::capsule(0.1, 0.05);
        let centre = Vec3::splat(1.0 / 3.0) + n * 0.04;
        let axis = Vec3::new(1.0, -1.0, 0.0).normalize();
        let m = shape_pair(&capsule, &along(centre, axis), &tet, &Pose::IDENTITY, 0.0).unwrap();
        assert_eq!(m.count, 2);
        assert!(near(m.normal, -n, 1e-5));
        assert!(
            m.points()
                .iter()
                .all(|p| (p.separation + 0.01).abs() < 1e-5)
        );
    }

    #[test]
    fn plane_contacts() {
        let n = Vec3::new(0.0, 1.0, 0.2).normalize();
        let offset = 0.7;
        let on_plane = n * offset;
        let (t, _) = orthonormal_basis(n);
        let mut m = ContactManifold::default();
        // Sphere 0.02 into the plane.
        let sphere = Shape::sphere(0.3);
        let ps = Pose::from_translation(on_plane + n * 0.28 + t * 4.0);
        assert!(round_plane(&sphere, &ps, n, offset, 0.0, &mut m));
        assert_eq!(m.count, 1);
        assert!(near(m.normal, -n, 1e-6));
        assert!((m.points[0].separation + 0.02).abs() < 1e-5);
        assert!(near(
            m.points[0].point,
            on_plane + n * -0.01 + t * 4.0,
            1e-5
        ));
        // Lying capsule: both ends, ids 0 and 1.
        let capsule = Shape::capsule(0.5, 0.2);
        let pc = along(on_plane + n * 0.19, t);
        assert!(round_plane(&capsule, &pc, n, offset, 0.0, &mut m));
        assert_eq!(ids(&m), vec![0, 1]);
        assert!(
            m.points()
                .iter()
                .all(|p| (p.separation + 0.01).abs() < 1e-5)
        );
        // Standing: only the lower end.
        let pc = along(on_plane + n * 0.69, n);
        assert!(round_plane(&capsule, &pc, n, offset, 0.0, &mut m));
        assert_eq!(m.count, 1);
        assert_eq!(m.points[0].id, 0);
        assert!((m.points[0].separation + 0.01).abs() < 1e-5);
        // Above within the margin, then beyond it.
        let pc = along(on_plane + n * 0.25, t);
        assert!(round_plane(&capsule, &pc, n, offset, 0.1, &mut m));
        assert!(
            m.points()
                .iter()
                .all(|p| (p.separation - 0.05).abs() < 1e-5)
        );
        assert!(!round_plane(&capsule, &pc, n, offset, 0.04, &mut m));
        assert_eq!(m.count, 0);
    }

    fn tri_pair(a: &Shape, pa: &Pose, tri: [Vec3; 3], margin: f32) -> Option<ContactManifold> {
        let mut m = ContactManifold::default();
        round_triangle(a, pa, tri, margin, &mut m).then_some(m)
    }

    #[test]
    fn sphere_on_triangle_regions() {
        let o = Vec3::new(10.0, -2.0, 3.0);
        let tri = [o, o + Vec3::X, o + Vec3::Z * -1.0];
        // Normal of this triangle: X x -Z = +Y.
        let sphere = Shape::sphere(0.2);
        // Interior, from above and from below (two-sided).
        let m = tri_pair(
            &sphere,
            &Pose::from_translation(o + Vec3::new(0.25, 0.15, -0.25)),
            tri,
            0.0,
        )
        .unwrap();
        assert!(near(m.normal, -Vec3::Y, 1e-6));
        assert!((m.points[0].separation + 0.05).abs() < 1e-5);
        assert_eq!(m.points[0].id >> 2, 0);
        let m = tri_pair(
            &sphere,
            &Pose::from_translation(o + Vec3::new(0.25, -0.15, -0.25)),
            tri,
            0.0,
        )
        .unwrap();
        assert!(near(m.normal, Vec3::Y, 1e-6));
        // Edge region: beyond the edge from vertex 0 to vertex 1 (z = 0), 0.1 out and 0.1 up.
        let m = tri_pair(
            &sphere,
            &Pose::from_translation(o + Vec3::new(0.5, 0.1, 0.1)),
            tri,
            0.0,
        )
        .unwrap();
        let d = 0.02f32.sqrt();
        assert!((m.points[0].separation - (d - 0.2)).abs() < 1e-5);
        assert!(near(m.normal, Vec3::new(0.0, -0.1, -0.1) / d, 1e-5));
        assert_eq!(m.points[0].id >> 2, 3);
        // Vertex region of vertex 1.
        let m = tri_pair(
            &sphere,
            &Pose::from_translation(o + Vec3::new(1.1, 0.0, 0.1)),
            tri,
            0.0,
        )
        .unwrap();
        assert!((m.points[0].separation - (d - 0.2)).abs() < 1e-5);
        assert_eq!(m.points[0].id >> 2, 5);
        // Beyond the margin.
        assert!(
            tri_pair(
                &sphere,
                &Pose::from_translation(o + Vec3::new(0.25, 0.3, -0.25)),
                tri,
                0.05
            )
            .is_none()
        );
    }

    #[test]
    fn capsule_on_triangle() {
        let tri = [
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, -2.0),
        ];
        let capsule = Shape::capsule(0.25, 0.1);
        // Lying flat over the interior, 0.01 deep: two points, both ends.
        let pc = along(Vec3::new(0.5, 0.09, -0.4), Vec3::X);
        let m = tri_pair(&capsule, &pc, tri, 0.0).unwrap();
        assert_eq!(m.count, 2);
        assert!(near(m.normal, -Vec3::Y, 1e-6));
        assert!(
            m.points()
                .iter()
                .all(|p| (p.separation + 0.01).abs() < 1e-5)
        );
        assert_eq!(ids(&m), vec![0, 1]);
        // Lying across the hypotenuse x - z = 2 (at z = -0.4 it is at x = 1.6): clipped there.
        let pc = along(Vec3::new(1.5, 0.09, -0.4), Vec3::X);
        let m = tri_pair(&capsule, &pc, tri, 0.0).unwrap();
        assert_eq!(m.count, 2);
        let mut xs: Vec<f32> = m.points().iter().map(|p| p.point.x).collect();
        xs.sort_by(f32::total_cmp);
        assert!(
            (xs[0] - 1.25).abs() < 1e-5 && (xs[1] - 1.6).abs() < 1e-5,
            "{xs:?}"
        );
        // Standing on it from below (two-sided): one point, normal up towards the triangle.
        let pc = along(Vec3::new(0.5, -0.34, -0.4), Vec3::Y);
        let m = tri_pair(&capsule, &pc, tri, 0.0).unwrap();
        assert_eq!(m.count, 1);
        assert!(near(m.normal, Vec3::Y, 1e-6));
        assert!((m.points[0].separation + 0.01).abs() < 1e-5);
        assert_eq!(m.points[0].id, 1);
        // Beside the edge z = 0, parallel to it: 0.05 out and 0.05 up from it.
        let pc = along(Vec3::new(1.0, 0.05, 0.05), Vec3::X);
        let m = tri_pair(&capsule, &pc, tri, 0.0).unwrap();
        let d = 0.005f32.sqrt();
        assert!((m.points[0].separation - (d - 0.1)).abs() < 1e-5);
        // Piercing it: pushed up (most of the core is above), by the lower end's depth.
        let pc = along(Vec3::new(0.5, 0.2, -0.4), Vec3::Y);
        let m = tri_pair(&capsule, &pc, tri, 0.0).unwrap();
        assert!(near(m.normal, -Vec3::Y, 1e-6));
        assert!((m.points[0].separation - (-0.05 - 0.1)).abs() < 1e-5);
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
        fn rotation(&mut self) -> Quat {
            Quat::from_euler(
                glam::EulerRot::XYZ,
                self.next() * 3.0,
                self.next() * 3.0,
                self.next() * 3.0,
            )
        }
    }

    #[test]
    fn random_round_shapes_against_boxes() {
        // Reference: distance from the box along the core, minimised by golden section (it is
        // convex in the segment parameter).
        let mut rng = Lcg(11);
        let mut checked = 0;
        for _ in 0..400 {
            let half = rng.vec().abs() * 0.8 + Vec3::splat(0.2);
            let b = Shape::cuboid(half);
            let b_hull = Shape::ConvexHull(Arc::new(ConvexHull::cuboid(half)));
            let pb = Pose::new(rng.vec() * 3.0, rng.rotation());
            let radius = 0.05 + 0.3 * rng.next().abs();
            let hh = 0.6 * rng.next().abs();
            let pa = Pose::new(pb.position + rng.vec() * 2.0, rng.rotation());
            let a = Shape::capsule(hh, radius);
            let sphere = Shape::sphere(radius);
            let axis = pa.transform_vector(Vec3::Y) * hh;
            let (la, lb) = (
                pb.inverse_transform_point(pa.position - axis),
                pb.inverse_transform_point(pa.position + axis),
            );
            let dist = |t: f32| {
                let p = la.lerp(lb, t);
                (p - p.clamp(-half, half)).length()
            };
            let (mut lo, mut hi) = (0.0f32, 1.0f32);
            for _ in 0..80 {
                let (m1, m2) = (hi - 0.618_034 * (hi - lo), lo + 0.618_034 * (hi - lo));
                if dist(m1) <= dist(m2) {
                    hi = m2;
                } else {
                    lo = m1;
                }
            }
            let reference = dist(0.5 * (lo + hi)).min(dist(0.0)).min(dist(1.0));
            let margin = 0.5;
            if reference > 1e-3 {
                checked += 1;
                let m = shape_pair(&a, &pa, &b, &pb, margin).unwrap_or_default();
                let expect = reference - radius;
                if expect < margin - 1e-4 {
                    assert!(m.count >= 1, "{m:?} expect {expect}");
                    let min = m
                        .points()
                        .iter()
                        .map(|p| p.separation)
                        .fold(f32::INFINITY, f32::min);
                    // Exact for a closest point and for points clipped over a face; a point
                    // stretched past a face edge understates by at most the FACE_COS bound.
                    let slack = (expect + radius) * (1.0 - FACE_COS);
                    assert!(min > expect - slack - 1e-5, "{m:?} expect {expect}");
                    assert!(min < expect + 1e-5, "{m:?} expect {expect}");
                    assert!((m.normal.length() - 1.0).abs() < 1e-5);
                    // The hull path agrees with the box path.
                    let mh = shape_pair(&a, &pa, &b_hull, &pb, margin).unwrap();
                    assert_eq!(mh.count, m.count);
                    // Round-off in the witness points (~1e-7 of the few-metre coordinates)
                    // turns into a normal error inversely proportional to the core distance.
                    let tol = 1e-5 + 1e-6 / reference;
                    assert!(near(mh.normal, m.normal, tol), "{m:?} {mh:?}");
                } else if expect > margin + 1e-4 {
                    assert_eq!(m.count, 0);
                }
            }
            // Spheres, overlapping ones included: the exact box path and the GJK + SAT hull
            // path agree (the fallback picks the nearest face).
            let ps = Pose::from_translation(pb.transform_point(rng.vec() * (half + 0.3)));
            let ms = shape_pair(&sphere, &ps, &b, &pb, margin);
            let mh = shape_pair(&sphere, &ps, &b_hull, &pb, margin);
            assert_eq!(ms.is_some(), mh.is_some());
            if let (Some(ms), Some(mh)) = (ms, mh) {
                assert!((ms.points[0].separation - mh.points[0].separation).abs() < 1e-5);
                let core_distance = (ms.points[0].separation + radius).abs();
                let tol = 1e-5 + 1e-6 / core_distance;
                assert!(near(ms.normal, mh.normal, tol), "{ms:?} {mh:?}");
            }
        }
        assert!(checked > 100);
    }

    /// Golden-section minimum of a function convex on [0, 1] (ends included).
    fn convex_min(f: impl Fn(f32) -> f32) -> f32 {
        let (mut lo, mut hi) = (0.0f32, 1.0f32);
        for _ in 0..80 {
            let (m1, m2) = (hi - 0.618_034 * (hi - lo), lo + 0.618_034 * (hi - lo));
            if f(m1) <= f(m2) {
                hi = m2;
            } else {
                lo = m1;
            }
        }
        f(0.5 * (lo + hi)).min(f(0.0)).min(f(1.0))
    }

    #[test]
    fn random_capsule_pairs_and_triangles() {
        // References: the distance from a convex set along a segment is convex in the segment
        // parameter; the point-to-segment and point-to-triangle distances are exact.
        let mut rng = Lcg(5);
        let (mut pairs, mut tris) = (0, 0);
        for _ in 0..400 {
            let (ra, rb) = (0.05 + 0.2 * rng.next().abs(), 0.05 + 0.2 * rng.next().abs());
            let (ha, hb) = (0.5 * rng.next().abs(), 0.5 * rng.next().abs());
            let pa = Pose::new(rng.vec(), rng.rotation());
            let pb = Pose::new(rng.vec(), rng.rotation());
            let (a, b) = (Shape::capsule(ha, ra), Shape::capsule(hb, rb));
            let ends = |p: &Pose, h: f32| {
                let d = p.transform_vector(Vec3::Y) * h;
                (p.position - d, p.position + d)
            };
            let ((a0, a1), (b0, b1)) = (ends(&pa, ha), ends(&pb, hb));
            let reference = convex_min(|s| {
                let p = a0.lerp(a1, s);
                (p - b0.lerp(b1, gjk::segment_parameter(p, b0, b1))).length()
            });
            let expect = reference - ra - rb;
            if reference > 1e-3 && expect < 0.4 {
                pairs += 1;
                let m = shape_pair(&a, &pa, &b, &pb, 0.5).unwrap();
                let min = m
                    .points()
                    .iter()
                    .map(|p| p.separation)
                    .fold(f32::INFINITY, f32::min);
                // Separations along the closest-point normal never undercut the distance
                // (it is a separating direction), and one point is the closest pair.
                assert!((min - expect).abs() < 1e-5, "{m:?} expect {expect}");
                assert!(m.points().iter().all(|p| p.separation > expect - 1e-5));
            }
            // The capsule against a random triangle.
            let tri = [rng.vec(), rng.vec(), rng.vec()];
            let reference = convex_min(|s| {
                let p = a0.lerp(a1, s);
                (gjk::closest_on_triangle(p, tri[0], tri[1], tri[2]).0 - p).length()
            });
            let expect = reference - ra;
            if reference > 1e-3 && expect < 0.4 {
                tris += 1;
                let mut m = ContactManifold::default();
                assert!(round_triangle(&a, &pa, tri, 0.5, &mut m));
                let min = m
                    .points()
                    .iter()
                    .map(|p| p.separation)
                    .fold(f32::INFINITY, f32::min);
                let slack = reference * (1.0 - FACE_COS);
                assert!(min > expect - slack - 1e-5, "{m:?} expect {expect}");
                assert!(min < expect + 1e-5, "{m:?} expect {expect}");
            }
        }
        assert!(pairs > 50 && tris > 50, "{pairs} {tris}");
    }

    #[test]
    fn bad_input_gives_nothing() {
        let (floor, pf) = floor();
        let capsule = Shape::capsule(0.5, 0.2);
        let bad = Pose::from_translation(Vec3::new(f32::NAN, 0.0, 0.0));
        let mut m = ContactManifold::default();
        assert!(!round_shape(&capsule, &bad, &floor, &pf, 0.1, &mut m));
        assert!(!round_shape(&capsule, &pf, &capsule, &bad, 0.1, &mut m));
        assert!(!round_shape(&capsule, &pf, &floor, &pf, f32::NAN, &mut m));
        assert!(!round_plane(&capsule, &bad, Vec3::Y, 0.0, 0.1, &mut m));
        assert!(!round_triangle(
            &capsule,
            &bad,
            [Vec3::ZERO, Vec3::X, Vec3::Z],
            0.1,
            &mut m
        ));
        // A zero-area triangle has no face.
        assert!(!round_triangle(
            &capsule,
            &pf,
            [Vec3::ZERO, Vec3::X, 2.0 * Vec3::X],
            0.1,
            &mut m
        ));
        assert_eq!(m.count, 0);
        // A huge but finite pose far from the origin still gives finite output or nothing.
        let far = Pose::from_translation(Vec3::splat(1.0e30));
        if round_shape(&capsule, &far, &floor, &far, 0.1, &mut m) {
            assert!(m.points().iter().all(|p| p.point.is_finite()));
        }
    }

    #[test]
    fn polytope_first_through_collide() {
        let (floor, pf) = floor();
        let capsule = Shape::capsule(0.5, 0.2);
        let up = pf.transform_vector(Vec3::Y);
        let pc = along(
            pf.transform_point(Vec3::new(0.0, 0.69, 0.0)),
            pf.transform_vector(Vec3::X),
        );
        let mut out = Vec::new();
        assert_eq!(
            super::super::collide(&floor, &pf, &capsule, &pc, 0.0, &mut out),
            1
        );
        assert!(near(out[0].normal, up, 1e-6));
        assert_eq!(out[0].count, 2);
    }
}
