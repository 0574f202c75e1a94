//! Box and hull contacts: separating-axis tests with face clipping.
//!
//! This module owns the manifolds of polytopes (`Shape::Cuboid`, `Shape::ConvexHull`) against
//! each other, against planes and against single triangles. The separating-axis test checks
//! the face normals of both shapes and the cross products of those edge pairs that form a face
//! of the Minkowski difference (their arcs cross on the Gauss map). A face axis gives up to four
//! points by clipping the incident face against the reference face's side planes; an edge axis
//! gives one point between the two edges.
//!
//! Boxes are read through a static topology scaled by their half-extents, so nothing is built
//! per call; the clipping polygons live in fixed arrays of [`CLIP_CAPACITY`] points.
//!
//! Feature ids (for warm starting) are packed as follows:
//! - bits 28..29: kind: 0 incident vertex, 1 incident edge cut by a reference side plane,
//!   2 reference corner (two side planes) on the incident face, 3 edge against edge;
//! - bit 30: the reference face belongs to shape B (so swapped roles never share ids);
//! - face kinds: bits 0..7 reference face; kind 0: bits 8..27 incident vertex; kinds 1 and 2:
//!   bits 8..15 incident face, 16..21 and 22..27 the two edge / side positions;
//! - edge kind: bits 0..13 edge of A, 14..27 edge (or triangle side) of B.
//!
//! Indices wider than their field wrap, so only hulls with hundreds of faces or edges can see
//! two features share an id.

use glam::Vec3;

use super::gjk::{SupportMap, gjk_closest};
use super::{ContactManifold, ContactPoint, MAX_MANIFOLD_POINTS};
use crate::math::Pose;
use crate::shape::{ConvexHull, Shape};

/// Most points a clipping polygon holds. An incident face with more vertices is decimated
/// (every k-th vertex, still a convex polygon inside the face) and a clip pass that would grow
/// past it drops the extra points, which shrinks the contact patch but keeps it convex.
const CLIP_CAPACITY: usize = 64;

/// Side planes are pushed out by this much (m) so that incident vertices lying on them (equal
/// boxes stacked flush) stay vertices instead of flickering into pairs of clipped points.
const CLIP_TOLERANCE: f32 = 1.0e-5;

/// The reference shape or the axis kind changes only when the other one is better by this
/// fraction of the penetration plus [`AXIS_ABS_TOLERANCE`], so ties do not flip every frame.
const AXIS_REL_TOLERANCE: f32 = 0.02;
/// Absolute part of the axis hysteresis (m).
const AXIS_ABS_TOLERANCE: f32 = 5.0e-4;

/// Edge pairs closer to parallel than this (squared sine of their angle) give no axis: their
/// cross product is noise and the face axes already cover that direction.
const PARALLEL_SIN_SQ: f32 = 1.0e-6;

/// Slack (m) of the face query's skip test, far above the rounding of one point's height over a
/// plane (plus 1e-6 of the plane's offset), so a face it skips could not have won.
const FACE_SKIP_SLACK: f32 = 1.0e-5;

/// Contact points closer than this (squared, m^2) count as one when reducing a manifold.
const DUPLICATE_DIST_SQ: f32 = 1.0e-10;
/// Twice the area (m^2) below which a candidate adds nothing to the contact polygon.
const AREA_TOLERANCE: f32 = 1.0e-10;

const KIND_VERTEX: u32 = 0;
const KIND_EDGE_SIDE: u32 = 1;
const KIND_CORNER: u32 = 2;
const KIND_EDGE_EDGE: u32 = 3;
const REFERENCE_IS_B: u32 = 1 << 30;

/// Box face normals in the order of [`BOX_LOOPS`] (same as [`ConvexHull::cuboid`]).
static BOX_NORMALS: [Vec3; 6] = [
    Vec3::X,
    Vec3::NEG_X,
    Vec3::Y,
    Vec3::NEG_Y,
    Vec3::Z,
    Vec3::NEG_Z,
];

/// Box face loops, counter-clockwise from outside. Vertex `i` has coordinate signs from bits
/// 0 (x), 1 (y), 2 (z) of `i`.
static BOX_LOOPS: [[u32; 4]; 6] = [
    [1, 3, 7, 5],
    [0, 4, 6, 2],
    [2, 6, 7, 3],
    [0, 1, 5, 4],
    [4, 5, 7, 6],
    [0, 2, 3, 1],
];

/// Box edges: end vertices and the two faces that meet there.
static BOX_EDGES: [([u32; 2], [u32; 2]); 12] = [
    ([0, 1], [3, 5]),
    ([2, 3], [2, 5]),
    ([4, 5], [3, 4]),
    ([6, 7], [2, 4]),
    ([0, 2], [1, 5]),
    ([1, 3], [0, 5]),
    ([4, 6], [1, 4]),
    ([5, 7], [0, 4]),
    ([0, 4], [1, 3]),
    ([1, 5], [0, 3]),
    ([2, 6], [1, 2]),
    ([3, 7], [0, 2]),
];

/// A triangle's two faces: front (along its normal) and back.
static TRIANGLE_LOOPS: [[u32; 3]; 2] = [[0, 1, 2], [0, 2, 1]];

/// A polytope placed by a pose, as a GJK support mapping.
struct Placed<'p, 'a> {
    poly: &'p Poly<'a>,
    pose: Pose,
}

impl SupportMap for Placed<'_, '_> {
    #[inline]
    fn support(&self, dir: Vec3) -> Vec3 {
        let local = self.pose.inverse_transform_vector(dir);
        self.pose.transform_point(self.poly.support(local).1)
    }
    #[inline]
    fn interior_point(&self) -> Vec3 {
        let local = match self.poly {
            Poly::Cuboid(_) => Vec3::ZERO,
            Poly::Hull(h) => h.centroid(),
            Poly::Triangle(v, _) => (v[0] + v[1] + v[2]) / 3.0,
        };
        self.pose.transform_point(local)
    }
}

/// A read-only view of a polytope in its local frame, shared by boxes, hulls and triangles.
#[derive(Clone, Copy)]
enum Poly<'a> {
    /// Box with non-negative half-extents (m).
    Cuboid(Vec3),
    Hull(&'a ConvexHull),
    /// Corners and unit normal of a two-sided triangle.
    Triangle([Vec3; 3], Vec3),
}

impl<'a> Poly<'a> {
    fn from_shape(shape: &'a Shape) -> Option<Self> {
        match shape {
            Shape::Cuboid { half_extents } if half_extents.is_finite() => {
                Some(Poly::Cuboid(half_extents.abs()))
            }
            Shape::ConvexHull(h) if !h.vertices().is_empty() && !h.faces().is_empty() => {
                Some(Poly::Hull(h))
            }
            _ => None,
        }
    }

    fn vertex_count(&self) -> usize {
        match self {
            Poly::Cuboid(_) => 8,
            Poly::Hull(h) => h.vertices().len(),
            Poly::Triangle(..) => 3,
        }
    }

    fn vertex(&self, i: u32) -> Vec3 {
        match self {
            Poly::Cuboid(h) => Vec3::new(
                if i & 1 != 0 { h.x } else { -h.x },
                if i & 2 != 0 { h.y } else { -h.y },
                if i & 4 != 0 { h.z } else { -h.z },
            ),
            Poly::Hull(h) => h.vertices()[i as usize],
            Poly::Triangle(v, _) => v[i as usize],
        }
    }

    fn face_count(&self) -> usize {
        match self {
            Poly::Cuboid(_) => 6,
            Poly::Hull(h) => h.faces().len(),
            Poly::Triangle(..) => 2,
        }
    }

    /// Outward unit normal and plane offset of face `f`.
    fn face_plane(&self, f: usize) -> (Vec3, f32) {
        match self {
            Poly::Cuboid(h) => (BOX_NORMALS[f], h[f / 2]),
            Poly::Hull(h) => {
                let face = &h.faces()[f];
                (face.normal, face.distance)
            }
            Poly::Triangle(v, n) => {
                let d = n.dot(v[0]);
                if f == 0 { (*n, d) } else { (-*n, -d) }
            }
        }
    }

    fn face_normal(&self, f: usize) -> Vec3 {
        self.face_plane(f).0
    }

    fn face_loop(&self, f: usize) -> &'a [u32] {
        match self {
            Poly::Cuboid(_) => &BOX_LOOPS[f],
            Poly::Hull(h) => h.face_vertices(f),
            Poly::Triangle(..) => &TRIANGLE_LOOPS[f],
        }
    }

    /// The vertex farthest along `dir` (first one on ties), with its index.
    fn support(&self, dir: Vec3) -> (u32, Vec3) {
        match self {
            Poly::Cuboid(_) => {
                let i = (dir.x >= 0.0) as u32
                    | ((dir.y >= 0.0) as u32) << 1
                    | ((dir.z >= 0.0) as u32) << 2;
                (i, self.vertex(i))
            }
            Poly::Hull(h) => {
                let i = h.support_index(dir);
                (i, h.vertices()[i as usize])
            }
            Poly::Triangle(v, _) => {
                let mut best = (0, v[0]);
                for (i, &p) in v.iter().enumerate().skip(1) {
                    if p.dot(dir) > best.1.dot(dir) {
                        best = (i as u32, p);
                    }
                }
                best
            }
        }
    }

    fn edge_count(&self) -> usize {
        match self {
            Poly::Cuboid(_) => 12,
            Poly::Hull(h) => h.edges().len(),
            Poly::Triangle(..) => 3,
        }
    }

    /// Edge `e` of a box or hull: end points and the normals of its two faces (local frame).
    /// For a triangle the two "faces" are its front and back.
    fn solid_edge(&self, e: usize) -> ([Vec3; 2], [Vec3; 2]) {
        let (v, f) = match self {
            Poly::Cuboid(_) => BOX_EDGES[e],
            Poly::Hull(h) => {
                let edge = &h.edges()[e];
                (edge.vertices, edge.faces)
            }
            Poly::Triangle(..) => ([e as u32, (e as u32 + 1) % 3], [0, 1]),
        };
        (
            [self.vertex(v[0]), self.vertex(v[1])],
            [
                self.face_normal(f[0] as usize),
                self.face_normal(f[1] as usize),
            ],
        )
    }

    /// Edge `e` as seen by the Minkowski difference `A - B` when this is B: end points in A's
    /// frame and the Gauss-map arc of its *negated* face normals.
    fn minkowski_edge(&self, e: usize, to_a: &Pose) -> ([Vec3; 2], GaussArc) {
        let (p, n) = self.solid_edge(e);
        let p = [to_a.transform_point(p[0]), to_a.transform_point(p[1])];
        match self {
            Poly::Triangle(_, normal) => {
                // A triangle side's normals sweep the half circle from the front normal through
                // the side's outward direction to the back normal; negated, it runs through
                // the inward direction.
                let n = to_a.transform_vector(*normal);
                let along = p[1] - p[0];
                let inward = -along.cross(n);
                (
                    p,
                    GaussArc::HalfCircle {
                        plane: along,
                        toward: inward,
                    },
                )
            }
            _ => (
                p,
                GaussArc::Short(-to_a.transform_vector(n[0]), -to_a.transform_vector(n[1])),
            ),
        }
    }

    /// A point strictly inside (the centroid for hulls).
    fn interior_point(&self) -> Vec3 {
        match self {
            Poly::Cuboid(_) => Vec3::ZERO,
            Poly::Hull(h) => h.centroid(),
            Poly::Triangle(v, _) => (v[0] + v[1] + v[2]) / 3.0,
        }
    }
}

/// The arc a polytope edge covers on the Gauss map (the normals of the planes that touch the
/// shape along that edge).
#[derive(Clone, Copy)]
enum GaussArc {
    /// The short arc between two unit normals (an edge between two faces).
    Short(Vec3, Vec3),
    /// The half of the great circle normal to `plane` on the side of `toward` (a triangle
    /// side, whose two faces are antipodal).
    HalfCircle { plane: Vec3, toward: Vec3 },
}

/// The best (largest separation) face of `reference` against `other`.
#[derive(Clone, Copy)]
struct FaceAxis {
    separation: f32,
    face: usize,
}

/// Face query: every face plane of `reference` against the support point of `other` in the
/// opposite direction. Stops early once a face separates by more than `margin`.
///
/// A face's separation is the least height of `other` over its plane, so it is at most the
/// height of any one point of `other`: of the deepest point found so far. A face where that
/// point already stands lower than the best separation (with slack for rounding) cannot win,
/// and its support scan is skipped; `exhaustive` scans every face (the reference of the tests).
fn face_query(
    reference: &Poly,
    other: &Poly,
    other_to_ref: &Pose,
    margin: f32,
    exhaustive: bool,
) -> FaceAxis {
    let mut best = FaceAxis {
        separation: f32::NEG_INFINITY,
        face: 0,
    };
    let mut probe: Option<Vec3> = None;
    for f in 0..reference.face_count() {
        let (n, d) = reference.face_plane(f);
        if let (false, Some(p)) = (exhaustive, probe)
            && n.dot(p) - d < best.separation - (FACE_SKIP_SLACK + 1e-6 * d.abs())
        {
            continue;
        }
        let (_, v) = other.support(other_to_ref.inverse_transform_vector(-n));
        let w = other_to_ref.transform_point(v);
        let separation = n.dot(w) - d;
        if separation > best.separation {
            best = FaceAxis {
                separation,
                face: f,
            };
            probe = Some(w);
            if separation > margin {
                break;
            }
        }
    }
    best
}

/// The best edge pair, in A's frame.
#[derive(Clone, Copy)]
struct EdgeAxis {
    separation: f32,
    edge_a: usize,
    edge_b: usize,
    /// Unit axis from A to B (A's frame).
    axis: Vec3,
    a: [Vec3; 2],
    b: [Vec3; 2],
}

/// Edge query over the edge pairs that build faces of the Minkowski difference; `None` when no
/// pair does. Stops early once a pair separates by more than `margin`. Edges that `filter`
/// rules out are skipped.
fn edge_query(
    a: &Poly,
    b: &Poly,
    b_to_a: &Pose,
    margin: f32,
    filter: &EdgeFilter,
) -> Option<EdgeAxis> {
    let centre_a = a.interior_point();
    let mut best: Option<EdgeAxis> = None;
    // A's edges are read once per chunk into a stack array (points, direction, the face
    // normals and their cross product), so the O(E_a E_b) inner loop is only dot products.
    const CHUNK: usize = 64;
    let mut edges_a = [EdgeA::default(); CHUNK];
    let count_a = a.edge_count();
    let mut next = 0;
    while next < count_a {
        let mut n = 0;
        while n < CHUNK && next < count_a {
            let (pa, na) = a.solid_edge(next);
            if filter.keeps_a(pa) {
                let dir = pa[1] - pa[0];
                edges_a[n] = EdgeA {
                    index: next,
                    p: pa,
                    dir,
                    dir_len_sq: dir.length_squared(),
                    n: na,
                    n_cross: na[0].cross(na[1]),
                };
                n += 1;
            }
            next += 1;
        }
        if n == 0 {
            break;
        }
        for eb in 0..b.edge_count() {
            let (qb, arc_b) = b.minkowski_edge(eb, b_to_a);
            if !filter.keeps_b(qb) {
                continue;
            }
            let dir_b = qb[1] - qb[0];
            let dir_b_len_sq = dir_b.length_squared();
            let arc_plane = match arc_b {
                GaussArc::Short(c, d) => c.cross(d),
                GaussArc::HalfCircle { plane, .. } => plane,
            };
            for ea in &edges_a[..n] {
                // The Gauss-map test, its cheapest half first: does A's arc reach B's circle?
                let da = ea.n[0].dot(arc_plane);
                let db = ea.n[1].dot(arc_plane);
                if da * db >= 0.0 {
                    continue;
                }
                let crosses = match arc_b {
                    GaussArc::Short(c, d) => {
                        let dc = c.dot(ea.n_cross);
                        let dd = d.dot(ea.n_cross);
                        dc * dd < 0.0 && {
                            let on_ab = ea.n[0] * db.abs() + ea.n[1] * da.abs();
                            let on_cd = c * dd.abs() + d * dc.abs();
                            on_ab.dot(on_cd) > 0.0
                        }
                    }
                    GaussArc::HalfCircle { toward, .. } => {
                        (ea.n[0] * db.abs() + ea.n[1] * da.abs()).dot(toward) > 0.0
                    }
                };
                if !crosses {
                    continue;
                }
                let cross = ea.dir.cross(dir_b);
                let len_sq = cross.length_squared();
                let threshold = PARALLEL_SIN_SQ * ea.dir_len_sq * dir_b_len_sq;
                if len_sq <= threshold || len_sq.is_nan() {
                    continue;
                }
                let mut axis = cross / len_sq.sqrt();
                // The edge of A supports A along the Minkowski face normal: orient it outward.
                if axis.dot(ea.p[0] - centre_a) < 0.0 {
                    axis = -axis;
                }
                let separation = axis.dot(qb[0] - ea.p[0]);
                if best.is_none_or(|e| separation > e.separation) {
                    best = Some(EdgeAxis {
                        separation,
                        edge_a: ea.index,
                        edge_b: eb,
                        axis,
                        a: ea.p,
                        b: qb,
                    });
                    if separation > margin {
                        return best;
                    }
                }
            }
        }
    }
    best
}

/// Which edges can give the winning edge axis of two overlapping solids, from slabs along the
/// best face axes (A's frame).
///
/// Why it is exact: for overlapping solids the origin lies inside the Minkowski difference
/// `A - B`, and the face plane of `A - B` nearest to it (the best SAT axis) holds the origin's
/// projection *within* that face (the nearest boundary point of a convex polytope from inside
/// is the foot on its nearest face plane). For an edge-edge face that means the two edges have points
/// `p` (on A) and `q` (on B) with `|p - q|` equal to the penetration `d` along that axis, and
/// for the axis to beat the best face axis, `d` is less than that face's penetration `d_max`.
/// Along a face plane of A (normal `n`, offset `h`, B reaching down to `h + s`), `q` lies in B
/// so `n.q >= h + s`, and `p` within `d_max` of it: A's edge must reach above
/// `h + s - d_max`, and B's edge below `h + d_max`, since `n.p <= h`. The same holds with B's
/// best face. Shallow contacts keep only the edges near the contact, which turns the
/// O(E_a E_b) query into a handful of pairs.
#[derive(Clone, Copy, Debug)]
struct EdgeFilter {
    /// Slabs `(n, a_reaches_above, a_reaches_below, b_reaches_above, b_reaches_below)`: an
    /// edge is kept when its end points' largest `n.x` is at least the `above` bound and their
    /// smallest is at most the `below` bound.
    slabs: [(Vec3, f32, f32, f32, f32); 2],
}

impl EdgeFilter {
    /// Keeps every edge.
    const ALL: EdgeFilter = EdgeFilter {
        slabs: [(
            Vec3::ZERO,
            f32::NEG_INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::INFINITY,
        ); 2],
    };

    fn reaches(p: [Vec3; 2], n: Vec3, above: f32, below: f32) -> bool {
        let (x, y) = (n.dot(p[0]), n.dot(p[1]));
        x.max(y) >= above && x.min(y) <= below
    }

    fn keeps_a(&self, p: [Vec3; 2]) -> bool {
        self.slabs
            .iter()
            .all(|&(n, above, below, _, _)| Self::reaches(p, n, above, below))
    }

    fn keeps_b(&self, q: [Vec3; 2]) -> bool {
        self.slabs
            .iter()
            .all(|&(n, _, _, above, below)| Self::reaches(q, n, above, below))
    }
}

/// For two separated polytopes at GJK distance `distance`: true when no edge axis could change
/// what `collide_polys` decides from the face axes, so skipping the edge query changes nothing.
///
/// No axis separates the two by more than their distance, and GJK's distance is an upper
/// bound of it (its simplex lies inside the Minkowski difference; a little slack covers
/// rounding). An edge axis is chosen only when it beats the best face by the axis tolerance,
/// which a separation of at most `distance` cannot when `distance` is within that tolerance
/// of the best face. Its only other effect is through `best` (between the best face and
/// `distance`) on the choice of A's or B's face, which both ends of that range must agree on.
fn edges_cannot_matter(best_face: f32, face_a: f32, distance: f32) -> bool {
    if !(best_face >= 0.0 && distance.is_finite()) {
        return false;
    }
    let d = distance * (1.0 + 1e-5) + 1e-7;
    let tolerance = |best: f32| AXIS_REL_TOLERANCE * best.abs() + AXIS_ABS_TOLERANCE;
    if d > best_face + tolerance(best_face) {
        return false;
    }
    // `face_a < best - tolerance(best)` picks B's face; the bound grows with `best`.
    let (low, high) = (best_face - tolerance(best_face), d - tolerance(d));
    face_a < low || face_a >= high
}

/// One edge of A, prepared for the edge query.
#[derive(Clone, Copy, Default)]
struct EdgeA {
    /// Its index in A's edge list.
    index: usize,
    p: [Vec3; 2],
    dir: Vec3,
    dir_len_sq: f32,
    n: [Vec3; 2],
    n_cross: Vec3,
}

/// SAT and manifold for two polytopes; `b` may be a triangle (`a` never is).
fn collide_polys(
    a: &Poly,
    pose_a: &Pose,
    b: &Poly,
    pose_b: &Pose,
    margin: f32,
    out: &mut ContactManifold,
) -> bool {
    collide_polys_with(a, pose_a, b, pose_b, margin, out, false, &mut None)
}

/// [`collide_polys`]; `exhaustive` runs the whole edge query on every pair (the reference the
/// pruning is tested against). When the pair is proven farther apart than `margin`, `apart`
/// gets the axis that proved it (unit, in A's frame, from A towards B); it is left as it was
/// otherwise.
#[allow(clippy::too_many_arguments)]
fn collide_polys_with(
    a: &Poly,
    pose_a: &Pose,
    b: &Poly,
    pose_b: &Pose,
    margin: f32,
    out: &mut ContactManifold,
    exhaustive: bool,
    apart: &mut Option<Vec3>,
) -> bool {
    out.count = 0;
    if !(pose_a.is_finite() && pose_b.is_finite() && margin.is_finite()) {
        return false;
    }
    let b_to_a = pose_a.inverse().mul_pose(pose_b);
    let a_to_b = b_to_a.inverse();

    // GJK first: most candidate pairs are farther apart than the margin, which GJK proves in
    // a few support scans, while SAT's edge query costs O(E_a E_b) (a pair of 64-vertex
    // hulls: ~45 us). Pairs it proves apart (by its lower bound: its distance is an upper
    // one) could not touch within the step.
    let gap = gjk_closest(
        &Placed {
            poly: a,
            pose: Pose::IDENTITY,
        },
        &Placed {
            poly: b,
            pose: b_to_a,
        },
    );
    if !gap.overlapping && gap.lower_bound > margin {
        *apart = Some(gap.normal);
        return false;
    }

    let face_a = face_query(a, b, &b_to_a, margin, exhaustive);
    if face_a.separation > margin || face_a.separation.is_nan() {
        if face_a.separation > margin {
            *apart = Some(a.face_plane(face_a.face).0);
        }
        return false;
    }
    let face_b = face_query(b, a, &a_to_b, margin, exhaustive);
    if face_b.separation > margin || face_b.separation.is_nan() {
        if face_b.separation > margin {
            *apart = Some(-b_to_a.transform_vector(b.face_plane(face_b.face).0));
        }
        return false;
    }
    let best_face = face_a.separation.max(face_b.separation);
    // Overlapping solids: only edges near the contact can beat the best face (see
    // `EdgeFilter`). The bound carries a little slack for rounding.
    let filter =
        if !exhaustive && gap.overlapping && best_face < 0.0 && !matches!(b, Poly::Triangle(..)) {
            let d_max = -best_face * (1.0 + 1e-3) + 1e-5;
            let (na, ha) = a.face_plane(face_a.face);
            let (nb_local, hb_local) = b.face_plane(face_b.face);
            let nb = b_to_a.transform_vector(nb_local);
            let hb = hb_local + nb.dot(b_to_a.position);
            EdgeFilter {
                slabs: [
                    (
                        na,
                        ha + face_a.separation - d_max,
                        f32::INFINITY,
                        f32::NEG_INFINITY,
                        ha + d_max,
                    ),
                    (
                        nb,
                        f32::NEG_INFINITY,
                        hb + d_max,
                        hb + face_b.separation - d_max,
                        f32::INFINITY,
                    ),
                ],
            }
        } else {
            EdgeFilter::ALL
        };
    // Apart and the faces already decide (see `edges_cannot_matter`): skip the O(E_a E_b)
    // edge query, the cost of most resting and speculative pairs.
    let edge = if !exhaustive
        && !gap.overlapping
        && edges_cannot_matter(best_face, face_a.separation, gap.distance)
    {
        None
    } else {
        edge_query(a, b, &b_to_a, margin, &filter)
    };
    if let Some(e) = edge
        && e.separation > margin
    {
        *apart = Some(e.axis);
        return false;
    }

    // Prefer faces over edges and A's face over B's while each stays within the tolerance of
    // the best axis, so near-ties keep their choice from frame to frame; the chosen axis is
    // never worse than the best by more than the tolerance.
    let best = edge.map_or(best_face, |e| e.separation.max(best_face));
    let tolerance = AXIS_REL_TOLERANCE * best.abs() + AXIS_ABS_TOLERANCE;
    if let Some(e) = edge
        && e.separation > best_face + tolerance
    {
        return edge_contact(&e, pose_a, out);
    }
    let job = if face_a.separation < best - tolerance {
        ClipJob {
            reference: b,
            ref_face: face_b.face,
            incident: a,
            inc_to_ref: a_to_b,
            ref_pose: pose_b,
            reference_is_b: true,
            margin,
        }
    } else {
        ClipJob {
            reference: a,
            ref_face: face_a.face,
            incident: b,
            inc_to_ref: b_to_a,
            ref_pose: pose_a,
            reference_is_b: false,
            margin,
        }
    };
    clip_contact(&job, out)
}

/// One point midway between the closest points of the two edges.
fn edge_contact(e: &EdgeAxis, pose_a: &Pose, out: &mut ContactManifold) -> bool {
    let (ca, cb) = closest_points_on_segments(e.a, e.b);
    let normal = pose_a.transform_vector(e.axis);
    let point = pose_a.transform_point(0.5 * (ca + cb));
    if !(normal.is_finite() && point.is_finite() && e.separation.is_finite()) {
        return false;
    }
    out.normal = normal;
    out.points[0] = ContactPoint {
        point,
        // Both closest points lie on lines normal to the axis, so their gap along it is the
        // axis separation itself.
        separation: e.separation,
        id: KIND_EDGE_EDGE << 28 | (e.edge_a as u32 & 0x3FFF) | (e.edge_b as u32 & 0x3FFF) << 14,
    };
    out.count = 1;
    true
}

/// Closest points between segments `a` and `b` (clamped to their ends).
fn closest_points_on_segments(a: [Vec3; 2], b: [Vec3; 2]) -> (Vec3, Vec3) {
    let da = a[1] - a[0];
    let db = b[1] - b[0];
    let r = a[0] - b[0];
    let aa = da.length_squared();
    let bb = db.length_squared();
    let ab = da.dot(db);
    let ar = da.dot(r);
    let br = db.dot(r);
    // Minimise |a0 + s da - b0 - t db|^2 over the unit square: solve the 2x2 normal equations,
    // then clamp one parameter and re-solve the other.
    let denom = aa * bb - ab * ab;
    let mut s = if denom > f32::EPSILON * aa * bb {
        ((ab * br - ar * bb) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = if bb > 0.0 { (ab * s + br) / bb } else { 0.0 };
    if t < 0.0 {
        t = 0.0;
        s = if aa > 0.0 {
            (-ar / aa).clamp(0.0, 1.0)
        } else {
            0.0
        };
    } else if t > 1.0 {
        t = 1.0;
        s = if aa > 0.0 {
            ((ab - ar) / aa).clamp(0.0, 1.0)
        } else {
            0.0
        };
    }
    (a[0] + da * s, b[0] + db * t)
}

/// What a clipped point is made of.
#[derive(Clone, Copy, Debug, PartialEq)]
enum PointFeature {
    /// An incident vertex (index into the incident shape's vertices).
    Vertex(u32),
    /// Incident loop edge `edge` cut by reference side plane `side`.
    EdgeSide { edge: u32, side: u32 },
    /// Where two reference side planes meet on the incident face.
    Corner { side_a: u32, side_b: u32 },
}

/// What a clipped polygon edge lies on.
#[derive(Clone, Copy, Debug, PartialEq)]
enum EdgeLabel {
    /// Edge `k` of the incident loop.
    Incident(u32),
    /// Reference side plane `j`.
    Side(u32),
}

/// A convex polygon in fixed storage; edge `i` runs from point `i` to point `i + 1`.
struct Polygon {
    points: [Vec3; CLIP_CAPACITY],
    features: [PointFeature; CLIP_CAPACITY],
    labels: [EdgeLabel; CLIP_CAPACITY],
    len: usize,
}

impl Polygon {
    fn new() -> Self {
        Self {
            points: [Vec3::ZERO; CLIP_CAPACITY],
            features: [PointFeature::Vertex(0); CLIP_CAPACITY],
            labels: [EdgeLabel::Incident(0); CLIP_CAPACITY],
            len: 0,
        }
    }

    fn push(&mut self, point: Vec3, feature: PointFeature, label: EdgeLabel) {
        if self.len < CLIP_CAPACITY {
            self.points[self.len] = point;
            self.features[self.len] = feature;
            self.labels[self.len] = label;
            self.len += 1;
        }
    }
}

/// The feature of the point where an edge with `label` crosses side plane `side`.
fn crossing_feature(label: EdgeLabel, side: u32) -> PointFeature {
    match label {
        EdgeLabel::Side(other) => PointFeature::Corner {
            side_a: other.min(side),
            side_b: other.max(side),
        },
        EdgeLabel::Incident(edge) => PointFeature::EdgeSide { edge, side },
    }
}

/// Sutherland-Hodgman: keeps the part of `input` where `normal . x <= offset`, into `output`.
fn clip_polygon(input: &Polygon, normal: Vec3, offset: f32, side: u32, output: &mut Polygon) {
    output.len = 0;
    let n = input.len;
    for i in 0..n {
        let j = if i + 1 == n { 0 } else { i + 1 };
        let (p, q) = (input.points[i], input.points[j]);
        let label = input.labels[i];
        let dp = normal.dot(p) - offset;
        let dq = normal.dot(q) - offset;
        if dp <= 0.0 {
            output.push(p, input.features[i], label);
            if dq > 0.0 {
                let x = p + (q - p) * (dp / (dp - dq));
                // From here the boundary runs along the side plane to where it re-enters.
                output.push(x, crossing_feature(label, side), EdgeLabel::Side(side));
            }
        } else if dq <= 0.0 {
            let x = p + (q - p) * (dp / (dp - dq));
            output.push(x, crossing_feature(label, side), label);
        }
    }
}

/// A face-axis manifold to build.
struct ClipJob<'p, 'a> {
    reference: &'p Poly<'a>,
    ref_face: usize,
    incident: &'p Poly<'a>,
    /// Incident shape's frame to the reference shape's frame.
    inc_to_ref: Pose,
    /// Reference shape's frame to world.
    ref_pose: &'p Pose,
    reference_is_b: bool,
    margin: f32,
}

fn face_point_id(feature: PointFeature, job: &ClipJob, inc_face: usize) -> u32 {
    let base = (job.ref_face as u32 & 0xFF)
        | if job.reference_is_b {
            REFERENCE_IS_B
        } else {
            0
        };
    let inc = (inc_face as u32 & 0xFF) << 8;
    match feature {
        PointFeature::Vertex(v) => base | KIND_VERTEX << 28 | (v & 0xF_FFFF) << 8,
        PointFeature::EdgeSide { edge, side } => {
            base | KIND_EDGE_SIDE << 28 | inc | (edge & 63) << 16 | (side & 63) << 22
        }
        PointFeature::Corner { side_a, side_b } => {
            base | KIND_CORNER << 28 | inc | (side_a & 63) << 16 | (side_b & 63) << 22
        }
    }
}

/// Clips the incident face against the reference face's side planes and keeps up to four
/// points below the reference plane plus the margin.
fn clip_contact(job: &ClipJob, out: &mut ContactManifold) -> bool {
    let reference = job.reference;
    let incident = job.incident;
    let (ref_normal, ref_offset) = reference.face_plane(job.ref_face);

    // Incident face: of the faces around the incident's deepest vertex (its support point
    // against the reference normal), the most anti-parallel to that normal. The most
    // anti-parallel face of all need not hold that vertex on a hull with long thin facets,
    // and the manifold then misses the deepest point: a rounded hand 11 mm into the ground
    // was reported 5 mm above it, and chattered there for good.
    let (deepest, _) = incident.support(job.inc_to_ref.inverse_transform_vector(-ref_normal));
    // (The most anti-parallel face of all is kept as a fallback, not reached for a
    // well-formed polytope: every vertex is on a face.)
    let (mut around, mut any) = ((usize::MAX, f32::INFINITY), (0, f32::INFINITY));
    for f in 0..incident.face_count() {
        let d = job
            .inc_to_ref
            .transform_vector(incident.face_normal(f))
            .dot(ref_normal);
        if d < any.1 {
            any = (f, d);
        }
        if d < around.1 && incident.face_loop(f).contains(&deepest) {
            around = (f, d);
        }
    }
    let inc_face = if around.0 != usize::MAX {
        around.0
    } else {
        any.0
    };

    let mut poly = Polygon::new();
    let inc_loop = incident.face_loop(inc_face);
    let step = inc_loop.len().div_ceil(CLIP_CAPACITY).max(1);
    for (k, &v) in inc_loop.iter().enumerate().step_by(step) {
        poly.push(
            job.inc_to_ref.transform_point(incident.vertex(v)),
            PointFeature::Vertex(v),
            EdgeLabel::Incident(k as u32),
        );
    }

    let ref_loop = reference.face_loop(job.ref_face);
    let mut scratch = Polygon::new();
    let (mut src, mut dst) = (&mut poly, &mut scratch);
    for (j, &v) in ref_loop.iter().enumerate() {
        let p0 = reference.vertex(v);
        let p1 = reference.vertex(ref_loop[(j + 1) % ref_loop.len()]);
        let Some(side_normal) = (p1 - p0).cross(ref_normal).try_normalize() else {
            continue;
        };
        clip_polygon(
            src,
            side_normal,
            side_normal.dot(p0) + CLIP_TOLERANCE,
            j as u32,
            dst,
        );
        std::mem::swap(&mut src, &mut dst);
        if src.len == 0 {
            return false;
        }
    }
    let clipped: &Polygon = src;

    let mut separations = [0.0f32; CLIP_CAPACITY];
    for (s, p) in separations.iter_mut().zip(&clipped.points[..clipped.len]) {
        *s = ref_normal.dot(*p) - ref_offset;
    }
    let (chosen, count) = select_points(clipped.len, ref_normal, |i| {
        (separations[i] < job.margin).then_some((clipped.points[i], separations[i]))
    });
    if count == 0 {
        return false;
    }
    let sign = if job.reference_is_b { -1.0 } else { 1.0 };
    let normal = job.ref_pose.transform_vector(ref_normal) * sign;
    if !normal.is_finite() {
        return false;
    }
    let mut points = [ContactPoint::default(); MAX_MANIFOLD_POINTS];
    for (slot, &i) in points.iter_mut().zip(&chosen[..count]) {
        let separation = separations[i];
        // The incident point is on one surface; its projection on the reference plane is on
        // the other.
        let local_mid = clipped.points[i] - ref_normal * (0.5 * separation);
        *slot = ContactPoint {
            point: job.ref_pose.transform_point(local_mid),
            separation,
            id: face_point_id(clipped.features[i], job, inc_face),
        };
    }
    if !points[..count].iter().all(|p| p.point.is_finite()) {
        return false;
    }
    out.normal = normal;
    out.points = points;
    out.count = count as u32;
    true
}

/// Points this close to the deepest one (m) are touching rather than speculative: the
/// reduction prefers them, so that a rounded hull (a foot) keeps the points it stands on
/// rather than a toe tip 2 cm up that merely spans more area.
const TOUCH_BAND: f32 = 0.005;

/// Reduces candidates `0..count` (`candidate(i)` gives a point and its separation, `None` for
/// rejected ones) to at most four: the deepest, the farthest from it, then the two that add the
/// most area to the polygon. Distances and areas are measured in the plane normal to `normal`.
/// Each pick is made among the touching points (within [`TOUCH_BAND`] of the deepest) first,
/// and among all candidates only when no touching point qualifies.
/// Returns the chosen indices and how many there are.
fn select_points(
    count: usize,
    normal: Vec3,
    candidate: impl Fn(usize) -> Option<(Vec3, f32)>,
) -> ([usize; MAX_MANIFOLD_POINTS], usize) {
    let mut chosen = [0usize; MAX_MANIFOLD_POINTS];
    let mut deepest: Option<(usize, Vec3, f32)> = None;
    for i in 0..count {
        if let Some((p, s)) = candidate(i)
            && deepest.is_none_or(|(_, _, best)| s < best)
        {
            deepest = Some((i, p, s));
        }
    }
    let Some((i0, p0, s0)) = deepest else {
        return (chosen, 0);
    };
    chosen[0] = i0;
    let touching = |i: usize| candidate(i).filter(|&(_, s)| s <= s0 + TOUCH_BAND);
    let tiers: [&dyn Fn(usize) -> Option<(Vec3, f32)>; 2] = [&touching, &candidate];

    let mut farthest: Option<(usize, Vec3)> = None;
    for tier in tiers {
        let mut best_dist = DUPLICATE_DIST_SQ;
        for i in 0..count {
            if let Some((p, _)) = tier(i) {
                let d = p - p0;
                let dist = (d - normal * d.dot(normal)).length_squared();
                if dist > best_dist {
                    best_dist = dist;
                    farthest = Some((i, p));
                }
            }
        }
        if farthest.is_some() {
            break;
        }
    }
    let Some((i1, p1)) = farthest else {
        return (chosen, 1);
    };
    chosen[1] = i1;

    // Twice the signed area of triangle (u, v, p) seen along the normal.
    let area = |u: Vec3, v: Vec3, p: Vec3| (v - u).cross(p - u).dot(normal);
    let mut third: Option<(usize, Vec3, f32)> = None;
    for tier in tiers {
        let mut best_area = AREA_TOLERANCE;
        for i in 0..count {
            if let Some((p, _)) = tier(i) {
                let a = area(p0, p1, p);
                if a.abs() > best_area {
                    best_area = a.abs();
                    third = Some((i, p, a));
                }
            }
        }
        if third.is_some() {
            break;
        }
    }
    let Some((i2, p2, a2)) = third else {
        return (chosen, 2);
    };
    chosen[2] = i2;

    // Counter-clockwise triangle; the fourth point is the one farthest outside any of its edges.
    let (u, v, w) = if a2 > 0.0 { (p0, p1, p2) } else { (p0, p2, p1) };
    let mut fourth = None;
    for tier in tiers {
        let mut best_outside = AREA_TOLERANCE;
        for i in 0..count {
            if let Some((p, _)) = tier(i) {
                let outside = (-area(u, v, p)).max(-area(v, w, p)).max(-area(w, u, p));
                if outside > best_outside {
                    best_outside = outside;
                    fourth = Some(i);
                }
            }
        }
        if fourth.is_some() {
            break;
        }
    }
    match fourth {
        Some(i3) => {
            chosen[3] = i3;
            (chosen, 4)
        }
        None => (chosen, 3),
    }
}

/// Two polytopes (each a `Shape::Cuboid` or `Shape::ConvexHull`). Normal from A to B.
pub(crate) fn polytope_polytope(
    a: &Shape,
    pose_a: &Pose,
    b: &Shape,
    pose_b: &Pose,
    margin: f32,
    out: &mut ContactManifold,
) -> bool {
    polytope_polytope_apart(a, pose_a, b, pose_b, margin, out, &mut None)
}

/// [`polytope_polytope`], and when the pair is proven farther apart than `margin`, the axis
/// that proved it (unit, world, from A towards B) in `apart`; `None` there otherwise.
pub(crate) fn polytope_polytope_apart(
    a: &Shape,
    pose_a: &Pose,
    b: &Shape,
    pose_b: &Pose,
    margin: f32,
    out: &mut ContactManifold,
    apart: &mut Option<Vec3>,
) -> bool {
    out.count = 0;
    *apart = None;
    let (Some(pa), Some(pb)) = (Poly::from_shape(a), Poly::from_shape(b)) else {
        return false;
    };
    let mut axis_a = None;
    let hit = collide_polys_with(&pa, pose_a, &pb, pose_b, margin, out, false, &mut axis_a);
    if !hit {
        *apart = axis_a.map(|n| pose_a.transform_vector(n));
    }
    hit
}

/// The gap between two polytopes along the world unit `axis` (from A towards B): the least
/// `axis . (x_b - x_a)` over their points, a lower bound of their distance when positive.
/// Two support scans, where a full narrowphase runs GJK and SAT; NaN for a shape that is not
/// a polytope.
pub(crate) fn polytope_gap_along(
    a: &Shape,
    pose_a: &Pose,
    b: &Shape,
    pose_b: &Pose,
    axis: Vec3,
) -> f32 {
    let (Some(pa), Some(pb)) = (Poly::from_shape(a), Poly::from_shape(b)) else {
        return f32::NAN;
    };
    let far_a = pose_a.transform_point(pa.support(pose_a.inverse_transform_vector(axis)).1);
    let near_b = pose_b.transform_point(pb.support(pose_b.inverse_transform_vector(-axis)).1);
    axis.dot(near_b - far_a)
}

/// A polytope against the plane `dot(plane_normal, x) = plane_offset` (world; solid below).
/// Normal from the polytope to the plane, i.e. `-plane_normal`.
pub(crate) fn polytope_plane(
    a: &Shape,
    pose_a: &Pose,
    plane_normal: Vec3,
    plane_offset: f32,
    margin: f32,
    out: &mut ContactManifold,
) -> bool {
    out.count = 0;
    let Some(poly) = Poly::from_shape(a) else {
        return false;
    };
    let len = plane_normal.length();
    let finite = len.is_finite() && plane_offset.is_finite() && margin.is_finite();
    if len <= 0.0 || !finite || !pose_a.is_finite() {
        return false;
    }
    let world_normal = plane_normal / len;
    let local_normal = pose_a.inverse_transform_vector(world_normal);
    let local_offset = plane_offset / len - world_normal.dot(pose_a.position);
    let vertex = |i: usize| {
        let v = poly.vertex(i as u32);
        let s = local_normal.dot(v) - local_offset;
        (s < margin).then_some((v, s))
    };
    // The vertices within the margin, in index order, each evaluated once: `select_points`
    // scans its candidates five times, and of a foot's 64 vertices a dozen touch. Skipping
    // the others changes nothing (they are `None` to every scan).
    let n = poly.vertex_count();
    let (chosen, count) = if n <= PLANE_CANDIDATES {
        let mut near = [(0u32, Vec3::ZERO, 0.0f32); PLANE_CANDIDATES];
        let mut near_count = 0;
        for i in 0..n {
            if let Some((v, s)) = vertex(i) {
                near[near_count] = (i as u32, v, s);
                near_count += 1;
            }
        }
        let (chosen, count) =
            select_points(near_count, local_normal, |k| Some((near[k].1, near[k].2)));
        (chosen.map(|k| near[k].0 as usize), count)
    } else {
        select_points(n, local_normal, vertex)
    };
    if count == 0 {
        return false;
    }
    out.normal = -world_normal;
    for (slot, &i) in chosen[..count].iter().enumerate() {
        let Some((v, s)) = vertex(i) else {
            return false;
        };
        out.points[slot] = ContactPoint {
            point: pose_a.transform_point(v - local_normal * (0.5 * s)),
            separation: s,
            id: i as u32,
        };
    }
    out.count = count as u32;
    true
}

/// Polytopes with at most this many vertices are collided with a plane through a compact
/// list of the vertices within the margin (the shipped hulls have at most 64).
const PLANE_CANDIDATES: usize = 64;

/// A polytope against one world triangle (two-sided). Normal from the polytope to the triangle.
pub(crate) fn polytope_triangle(
    a: &Shape,
    pose_a: &Pose,
    triangle: [Vec3; 3],
    margin: f32,
    out: &mut ContactManifold,
) -> bool {
    out.count = 0;
    let Some(poly) = Poly::from_shape(a) else {
        return false;
    };
    if !triangle.iter().all(|v| v.is_finite()) {
        return false;
    }
    let Some(normal) = (triangle[1] - triangle[0])
        .cross(triangle[2] - triangle[0])
        .try_normalize()
    else {
        return false;
    };
    let tri = Poly::Triangle(triangle, normal);
    collide_polys(&poly, pose_a, &tri, &Pose::IDENTITY, margin, out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;
    use std::f32::consts::{FRAC_1_SQRT_2, FRAC_PI_4, SQRT_2};
    use std::sync::Arc;

    fn cuboid(x: f32, y: f32, z: f32) -> Shape {
        Shape::cuboid(Vec3::new(x, y, z))
    }

    /// A deterministic sequence uniform in [0, 1] from `seed` (xorshift32).
    fn xorshift(mut state: u32) -> impl FnMut() -> f32 {
        move || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            state as f32 / u32::MAX as f32
        }
    }

    fn at(x: f32, y: f32, z: f32) -> Pose {
        Pose::from_translation(Vec3::new(x, y, z))
    }

    fn pair(a: &Shape, pa: &Pose, b: &Shape, pb: &Pose, margin: f32) -> Option<ContactManifold> {
        let mut m = ContactManifold::default();
        polytope_polytope(a, pa, b, pb, margin, &mut m).then_some(m)
    }

    fn sorted_ids(m: &ContactManifold) -> Vec<u32> {
        let mut ids: Vec<u32> = m.points().iter().map(|p| p.id).collect();
        ids.sort_unstable();
        ids
    }

    /// Regular octahedron with vertices at distance `r` on the axes.
    fn octahedron(r: f32) -> Arc<ConvexHull> {
        let vertices = vec![
            Vec3::X * r,
            Vec3::NEG_X * r,
            Vec3::Y * r,
            Vec3::NEG_Y * r,
            Vec3::Z * r,
            Vec3::NEG_Z * r,
        ];
        let mut loops: Vec<[u32; 3]> = Vec::new();
        for octant in 0..8u32 {
            let x = octant & 1;
            let y = 2 + ((octant >> 1) & 1);
            let z = 4 + ((octant >> 2) & 1);
            // (x, y, z) is counter-clockwise from outside when an even number of signs flip.
            if (octant.count_ones() % 2) == 0 {
                loops.push([x, y, z]);
            } else {
                loops.push([x, z, y]);
            }
        }
        let refs: Vec<&[u32]> = loops.iter().map(|l| &l[..]).collect();
        Arc::new(ConvexHull::from_face_loops(vertices, &refs).unwrap())
    }

    #[test]
    fn box_topology_matches_cuboid_hull() {
        let h = ConvexHull::cuboid(Vec3::new(1.0, 2.0, 3.0));
        let view = Poly::Cuboid(Vec3::new(1.0, 2.0, 3.0));
        for (f, normal) in BOX_NORMALS.iter().enumerate() {
            assert_eq!(h.face_vertices(f), view.face_loop(f));
            assert!((h.faces()[f].normal - *normal).length() < 1e-6);
            assert!((h.faces()[f].distance - view.face_plane(f).1).abs() < 1e-6);
        }
        for (i, v) in h.vertices().iter().enumerate() {
            assert!((*v - view.vertex(i as u32)).length() < 1e-6);
        }
        let mut ours: Vec<([u32; 2], [u32; 2])> = BOX_EDGES
            .iter()
            .map(|&(v, mut f)| {
                f.sort_unstable();
                (v, f)
            })
            .collect();
        let mut theirs: Vec<([u32; 2], [u32; 2])> = h
            .edges()
            .iter()
            .map(|e| {
                let mut f = e.faces;
                f.sort_unstable();
                (e.vertices, f)
            })
            .collect();
        ours.sort_unstable();
        theirs.sort_unstable();
        assert_eq!(ours, theirs);
    }

    #[test]
    fn box_resting_on_box_gives_four_points() {
        let depth = 0.01;
        let ground = cuboid(2.0, 0.5, 2.0);
        let block = cuboid(0.5, 0.5, 0.5);
        let m = pair(
            &ground,
            &at(0.0, 0.0, 0.0),
            &block,
            &at(0.0, 1.0 - depth, 0.0),
            0.02,
        )
        .unwrap();
        assert_eq!(m.count, 4);
        assert!((m.normal - Vec3::Y).length() < 1e-5);
        for p in m.points() {
            assert!((p.separation + depth).abs() < 1e-5, "{p:?}");
            // Midway between the surfaces y = 0.5 and y = 0.49.
            assert!((p.point.y - (0.5 - 0.5 * depth)).abs() < 1e-5);
            assert!((p.point.x.abs() - 0.5).abs() < 1e-5 && (p.point.z.abs() - 0.5).abs() < 1e-5);
        }
        let ids = sorted_ids(&m);
        assert!(ids.windows(2).all(|w| w[0] != w[1]));

        // Swapped order: the normal flips, the points stay.
        let s = pair(
            &block,
            &at(0.0, 1.0 - depth, 0.0),
            &ground,
            &at(0.0, 0.0, 0.0),
            0.02,
        )
        .unwrap();
        assert_eq!(s.count, 4);
        assert!((s.normal - Vec3::NEG_Y).length() < 1e-5);
        for p in s.points() {
            assert!((p.separation + depth).abs() < 1e-5);
            assert!((p.point.y - (0.5 - 0.5 * depth)).abs() < 1e-5);
        }
    }

    #[test]
    fn crossed_edges_give_one_edge_point() {
        // Lower box rolled 45 degrees about X (top edge along X at y = h sqrt 2), upper box
        // rolled about Z (bottom edge along Z): the edges cross at the origin's vertical.
        let h = 0.5;
        let depth = 0.02;
        let edge_height = h * SQRT_2;
        let lower = Pose::new(Vec3::ZERO, Quat::from_rotation_x(FRAC_PI_4));
        let upper = Pose::new(
            Vec3::new(0.0, 2.0 * edge_height - depth, 0.0),
            Quat::from_rotation_z(FRAC_PI_4),
        );
        let b = cuboid(h, h, h);
        let m = pair(&b, &lower, &b, &upper, 0.05).unwrap();
        assert_eq!(m.count, 1, "{m:?}");
        assert!((m.normal - Vec3::Y).length() < 1e-4, "{m:?}");
        let p = m.points[0];
        assert!((p.separation + depth).abs() < 1e-4, "{p:?}");
        let expect = Vec3::new(0.0, edge_height - 0.5 * depth, 0.0);
        assert!((p.point - expect).length() < 1e-4, "{p:?}");
        assert_eq!(p.id >> 28, KIND_EDGE_EDGE);
    }

    #[test]
    fn box_tilted_on_its_edge_gives_two_points() {
        let depth = 0.01;
        let ground = cuboid(2.0, 0.5, 2.0);
        let block = cuboid(0.5, 0.5, 0.5);
        let pose = Pose::new(
            Vec3::new(0.1, 0.5 + 0.5 * SQRT_2 - depth, -0.2),
            Quat::from_rotation_z(FRAC_PI_4),
        );
        let m = pair(&ground, &Pose::IDENTITY, &block, &pose, 0.02).unwrap();
        assert_eq!(m.count, 2, "{m:?}");
        assert!((m.normal - Vec3::Y).length() < 1e-5);
        let mut zs = Vec::new();
        for p in m.points() {
            assert!((p.separation + depth).abs() < 1e-4, "{p:?}");
            assert!((p.point.x - 0.1).abs() < 1e-4);
            assert!((p.point.y - (0.5 - 0.5 * depth)).abs() < 1e-4);
            zs.push(p.point.z);
        }
        zs.sort_by(f32::total_cmp);
        assert!(
            (zs[0] + 0.7).abs() < 1e-4 && (zs[1] - 0.3).abs() < 1e-4,
            "{zs:?}"
        );
    }

    /// A hull pressed into a wide floor box keeps its deepest vertex in the manifold: the
    /// manifold's deepest point is the SAT depth (the lowest vertex), over many poses of
    /// limb-like 64-vertex hulls from 3 cm deep to just touching. Choosing the incident face
    /// as the most anti-parallel one of all missed that vertex on hulls with long thin facets
    /// (a shipped hand 11 mm into the ground was reported 5 mm above it).
    #[test]
    fn manifold_keeps_the_deepest_vertex_against_a_floor() {
        let mut next = xorshift(0x9e37_79b9);
        let floor = Shape::cuboid(Vec3::new(100.0, 1.0, 100.0));
        let floor_pose = at(0.0, -1.0, 0.0);
        let pf = Poly::from_shape(&floor).unwrap();
        let mut worst = 0.0f32;
        let mut cases = 0;
        for h in 0..12 {
            let (rx, ry, rz) = (
                0.02 + 0.1 * next(),
                0.02 + 0.1 * next(),
                0.02 + 0.1 * next(),
            );
            let points: Vec<Vec3> = (0..300)
                .map(|_| {
                    let v = Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5).normalize();
                    Vec3::new(v.x * rx, v.y * ry, v.z * rz)
                })
                .collect();
            let hull = ConvexHull::from_points_reduced(&points, 64).unwrap();
            let shape = Shape::ConvexHull(Arc::new(hull.clone()));
            let ph = Poly::from_shape(&shape).unwrap();
            for k in 0..60 {
                let rot = Quat::from_scaled_axis(
                    Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5) * 6.0,
                );
                let lowest = hull
                    .vertices()
                    .iter()
                    .map(|v| (rot * *v).y)
                    .fold(f32::INFINITY, f32::min);
                let depth = 0.03 * (k as f32 / 59.0);
                let pose = Pose::new(Vec3::new(0.0, -lowest - depth, 0.0), rot);
                let mut m = ContactManifold::default();
                assert!(
                    collide_polys(&pf, &floor_pose, &ph, &pose, 0.02, &mut m),
                    "hull {h} pose {k}: no manifold {depth} m deep"
                );
                let deepest = m
                    .points()
                    .iter()
                    .map(|p| p.separation)
                    .fold(f32::INFINITY, f32::min);
                worst = worst.max((deepest + depth).abs());
                cases += 1;
            }
        }
        // The floor's face is the reference and clips nothing: the deepest manifold point is
        // the lowest vertex, to rounding (positions near 0.1 m, f32).
        assert!(
            worst < 1e-5,
            "deepest point off by {worst} m over {cases} poses"
        );
    }

    /// The pruned query (faces skipped by the deepest point so far, edge filter for overlapping
    /// pairs, skipped edge query for separated ones) gives exactly the manifold of the
    /// exhaustive one, over many poses of two 64-vertex
    /// hulls and a box, from 3 cm deep to 3 cm apart (within the 2 cm margin and beyond it).
    #[test]
    fn pruned_sat_matches_the_exhaustive_one() {
        // A deterministic point cloud on a squashed ellipsoid: a hull like a limb's.
        let mut next = xorshift(0x2545_f491);
        let mut cloud = |rx: f32, ry: f32, rz: f32| {
            let points: Vec<Vec3> = (0..200)
                .map(|_| {
                    let v = Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5).normalize();
                    Vec3::new(v.x * rx, v.y * ry, v.z * rz)
                })
                .collect();
            Shape::ConvexHull(Arc::new(
                ConvexHull::from_points_reduced(&points, 64).unwrap(),
            ))
        };
        let shapes = [
            cloud(0.12, 0.3, 0.1),
            cloud(0.2, 0.15, 0.25),
            Shape::cuboid(Vec3::new(0.3, 0.1, 0.2)),
        ];
        let (mut compared, mut overlapping, mut separated) = (0, 0, 0);
        for (i, a) in shapes.iter().enumerate() {
            for b in &shapes[i..] {
                let (pa, pb) = (Poly::from_shape(a).unwrap(), Poly::from_shape(b).unwrap());
                for k in 0..100 {
                    let axis = Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5).normalize();
                    let rot_a = Quat::from_scaled_axis(
                        Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5) * 3.0,
                    );
                    let rot_b = Quat::from_scaled_axis(
                        Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5) * 3.0,
                    );
                    // Slide B toward A along `axis` until they touch, then set the gap: from
                    // 3 cm deep to 3 cm apart.
                    let pose_a = Pose::new(Vec3::ZERO, rot_a);
                    let gap = -0.03 + 0.06 * (k as f32 / 99.0);
                    let mut lo = 0.0f32;
                    let mut hi = 2.0f32;
                    for _ in 0..26 {
                        let mid = 0.5 * (lo + hi);
                        let pose_b = Pose::new(axis * mid, rot_b);
                        let mut m = ContactManifold::default();
                        if collide_polys_with(
                            &pa, &pose_a, &pb, &pose_b, 0.0, &mut m, true, &mut None,
                        ) && m.points().iter().any(|p| p.separation < 0.0)
                        {
                            lo = mid;
                        } else {
                            hi = mid;
                        }
                    }
                    let pose_b = Pose::new(axis * (hi + gap), rot_b);
                    let margin = 0.02;
                    let mut fast = ContactManifold::default();
                    let mut full = ContactManifold::default();
                    let hit_fast = collide_polys_with(
                        &pa, &pose_a, &pb, &pose_b, margin, &mut fast, false, &mut None,
                    );
                    let hit_full = collide_polys_with(
                        &pa, &pose_a, &pb, &pose_b, margin, &mut full, true, &mut None,
                    );
                    assert_eq!(hit_fast, hit_full, "pair {i} pose {k}");
                    assert_eq!(fast, full, "pair {i} pose {k}: the manifolds differ");
                    compared += 1;
                    if gap < 0.0 {
                        overlapping += 1;
                    } else {
                        separated += 1;
                    }
                }
            }
        }
        assert!(compared == 600 && overlapping > 200 && separated > 200);
    }

    #[test]
    fn octahedron_vertex_and_face_on_box() {
        let r = 0.5;
        let depth = 0.01;
        let octa = Shape::ConvexHull(octahedron(r));
        let ground = cuboid(2.0, 0.5, 2.0);

        // Vertex down: one point under the vertex.
        let m = pair(
            &ground,
            &Pose::IDENTITY,
            &octa,
            &at(0.2, 0.5 + r - depth, 0.1),
            0.02,
        )
        .unwrap();
        assert_eq!(m.count, 1, "{m:?}");
        assert!((m.normal - Vec3::Y).length() < 1e-5);
        assert!((m.points[0].separation + depth).abs() < 1e-4);
        assert!((m.points[0].point - Vec3::new(0.2, 0.5 - 0.5 * depth, 0.1)).length() < 1e-4);

        // Face down: the (-,-,-) face turned to face -Y; its centre is r / sqrt 3 from the
        // hull's centre. Three points at the face's corners.
        let face_normal = Vec3::splat(-1.0).normalize();
        let rotation = Quat::from_rotation_arc(face_normal, Vec3::NEG_Y);
        let inradius = r / 3.0f32.sqrt();
        let pose = Pose::new(Vec3::new(0.0, 0.5 + inradius - depth, 0.0), rotation);
        let m = pair(&ground, &Pose::IDENTITY, &octa, &pose, 0.02).unwrap();
        assert_eq!(m.count, 3, "{m:?}");
        assert!((m.normal - Vec3::Y).length() < 1e-4);
        for p in m.points() {
            assert!((p.separation + depth).abs() < 1e-4, "{p:?}");
            // The corners are at the face's circumradius, twice the in-plane inradius.
            let radial = Vec3::new(p.point.x, 0.0, p.point.z).length();
            let circumradius = r * (2.0f32 / 3.0).sqrt();
            assert!((radial - circumradius).abs() < 1e-4, "{radial}");
        }

        // Same pose with the hull as A: the octahedron's face is the reference, the box top is
        // clipped to the triangle (corner points), normal from the hull down to the box.
        let m = pair(&octa, &pose, &ground, &Pose::IDENTITY, 0.02).unwrap();
        assert_eq!(m.count, 3, "{m:?}");
        assert!((m.normal - Vec3::NEG_Y).length() < 1e-4);
        for p in m.points() {
            assert!((p.separation + depth).abs() < 1e-4, "{p:?}");
            assert_eq!(p.id >> 28 & 3, KIND_CORNER);
        }
    }

    #[test]
    fn cuboid_hull_matches_box() {
        let depth = 0.01;
        let hull = Shape::ConvexHull(Arc::new(ConvexHull::cuboid(Vec3::splat(0.5))));
        let block = cuboid(0.5, 0.5, 0.5);
        let ground = cuboid(2.0, 0.5, 2.0);
        let pose = Pose::new(
            Vec3::new(0.3, 1.0 - depth, -0.1),
            Quat::from_rotation_y(0.3),
        );
        let m_box = pair(&ground, &Pose::IDENTITY, &block, &pose, 0.02).unwrap();
        let m_hull = pair(&ground, &Pose::IDENTITY, &hull, &pose, 0.02).unwrap();
        assert_eq!(m_box.count, 4);
        assert_eq!(m_hull.count, 4);
        assert!((m_box.normal - m_hull.normal).length() < 1e-5);
        for (p, q) in m_box.points().iter().zip(m_hull.points()) {
            assert_eq!(p.id, q.id);
            assert!((p.point - q.point).length() < 1e-5);
            assert!((p.separation - q.separation).abs() < 1e-5);
        }
    }

    #[test]
    fn separated_beyond_margin_gives_nothing() {
        let b = cuboid(0.5, 0.5, 0.5);
        assert!(pair(&b, &Pose::IDENTITY, &b, &at(0.0, 1.1, 0.0), 0.05).is_none());
        // Diagonally apart: face axes alone would not separate edge-on boxes.
        let lower = Pose::new(Vec3::ZERO, Quat::from_rotation_x(FRAC_PI_4));
        let upper = Pose::new(
            Vec3::new(0.0, SQRT_2 + 0.1, 0.0),
            Quat::from_rotation_z(FRAC_PI_4),
        );
        assert!(pair(&b, &lower, &b, &upper, 0.05).is_none());
        let mut m = ContactManifold::default();
        assert!(!polytope_plane(
            &b,
            &at(0.0, 0.6, 0.0),
            Vec3::Y,
            0.0,
            0.05,
            &mut m
        ));
    }

    #[test]
    fn speculative_points_report_the_gap() {
        let gap = 0.02;
        let b = cuboid(0.5, 0.5, 0.5);
        let m = pair(&b, &Pose::IDENTITY, &b, &at(0.1, 1.0 + gap, 0.0), 0.05).unwrap();
        assert_eq!(m.count, 4);
        assert!((m.normal - Vec3::Y).length() < 1e-5);
        for p in m.points() {
            assert!((p.separation - gap).abs() < 1e-5, "{p:?}");
            assert!((p.point.y - (0.5 + 0.5 * gap)).abs() < 1e-5);
        }
        // Edge-on speculative contact.
        let lower = Pose::new(Vec3::ZERO, Quat::from_rotation_x(FRAC_PI_4));
        let upper = Pose::new(
            Vec3::new(0.0, SQRT_2 + gap, 0.0),
            Quat::from_rotation_z(FRAC_PI_4),
        );
        let m = pair(&b, &lower, &b, &upper, 0.05).unwrap();
        assert_eq!(m.count, 1);
        assert!((m.points[0].separation - gap).abs() < 1e-4);
    }

    #[test]
    fn feature_ids_survive_small_motion() {
        let depth = 0.01;
        let b = cuboid(0.5, 0.5, 0.5);
        // Offset equal boxes: the patch mixes an incident vertex, a reference corner and two
        // edge crossings.
        let first = pair(&b, &Pose::IDENTITY, &b, &at(0.3, 1.0 - depth, 0.2), 0.02).unwrap();
        let moved = Pose::new(
            Vec3::new(0.302, 1.0 - depth - 0.001, 0.199),
            Quat::from_rotation_y(0.005),
        );
        let second = pair(&b, &Pose::IDENTITY, &b, &moved, 0.02).unwrap();
        assert_eq!(first.count, 4);
        assert_eq!(second.count, 4);
        assert_eq!(sorted_ids(&first), sorted_ids(&second));
        let kinds: Vec<u32> = first.points().iter().map(|p| p.id >> 28 & 3).collect();
        assert!(kinds.contains(&KIND_VERTEX) && kinds.contains(&KIND_CORNER));
        assert!(kinds.contains(&KIND_EDGE_SIDE));
        // The overlap rectangle x in [-0.2, 0.5], z in [-0.3, 0.5].
        for p in first.points() {
            let on_x = (p.point.x + 0.2).abs() < 1e-4 || (p.point.x - 0.5).abs() < 1e-4;
            let on_z = (p.point.z + 0.3).abs() < 1e-4 || (p.point.z - 0.5).abs() < 1e-4;
            assert!(on_x && on_z, "{p:?}");
        }

        // Swapping the roles gives a disjoint set of ids.
        let swapped = pair(&b, &at(0.3, 1.0 - depth, 0.2), &b, &Pose::IDENTITY, 0.02).unwrap();
        let (x, y) = (sorted_ids(&first), sorted_ids(&swapped));
        assert!(y.iter().all(|id| !x.contains(id)), "{x:?} {y:?}");

        // Edge-edge ids stay too.
        let lower = Pose::new(Vec3::ZERO, Quat::from_rotation_x(FRAC_PI_4));
        let upper = |dx: f32| {
            Pose::new(
                Vec3::new(dx, SQRT_2 - 0.01, 0.0),
                Quat::from_rotation_z(FRAC_PI_4 + dx),
            )
        };
        let e1 = pair(&b, &lower, &b, &upper(0.0), 0.05).unwrap();
        let e2 = pair(&b, &lower, &b, &upper(0.003), 0.05).unwrap();
        assert_eq!(e1.count, 1);
        assert_eq!(e1.points[0].id, e2.points[0].id);
    }

    #[test]
    fn deep_overlap_uses_minimum_penetration_axis() {
        let big = cuboid(1.0, 1.0, 1.0);
        let small = cuboid(0.5, 0.5, 0.5);
        // Penetrations: x 1.3, y 0.3, z 0.6.
        let m = pair(&big, &Pose::IDENTITY, &small, &at(0.2, 1.2, 0.9), 0.0).unwrap();
        assert!((m.normal - Vec3::Y).length() < 1e-5, "{m:?}");
        assert_eq!(m.count, 4);
        for p in m.points() {
            assert!((p.separation + 0.3).abs() < 1e-4, "{p:?}");
            assert!(p.point.z > 0.4 - 1e-4 && p.point.z < 1.0 + 1e-4);
        }
        // Centres almost together: penetrations x 1.95, y 1.4, z 2.0.
        let slab = cuboid(1.0, 0.5, 1.0);
        let m = pair(&big, &Pose::IDENTITY, &slab, &at(0.05, 0.1, 0.0), 0.0).unwrap();
        assert!((m.normal - Vec3::Y).length() < 1e-5, "{m:?}");
        for p in m.points() {
            assert!((p.separation + 1.4).abs() < 1e-4, "{p:?}");
        }
    }

    #[test]
    fn box_on_plane_gives_four_vertices() {
        let depth = 0.01;
        let b = cuboid(0.5, 0.5, 0.5);
        let mut m = ContactManifold::default();
        assert!(polytope_plane(
            &b,
            &at(1.0, 0.5 - depth, 2.0),
            Vec3::Y,
            0.0,
            0.02,
            &mut m
        ));
        assert_eq!(m.count, 4);
        assert!((m.normal - Vec3::NEG_Y).length() < 1e-6);
        for p in m.points() {
            assert!((p.separation + depth).abs() < 1e-5);
            assert!((p.point.y + 0.5 * depth).abs() < 1e-5);
        }
        // Bottom vertices: y bit clear.
        assert_eq!(sorted_ids(&m), vec![0, 1, 4, 5]);

        // Through `collide`, plane first: normal from the plane to the box. The plane is
        // lifted 1 m and tilted 0.3 rad about Z, the box tilted with it.
        let tilt = Quat::from_rotation_z(0.3);
        let plane_pose = Pose::new(Vec3::new(0.0, 1.0, 0.0), tilt);
        let up = tilt * Vec3::Y;
        let box_pose = Pose::new(plane_pose.position + up * (0.5 - depth), tilt);
        let mut out = Vec::new();
        let count = super::super::collide(
            &Shape::plane(Vec3::Y),
            &plane_pose,
            &b,
            &box_pose,
            0.02,
            &mut out,
        );
        assert_eq!(count, 1);
        assert!((out[0].normal - up).length() < 1e-5, "{:?}", out[0]);
        assert_eq!(out[0].count, 4);
        for p in out[0].points() {
            assert!((p.separation + depth).abs() < 1e-4, "{p:?}");
            let height = (p.point - plane_pose.position).dot(up);
            assert!((height + 0.5 * depth).abs() < 1e-4);
        }

        // Tilted box: one corner down.
        let tilted = Pose::new(
            Vec3::new(0.0, 0.5 * 3.0f32.sqrt() - depth, 0.0),
            Quat::from_rotation_arc(Vec3::splat(-1.0).normalize(), Vec3::NEG_Y),
        );
        assert!(polytope_plane(&b, &tilted, Vec3::Y, 0.0, 0.02, &mut m));
        assert_eq!(m.count, 1);
        assert!((m.points[0].separation + depth).abs() < 1e-4);
        assert_eq!(m.points[0].id, 0);
    }

    #[test]
    fn box_against_triangles() {
        let depth = 0.01;
        let b = cuboid(0.5, 0.5, 0.5);
        let tri = [
            Vec3::new(-2.0, 0.0, -2.0),
            Vec3::new(0.0, 0.0, 3.0),
            Vec3::new(2.0, 0.0, -2.0),
        ];
        // Flat on the triangle, from above and (two-sided) from below.
        let mut m = ContactManifold::default();
        assert!(polytope_triangle(
            &b,
            &at(0.0, 0.5 - depth, 0.0),
            tri,
            0.02,
            &mut m
        ));
        assert_eq!(m.count, 4);
        assert!((m.normal - Vec3::NEG_Y).length() < 1e-5);
        for p in m.points() {
            assert!((p.separation + depth).abs() < 1e-5);
        }
        assert!(polytope_triangle(
            &b,
            &at(0.0, -0.5 + depth, 0.0),
            tri,
            0.02,
            &mut m
        ));
        assert_eq!(m.count, 4);
        assert!((m.normal - Vec3::Y).length() < 1e-5);

        // Box rolled 45 degrees about Z, resting on its edge x = 0.2, z in [1.8, 2.8], which
        // pokes out through the triangle's side z = 3 - 2.5 x (at z = 2.5): the triangle is
        // the reference face and the edge is clipped by that side.
        let pose = Pose::new(
            Vec3::new(0.2, 0.5 * SQRT_2 - depth, 2.3),
            Quat::from_rotation_z(FRAC_PI_4),
        );
        assert!(polytope_triangle(&b, &pose, tri, 0.02, &mut m));
        assert_eq!(m.count, 2, "{m:?}");
        assert!((m.normal - Vec3::NEG_Y).length() < 1e-4);
        let mut zs: Vec<f32> = m.points().iter().map(|p| p.point.z).collect();
        zs.sort_by(f32::total_cmp);
        assert!(
            (zs[0] - 1.8).abs() < 1e-4 && (zs[1] - 2.5).abs() < 1e-4,
            "{zs:?}"
        );
        assert!(m.points().iter().all(|p| (p.point.x - 0.2).abs() < 1e-4));
        for p in m.points() {
            assert!((p.separation + depth).abs() < 1e-4);
            assert!(p.id & REFERENCE_IS_B != 0);
        }

        // Edge against edge: a vertical triangle in x = 0 with its top side along Z at y = 0,
        // and the box rolled about X so its bottom edge runs along X.
        let wall = [
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(0.0, -1.0, 0.0),
        ];
        let pose = Pose::new(
            Vec3::new(0.0, FRAC_1_SQRT_2 - depth, 0.0),
            Quat::from_rotation_x(FRAC_PI_4),
        );
        assert!(polytope_triangle(&b, &pose, wall, 0.02, &mut m));
        assert_eq!(m.count, 1, "{m:?}");
        assert!((m.normal - Vec3::NEG_Y).length() < 1e-4, "{m:?}");
        assert!((m.points[0].separation + depth).abs() < 1e-4);
        assert!((m.points[0].point - Vec3::new(0.0, -0.5 * depth, 0.0)).length() < 1e-4);

        // Clear of the triangle.
        assert!(!polytope_triangle(
            &b,
            &at(0.0, 0.6, 0.0),
            tri,
            0.05,
            &mut m
        ));
    }

    #[test]
    fn bad_input_gives_nothing() {
        let b = cuboid(0.5, 0.5, 0.5);
        let nan = at(f32::NAN, 0.0, 0.0);
        let mut m = ContactManifold::default();
        assert!(!polytope_polytope(
            &b,
            &nan,
            &b,
            &Pose::IDENTITY,
            0.1,
            &mut m
        ));
        assert!(!polytope_plane(
            &b,
            &Pose::IDENTITY,
            Vec3::ZERO,
            0.0,
            0.1,
            &mut m
        ));
        let flat = [Vec3::ZERO, Vec3::X, Vec3::X * 2.0];
        assert!(!polytope_triangle(&b, &Pose::IDENTITY, flat, 0.1, &mut m));
        assert!(!polytope_polytope(
            &Shape::sphere(1.0),
            &Pose::IDENTITY,
            &b,
            &Pose::IDENTITY,
            0.1,
            &mut m
        ));
        assert_eq!(m.count, 0);
    }

    #[test]
    fn big_faces_are_decimated_not_dropped() {
        // A 100-sided prism: its cap has more vertices than the clip buffer holds.
        let sides = 100u32;
        let mut vertices = Vec::new();
        for k in 0..sides {
            let t = k as f32 / sides as f32 * std::f32::consts::TAU;
            vertices.push(Vec3::new(t.cos() * 0.5, -0.25, t.sin() * 0.5));
            vertices.push(Vec3::new(t.cos() * 0.5, 0.25, t.sin() * 0.5));
        }
        let bottom: Vec<u32> = (0..sides).map(|k| 2 * k).collect();
        let top: Vec<u32> = (0..sides).rev().map(|k| 2 * k + 1).collect();
        let quads: Vec<[u32; 4]> = (0..sides)
            .map(|k| {
                let n = (k + 1) % sides;
                [2 * k, 2 * k + 1, 2 * n + 1, 2 * n]
            })
            .collect();
        let mut loops: Vec<&[u32]> = vec![&bottom, &top];
        loops.extend(quads.iter().map(|q| &q[..]));
        let prism = Shape::ConvexHull(Arc::new(
            ConvexHull::from_face_loops(vertices, &loops).unwrap(),
        ));
        let ground = cuboid(2.0, 0.5, 2.0);
        let m = pair(
            &ground,
            &Pose::IDENTITY,
            &prism,
            &at(0.0, 0.75 - 0.01, 0.0),
            0.02,
        )
        .unwrap();
        assert_eq!(m.count, 4, "{m:?}");
        for p in m.points() {
            assert!((p.separation + 0.01).abs() < 1e-4);
            let radial = Vec3::new(p.point.x, 0.0, p.point.z).length();
            assert!((radial - 0.5).abs() < 1e-3, "{radial}");
        }
    }

    /// Deterministic pseudo-random numbers in [-1, 1) (64-bit LCG).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f32 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 40) as f32 / (1u64 << 23) as f32) - 1.0
        }
        fn vec(&mut self) -> Vec3 {
            Vec3::new(self.next(), self.next(), self.next())
        }
        fn rotation(&mut self) -> Quat {
            Quat::from_scaled_axis(self.vec() * 3.0)
        }
    }

    /// World vertices of a shape (box corners or hull vertices).
    fn world_vertices(shape: &Shape, pose: &Pose) -> Vec<Vec3> {
        let poly = Poly::from_shape(shape).unwrap();
        (0..poly.vertex_count())
            .map(|i| pose.transform_point(poly.vertex(i as u32)))
            .collect()
    }

    /// World face normals and edge directions of a shape.
    fn world_directions(shape: &Shape, pose: &Pose) -> (Vec<Vec3>, Vec<Vec3>) {
        let poly = Poly::from_shape(shape).unwrap();
        let faces = (0..poly.face_count())
            .map(|f| pose.transform_vector(poly.face_normal(f)))
            .collect();
        let edges = (0..poly.edge_count())
            .map(|e| {
                let (p, _) = poly.solid_edge(e);
                pose.transform_vector(p[1] - p[0])
            })
            .collect();
        (faces, edges)
    }

    /// Signed gap between point sets along `axis`: min over B minus max over A.
    fn gap_along(axis: Vec3, a: &[Vec3], b: &[Vec3]) -> f32 {
        let max_a = a.iter().map(|p| p.dot(axis)).fold(f32::MIN, f32::max);
        let min_b = b.iter().map(|p| p.dot(axis)).fold(f32::MAX, f32::min);
        min_b - max_a
    }

    #[test]
    fn random_overlaps_pick_the_shallowest_axis() {
        // Brute force over every candidate axis (all face normals and all edge pairs, both
        // signs, no Gauss-map pruning): for overlapping convex shapes its best gap is minus
        // the penetration depth, which the pruned query must reach up to its hysteresis.
        let mut rng = Lcg(12345);
        let shapes = [
            cuboid(0.5, 0.3, 0.8),
            cuboid(0.2, 0.6, 0.4),
            Shape::ConvexHull(octahedron(0.6)),
            Shape::ConvexHull(Arc::new(ConvexHull::cuboid(Vec3::new(0.4, 0.4, 0.2)))),
        ];
        let mut tested = 0;
        for trial in 0..400 {
            let a = &shapes[trial % shapes.len()];
            let b = &shapes[(trial / shapes.len()) % shapes.len()];
            let pa = Pose::new(rng.vec(), rng.rotation());
            let pb = Pose::new(pa.position + rng.vec() * 0.8, rng.rotation());
            let (va, vb) = (world_vertices(a, &pa), world_vertices(b, &pb));
            let (fa, ea) = world_directions(a, &pa);
            let (fb, eb) = world_directions(b, &pb);
            let mut axes: Vec<Vec3> = fa.iter().chain(&fb).copied().collect();
            for x in &ea {
                for y in &eb {
                    if let Some(n) = x.cross(*y).try_normalize() {
                        axes.push(n);
                    }
                }
            }
            let best = axes
                .iter()
                .flat_map(|&n| [n, -n])
                .map(|n| gap_along(n, &va, &vb))
                .fold(f32::MIN, f32::max);
            let m = pair(a, &pa, b, &pb, 0.0);
            if best > 0.0 {
                // Separated along some axis: SAT must agree there is no overlap at margin 0.
                assert!(m.is_none(), "trial {trial}: {m:?} but gap {best}");
                continue;
            }
            if best > -1e-3 {
                continue; // grazing; the clipped patch may legitimately be empty
            }
            let m = m.unwrap_or_else(|| panic!("trial {trial}: no manifold, depth {best}"));
            tested += 1;
            assert!((m.normal.length() - 1.0).abs() < 1e-4);
            let along = gap_along(m.normal, &va, &vb);
            let slack = AXIS_REL_TOLERANCE * best.abs() + AXIS_ABS_TOLERANCE + 1e-4;
            assert!(
                along >= best - slack,
                "trial {trial}: normal gap {along}, best {best}, {m:?}"
            );
            assert!((1..=4).contains(&m.count));
            for p in m.points() {
                assert!(p.point.is_finite() && p.separation.is_finite());
                // No point deeper than the penetration along the chosen normal.
                assert!(
                    p.separation >= along - 1e-3,
                    "trial {trial}: {p:?} vs {along}"
                );
                assert!(p.separation < 1e-4);
            }
            let ids = sorted_ids(&m);
            assert!(
                ids.windows(2).all(|w| w[0] != w[1]),
                "trial {trial}: {ids:?}"
            );
        }
        assert!(tested > 100, "only {tested} overlapping trials");
    }

    #[test]
    fn random_triangle_overlaps_pick_the_shallowest_axis() {
        let mut rng = Lcg(777);
        let shapes = [cuboid(0.5, 0.3, 0.8), Shape::ConvexHull(octahedron(0.6))];
        let mut tested = 0;
        for trial in 0..400 {
            let a = &shapes[trial % shapes.len()];
            let pa = Pose::new(rng.vec() * 0.3, rng.rotation());
            let tri = [rng.vec(), rng.vec(), rng.vec()];
            let Some(tri_normal) = (tri[1] - tri[0]).cross(tri[2] - tri[0]).try_normalize() else {
                continue;
            };
            let va = world_vertices(a, &pa);
            let (fa, ea) = world_directions(a, &pa);
            let mut axes: Vec<Vec3> = fa.clone();
            axes.push(tri_normal);
            for x in &ea {
                for k in 0..3 {
                    if let Some(n) = x.cross(tri[(k + 1) % 3] - tri[k]).try_normalize() {
                        axes.push(n);
                    }
                }
            }
            let best = axes
                .iter()
                .flat_map(|&n| [n, -n])
                .map(|n| gap_along(n, &va, &tri))
                .fold(f32::MIN, f32::max);
            let mut m = ContactManifold::default();
            let hit = polytope_triangle(a, &pa, tri, 0.0, &mut m);
            if best > 0.0 {
                assert!(!hit, "trial {trial}: {m:?} but gap {best}");
                continue;
            }
            if best > -1e-3 {
                continue;
            }
            assert!(hit, "trial {trial}: no manifold, depth {best}");
            tested += 1;
            let along = gap_along(m.normal, &va, &tri);
            let slack = AXIS_REL_TOLERANCE * best.abs() + AXIS_ABS_TOLERANCE + 1e-4;
            assert!(
                along >= best - slack,
                "trial {trial}: normal gap {along}, best {best}, {m:?}"
            );
            for p in m.points() {
                assert!(
                    p.separation >= along - 1e-3,
                    "trial {trial}: {p:?} vs {along}"
                );
                assert!(p.separation < 1e-4);
            }
        }
        assert!(tested > 100, "only {tested} overlapping trials");
    }
}
