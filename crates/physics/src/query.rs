//! Scene queries: ray casts against single shapes and against the colliders of a world, the
//! colliders whose boxes overlap a box, and the screen ray the viewer uses to pick a body.
//!
//! [`ray_cast_shape`] tests one shape at a pose. [`SceneQuery`] gathers the colliders of a
//! [`hecs::World`] (entities with a [`Collider`] and a [`Pose`]) into a [`BroadPhase`] of
//! their world boxes; planes are unbounded, so they are kept in a separate list and tested
//! one by one. Results are deterministic: ties go to the smaller entity id
//! ([`hecs::Entity::to_bits`]) and lists come sorted by it.
//!
//! **Rays starting inside a solid** (sphere, capsule, cuboid, convex hull, or below a
//! plane's surface) hit it at `toi = 0` with normal `-dir`. Triangle meshes are surfaces,
//! not solids: they are only hit where the ray crosses a triangle.

use glam::{Mat4, Vec2, Vec3, Vec4};

use crate::broadphase::{BroadPhase, BroadPhaseSettings, UpdateStrategy};
use crate::collider::{Collider, CollisionFilter};
use crate::components::RigidBody;
use crate::error::PhysicsError;
use crate::math::Pose;
use crate::shape::{Aabb, Shape};

/// A half-line `origin + t * dir`, `t >= 0`; `dir` is unit length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Start point, world frame (m).
    pub origin: Vec3,
    /// Unit direction, world frame.
    pub dir: Vec3,
}

impl Ray {
    /// A ray with `dir` normalised here. A direction that cannot be normalised (zero, not
    /// finite) is kept as given, and the queries refuse the ray with a typed error rather
    /// than cast it somewhere else.
    pub fn new(origin: Vec3, dir: Vec3) -> Self {
        Self {
            origin,
            dir: dir.try_normalize().unwrap_or(dir),
        }
    }

    /// The point at distance `t` (m).
    pub fn point_at(&self, t: f32) -> Vec3 {
        self.origin + t * self.dir
    }

    /// The ray under a point of the screen: `ndc` in normalised device coordinates (x right,
    /// y up, both in `[-1, 1]`), `inv_view_proj` the inverse of `projection * view` with the
    /// `[0, 1]` depth range of wgpu (for example glam's
    /// `camera::rh::proj::directx::perspective` or `perspective_infinite`: near plane at depth
    /// 0; an infinite far plane is fine, reversed depth is not). The ray starts on the near plane and points away from the
    /// camera. For a singular or non-finite matrix it falls back to the ray from the origin
    /// along `-Z`; use [`try_from_screen`](Self::try_from_screen) to detect that.
    pub fn from_screen(inv_view_proj: Mat4, ndc: Vec2) -> Ray {
        Self::try_from_screen(inv_view_proj, ndc).unwrap_or(Ray {
            origin: Vec3::ZERO,
            dir: Vec3::NEG_Z,
        })
    }

    /// Like [`from_screen`](Self::from_screen), `None` if the matrix does not give a
    /// finite ray.
    pub fn try_from_screen(inv_view_proj: Mat4, ndc: Vec2) -> Option<Ray> {
        // Depth 0.5 rather than 1: an infinite far plane puts depth 1 at w = 0.
        let unproject = |depth: f32| {
            let p: Vec4 = inv_view_proj * Vec4::new(ndc.x, ndc.y, depth, 1.0);
            let w = p.w;
            (w.abs() > f32::MIN_POSITIVE).then(|| p.truncate() / w)
        };
        let near = unproject(0.0)?;
        let further = unproject(0.5)?;
        let dir = (further - near).try_normalize()?;
        near.is_finite().then_some(Ray { origin: near, dir })
    }
}

/// Where a ray hits one shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShapeRayHit {
    /// Distance along the ray (m).
    pub toi: f32,
    /// Unit surface normal at the hit, world frame, facing the ray's side (`-dir` when the
    /// ray starts inside a solid).
    pub normal: Vec3,
}

/// The first hit of `ray` with `shape` placed at `pose` (the collider's world pose), within
/// `0 <= toi <= max_toi`. See the module docs for rays starting inside. `ray.dir` is
/// normalised here. `None` on a miss, for a non-finite ray or pose, a negative or NaN
/// `max_toi`, or a shape with non-finite or negative sizes.
pub fn ray_cast_shape(shape: &Shape, pose: &Pose, ray: &Ray, max_toi: f32) -> Option<ShapeRayHit> {
    let dir = ray.dir.try_normalize()?;
    if !(ray.origin.is_finite() && pose.is_finite() && max_toi >= 0.0) {
        return None;
    }
    // Rotation preserves length, so local distances are world distances.
    let o = pose.inverse_transform_point(ray.origin);
    let d = pose.inverse_transform_vector(dir);
    let (toi, local_normal) = match shape {
        Shape::Sphere { radius } => ray_sphere(o, d, Vec3::ZERO, *radius, max_toi)?,
        Shape::Capsule {
            half_height,
            radius,
        } => ray_capsule(o, d, *half_height, *radius, max_toi)?,
        Shape::Cuboid { half_extents } => {
            let h = *half_extents;
            if !(h.is_finite() && h.cmpge(Vec3::ZERO).all()) {
                return None;
            }
            let planes = [
                (Vec3::X, h.x),
                (Vec3::NEG_X, h.x),
                (Vec3::Y, h.y),
                (Vec3::NEG_Y, h.y),
                (Vec3::Z, h.z),
                (Vec3::NEG_Z, h.z),
            ];
            ray_planes(o, d, planes.into_iter(), max_toi)?
        }
        Shape::ConvexHull(hull) => ray_planes(
            o,
            d,
            hull.faces().iter().map(|f| (f.normal, f.distance)),
            max_toi,
        )?,
        Shape::Plane { normal } => ray_half_space(o, d, *normal, max_toi)?,
        Shape::TriMesh(mesh) => {
            let (t, _, n) = mesh.ray_cast(o, d, max_toi)?;
            (t, n)
        }
    };
    let normal = pose.transform_vector(local_normal).try_normalize()?;
    (toi.is_finite() && toi >= 0.0 && toi <= max_toi).then_some(ShapeRayHit { toi, normal })
}

/// Entry of the ray into the ball at `center`; `(0, -d)` if it starts inside.
fn ray_sphere(o: Vec3, d: Vec3, center: Vec3, radius: f32, max_toi: f32) -> Option<(f32, Vec3)> {
    if !(radius >= 0.0 && radius.is_finite()) {
        return None;
    }
    let m = o - center;
    let c = m.length_squared() - radius * radius;
    if c <= 0.0 {
        return Some((0.0, -d));
    }
    let b = m.dot(d);
    if b > 0.0 {
        return None; // outside and moving away
    }
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    let t = -b - disc.sqrt();
    if !(t <= max_toi) {
        return None;
    }
    let t = t.max(0.0);
    let n = (m + t * d).try_normalize().unwrap_or(-d);
    Some((t, n))
}

/// Entry of the ray into the capsule around the Y segment `[-h, h]`.
fn ray_capsule(o: Vec3, d: Vec3, h: f32, r: f32, max_toi: f32) -> Option<(f32, Vec3)> {
    if !(h >= 0.0 && h.is_finite() && r >= 0.0 && r.is_finite()) {
        return None;
    }
    let closest_on_axis = |p: Vec3| Vec3::new(0.0, p.y.clamp(-h, h), 0.0);
    if (o - closest_on_axis(o)).length_squared() <= r * r {
        return Some((0.0, -d));
    }
    // The capsule is the union of the lateral cylinder and the two end balls: the entry into
    // the union is the earliest entry into any of them.
    let mut best: Option<f32> = None;
    let mut consider = |t: f32| {
        if t >= 0.0 && t <= max_toi && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    };
    let a = d.x * d.x + d.z * d.z;
    if a > f32::EPSILON * f32::EPSILON {
        let b = o.x * d.x + o.z * d.z;
        let c = o.x * o.x + o.z * o.z - r * r;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let t = (-b - disc.sqrt()) / a;
            if (o.y + t * d.y).abs() <= h {
                consider(t);
            }
        }
    }
    for cy in [-h, h] {
        if let Some((t, _)) = ray_sphere(o, d, Vec3::new(0.0, cy, 0.0), r, max_toi) {
            consider(t);
        }
    }
    let t = best?;
    let p = o + t * d;
    let n = (p - closest_on_axis(p)).try_normalize().unwrap_or(-d);
    Some((t, n))
}

/// Clips the ray against the planes `dot(n, x) <= dist` (a convex polytope, outward unit
/// normals): the entry distance and the normal of the plane entered last; `(0, -d)` if the
/// origin is inside all of them.
fn ray_planes(
    o: Vec3,
    d: Vec3,
    planes: impl Iterator<Item = (Vec3, f32)>,
    max_toi: f32,
) -> Option<(f32, Vec3)> {
    let mut t_enter = 0.0f32;
    let mut t_exit = max_toi;
    let mut enter_normal: Option<Vec3> = None;
    for (n, dist) in planes {
        let height = n.dot(o) - dist; // > 0: outside this plane
        let speed = n.dot(d);
        if speed == 0.0 {
            if height > 0.0 {
                return None;
            }
            continue;
        }
        let t = -height / speed;
        if speed < 0.0 {
            // Entering this plane; only planes still ahead (origin outside) constrain.
            if height > 0.0 && (t > t_enter || enter_normal.is_none()) {
                t_enter = t_enter.max(t);
                enter_normal = Some(n);
            }
        } else if t < t_exit {
            t_exit = t;
        }
        if !(t_enter <= t_exit) {
            return None;
        }
    }
    Some((t_enter, enter_normal.unwrap_or(-d)))
}

/// The half-space `dot(n, x) <= 0`.
fn ray_half_space(o: Vec3, d: Vec3, n: Vec3, max_toi: f32) -> Option<(f32, Vec3)> {
    let n = n.try_normalize()?;
    let height = n.dot(o);
    if height <= 0.0 {
        return Some((0.0, -d));
    }
    let speed = n.dot(d);
    if !(speed < 0.0) {
        return None;
    }
    let t = -height / speed;
    (t <= max_toi).then_some((t, n))
}

/// Which colliders a scene query sees.
#[derive(Clone, Debug, PartialEq)]
pub struct QueryFilter {
    /// Groups the query belongs to (a collider is seen only if its mask shares a bit).
    pub groups: u32,
    /// Groups the query sees (a collider is seen only if its groups share a bit).
    pub mask: u32,
    /// Entities never reported (for example the body casting the ray).
    pub exclude: Vec<hecs::Entity>,
    /// Only colliders on dynamic bodies.
    pub only_dynamic: bool,
}

impl Default for QueryFilter {
    fn default() -> Self {
        Self {
            groups: u32::MAX,
            mask: u32::MAX,
            exclude: Vec::new(),
            only_dynamic: false,
        }
    }
}

impl QueryFilter {
    /// Sees every collider whose own filter has a non-zero mask and groups.
    pub fn new() -> Self {
        Self::default()
    }

    /// Builder: the query's groups and mask, with [`CollisionFilter`] semantics.
    pub fn with_groups(mut self, groups: u32, mask: u32) -> Self {
        self.groups = groups;
        self.mask = mask;
        self
    }

    /// Builder: never report `entity`.
    pub fn excluding(mut self, entity: hecs::Entity) -> Self {
        self.exclude.push(entity);
        self
    }

    /// Builder: only colliders on dynamic bodies.
    pub fn only_dynamic(mut self) -> Self {
        self.only_dynamic = true;
        self
    }

    /// True when this filter lets the query see `collider` on `entity` (with its rigid body,
    /// if it has one; a collider without a body is not dynamic).
    pub fn accepts(
        &self,
        entity: hecs::Entity,
        collider: &Collider,
        body: Option<&RigidBody>,
    ) -> bool {
        let me = CollisionFilter {
            groups: self.groups,
            mask: self.mask,
        };
        me.allows(&collider.filter)
            && !self.exclude.contains(&entity)
            && (!self.only_dynamic || body.is_some_and(|b| b.is_dynamic()))
    }
}

/// Where a scene ray cast hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    /// The entity of the collider hit.
    pub entity: hecs::Entity,
    /// Distance along the ray (m).
    pub toi: f32,
    /// The hit point, world frame (m).
    pub point: Vec3,
    /// Unit surface normal, world frame (see [`ShapeRayHit::normal`]).
    pub normal: Vec3,
}

/// Ray casts and box queries over the colliders of a world.
///
/// Built from the world with [`new`](Self::new) and refreshed with [`update`](Self::update)
/// after bodies moved, were added or removed; the queries read the world again for exact
/// shape tests, so pass the same world. A collider entity without a [`Pose`] is ignored.
#[derive(Clone, Debug, Default)]
pub struct SceneQuery {
    broadphase: BroadPhase,
    /// Proxy id -> entity, sorted by entity bits.
    entities: Vec<hecs::Entity>,
    /// Plane colliders (unbounded, outside the broadphase), sorted by entity bits.
    planes: Vec<hecs::Entity>,
    /// Proxy id -> world box at the last update.
    boxes: Vec<Aabb>,
    /// Scratch for gathering.
    gathered: Vec<(hecs::Entity, Aabb)>,
    gathered_planes: Vec<hecs::Entity>,
}

type ColliderView<'a> = hecs::ViewBorrow<'a, (&'a Collider, &'a Pose, Option<&'a RigidBody>)>;

impl SceneQuery {
    /// Gathers the colliders of `world`.
    pub fn new(world: &hecs::World) -> Self {
        let mut q = Self {
            broadphase: BroadPhase::new(BroadPhaseSettings::default()),
            ..Default::default()
        };
        q.update(world);
        q
    }

    /// Refreshes colliders and their world boxes from `world`. Allocates only when the
    /// number of colliders grows.
    pub fn update(&mut self, world: &hecs::World) {
        self.gathered.clear();
        self.gathered_planes.clear();
        for (entity, collider, pose) in world.query::<(hecs::Entity, &Collider, &Pose)>().iter() {
            let world_pose = collider.world_pose(pose);
            match collider.shape.local_aabb() {
                Some(local) => self.gathered.push((entity, local.transformed(&world_pose))),
                None => self.gathered_planes.push(entity),
            }
        }
        self.gathered.sort_unstable_by_key(|(e, _)| e.to_bits());
        self.gathered_planes.sort_unstable_by_key(|e| e.to_bits());
        let same_set = self.entities.len() == self.gathered.len()
            && self
                .entities
                .iter()
                .zip(&self.gathered)
                .all(|(a, (b, _))| a == b);
        if !same_set {
            // Proxy ids now name other colliders: their enlarged boxes are meaningless.
            self.broadphase.invalidate();
            self.entities.clear();
            self.entities.extend(self.gathered.iter().map(|(e, _)| *e));
        }
        self.boxes.clear();
        self.boxes.extend(self.gathered.iter().map(|(_, b)| *b));
        std::mem::swap(&mut self.planes, &mut self.gathered_planes);
        self.broadphase.update(&self.boxes, UpdateStrategy::Refit);
    }

    /// Number of colliders gathered (planes included).
    pub fn len(&self) -> usize {
        self.entities.len() + self.planes.len()
    }

    /// True when no collider was gathered.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The broadphase over the bounded colliders (proxy `i` is the `i`-th of them in entity
    /// order).
    pub fn broadphase(&self) -> &BroadPhase {
        &self.broadphase
    }

    /// The closest collider hit by `ray` within `max_toi` that `filter` accepts (`None`: no
    /// hit); ties go to the smaller entity id. The body under a screen point is
    /// `ray_cast(world, &Ray::from_screen(inv_view_proj, ndc), f32::INFINITY, &filter)`.
    /// Errors ([`PhysicsError::InvalidQuery`]): a non-finite origin, a zero or non-finite
    /// direction, a negative or NaN `max_toi` (infinity is allowed).
    pub fn ray_cast(
        &self,
        world: &hecs::World,
        ray: &Ray,
        max_toi: f32,
        filter: &QueryFilter,
    ) -> Result<Option<RayHit>, PhysicsError> {
        let dir = ray.dir.try_normalize();
        let (Some(dir), true, true) = (dir, ray.origin.is_finite(), max_toi >= 0.0) else {
            return Err(PhysicsError::InvalidQuery(format!(
                "ray from {} along {} up to {max_toi}: origin and direction must be finite, the \
                 direction non-zero, the distance >= 0",
                ray.origin, ray.dir
            )));
        };
        let ray = Ray {
            origin: ray.origin,
            dir,
        };
        let view: ColliderView<'_> = world.view();
        let cast = |entity: hecs::Entity, max: f32| -> Option<ShapeRayHit> {
            let (collider, pose, body) = view.get(entity)?;
            if !filter.accepts(entity, collider, body) {
                return None;
            }
            ray_cast_shape(&collider.shape, &collider.world_pose(pose), &ray, max)
        };
        // The broadphase picks the closest proxy (ties to the smaller id = smaller entity);
        // its hit is recomputed once for the normal.
        let mut best: Option<(hecs::Entity, ShapeRayHit)> = self
            .broadphase
            .ray_cast(ray.origin, ray.dir, max_toi, |proxy, max| {
                cast(self.entities[proxy as usize], max).map(|h| h.toi)
            })
            .and_then(|(proxy, toi)| {
                let entity = self.entities[proxy as usize];
                cast(entity, toi).map(|h| (entity, h))
            });
        for &entity in &self.planes {
            let max = best.map_or(max_toi, |(_, b)| b.toi);
            if let Some(hit) = cast(entity, max) {
                let better = match best {
                    None => true,
                    Some((be, b)) => {
                        hit.toi < b.toi || (hit.toi == b.toi && entity.to_bits() < be.to_bits())
                    }
                };
                if better {
                    best = Some((entity, hit));
                }
            }
        }
        Ok(best.map(|(entity, h)| RayHit {
            entity,
            toi: h.toi,
            point: ray.point_at(h.toi),
            normal: h.normal,
        }))
    }

    /// Pushes onto `out` (not cleared) the entities whose collider's world box overlaps
    /// `aabb` (touching counts), that `filter` accepts, sorted by entity id. Boxes are those
    /// of the colliders' current poses in `world`; planes are reported when their half-space
    /// reaches into the box. Errors ([`PhysicsError::InvalidQuery`], `out` untouched): a box
    /// that is not finite or whose min exceeds its max.
    pub fn bodies_in_aabb(
        &self,
        world: &hecs::World,
        aabb: &Aabb,
        filter: &QueryFilter,
        out: &mut Vec<hecs::Entity>,
    ) -> Result<(), PhysicsError> {
        if !(aabb.min.is_finite() && aabb.max.is_finite() && aabb.min.cmple(aabb.max).all()) {
            return Err(PhysicsError::InvalidQuery(format!(
                "box {}..{}: must be finite with min <= max",
                aabb.min, aabb.max
            )));
        }
        let start = out.len();
        let view: ColliderView<'_> = world.view();
        // Candidates come from the last update's boxes; the exact test uses today's poses.
        let mut proxies = Vec::new();
        self.broadphase.query_aabb(aabb, &mut proxies);
        for p in proxies {
            let entity = self.entities[p as usize];
            let Some((collider, pose, body)) = view.get(entity) else {
                continue;
            };
            let world_box = collider.shape.world_aabb(&collider.world_pose(pose));
            if world_box.overlaps(aabb) && filter.accepts(entity, collider, body) {
                out.push(entity);
            }
        }
        for &entity in &self.planes {
            let Some((collider, pose, body)) = view.get(entity) else {
                continue;
            };
            let Shape::Plane { normal } = collider.shape else {
                continue;
            };
            let world_pose = collider.world_pose(pose);
            let n = world_pose.transform_vector(normal);
            // Deepest corner of the box along -n: inside the half-space if below the surface.
            let corner = Vec3::select(n.cmpgt(Vec3::ZERO), aabb.min, aabb.max);
            let reaches = n.dot(corner - world_pose.position) <= 0.0;
            if reaches && filter.accepts(entity, collider, body) {
                out.push(entity);
            }
        }
        out[start..].sort_unstable_by_key(|e| e.to_bits());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shape::{ConvexHull, TriMesh};
    use glam::Quat;
    use std::sync::Arc;

    const TOL: f32 = 1e-4;

    fn hit(shape: &Shape, pose: Pose, origin: Vec3, dir: Vec3) -> Option<ShapeRayHit> {
        ray_cast_shape(shape, &pose, &Ray::new(origin, dir), 100.0)
    }

    fn assert_hit(h: Option<ShapeRayHit>, toi: f32, normal: Vec3) {
        let h = h.expect("expected a hit");
        assert!((h.toi - toi).abs() < TOL, "toi {} vs {toi}", h.toi);
        assert!(
            (h.normal - normal).length() < TOL,
            "normal {} vs {normal}",
            h.normal
        );
    }

    #[test]
    fn sphere_hits_misses_and_inside() {
        let s = Shape::sphere(0.5);
        let pose = Pose::from_translation(Vec3::new(3.0, 1.0, 0.0));
        assert_hit(
            hit(&s, pose, Vec3::new(0.0, 1.0, 0.0), Vec3::X),
            2.5,
            -Vec3::X,
        );
        // Off-centre: ray at height y = 1.3 (0.3 off) enters at x = 3 - sqrt(0.25 - 0.09) = 2.6.
        let h = hit(&s, pose, Vec3::new(0.0, 1.3, 0.0), Vec3::X);
        assert_hit(h, 2.6, Vec3::new(-0.4, 0.3, 0.0) / 0.5);
        assert!(hit(&s, pose, Vec3::new(0.0, 1.6, 0.0), Vec3::X).is_none());
        assert!(hit(&s, pose, Vec3::new(0.0, 1.0, 0.0), -Vec3::X).is_none());
        assert!(
            ray_cast_shape(&s, &pose, &Ray::new(Vec3::new(0.0, 1.0, 0.0), Vec3::X), 2.4).is_none()
        );
        assert_hit(
            hit(&s, pose, Vec3::new(3.1, 1.0, 0.0), Vec3::Y),
            0.0,
            -Vec3::Y,
        );
    }

    #[test]
    fn capsule_side_caps_and_rotation() {
        let c = Shape::capsule(1.0, 0.5);
        let id = Pose::IDENTITY;
        // Side: along -x from x = 5 at y = 0.7 (cylinder part): toi 4.5, normal +x.
        assert_hit(
            hit(&c, id, Vec3::new(5.0, 0.7, 0.0), -Vec3::X),
            4.5,
            Vec3::X,
        );
        // Top cap: straight down the axis: top at y = 1.5.
        assert_hit(
            hit(&c, id, Vec3::new(0.0, 4.0, 0.0), -Vec3::Y),
            2.5,
            Vec3::Y,
        );
        // Cap off-axis: x = 0.3, enters the top ball at y = 1 + sqrt(0.25 - 0.09) = 1.4.
        assert_hit(
            hit(&c, id, Vec3::new(0.3, 4.0, 0.0), -Vec3::Y),
            2.6,
            Vec3::new(0.3, 0.4, 0.0) / 0.5,
        );
        // Rotated to lie along world X, ray down the world X axis hits the end at x = 1.5.
        let rot = Pose::new(
            Vec3::ZERO,
            Quat::from_rotation_z(-std::f32::consts::FRAC_PI_2),
        );
        assert_hit(
            hit(&c, rot, Vec3::new(5.0, 0.0, 0.0), -Vec3::X),
            3.5,
            Vec3::X,
        );
        assert!(hit(&c, id, Vec3::new(5.0, 2.1, 0.0), -Vec3::X).is_none());
        assert_hit(
            hit(&c, id, Vec3::new(0.0, 1.2, 0.1), Vec3::Z),
            0.0,
            -Vec3::Z,
        );
    }

    #[test]
    fn cuboid_faces_and_rotation() {
        let b = Shape::cuboid(Vec3::new(1.0, 0.5, 2.0));
        let pose = Pose::from_translation(Vec3::new(0.0, 0.0, 10.0));
        assert_hit(hit(&b, pose, Vec3::ZERO, Vec3::Z), 8.0, -Vec3::Z);
        assert_hit(
            hit(&b, pose, Vec3::new(0.5, 3.0, 10.5), -Vec3::Y),
            2.5,
            Vec3::Y,
        );
        // Rotated 45 degrees about Y: the corner (edge) along x = 0 points at -z, at a distance
        // hypot(1, 2) ... use a unit cube for a clean number: corner at sqrt(2).
        let cube = Shape::cuboid(Vec3::ONE);
        let rot = Pose::new(
            Vec3::ZERO,
            Quat::from_rotation_y(std::f32::consts::FRAC_PI_4),
        );
        let h = hit(&cube, rot, Vec3::new(0.3, 0.0, -5.0), Vec3::Z).unwrap();
        assert!(
            (h.toi - (5.0 - (2f32.sqrt() - 0.3))).abs() < TOL,
            "{}",
            h.toi
        );
        let expect_n = Vec3::new(1.0, 0.0, -1.0).normalize();
        assert!((h.normal - expect_n).length() < TOL, "{}", h.normal);
        assert!(hit(&b, pose, Vec3::new(1.01, 0.0, 0.0), Vec3::Z).is_none());
        // Grazing along a face plane counts as touching.
        assert_hit(
            hit(&b, pose, Vec3::new(1.0, 0.0, 0.0), Vec3::Z),
            8.0,
            -Vec3::Z,
        );
        assert_hit(
            hit(&b, pose, Vec3::new(0.0, 0.0, 9.0), Vec3::X),
            0.0,
            -Vec3::X,
        );
    }

    #[test]
    fn convex_hull_matches_cuboid() {
        let hull = Shape::ConvexHull(Arc::new(ConvexHull::cuboid(Vec3::new(1.0, 0.5, 2.0))));
        let cuboid = Shape::cuboid(Vec3::new(1.0, 0.5, 2.0));
        let pose = Pose::new(
            Vec3::new(1.0, 2.0, 3.0),
            Quat::from_euler(glam::EulerRot::XYZ, 0.3, -0.5, 0.8),
        );
        let origin = Vec3::new(-4.0, 5.0, -2.0);
        for target in [
            Vec3::new(1.0, 2.0, 3.0),
            Vec3::new(1.5, 2.2, 2.5),
            Vec3::new(0.2, 1.8, 4.0),
        ] {
            let dir = target - origin;
            let a = hit(&hull, pose, origin, dir).unwrap();
            let b = hit(&cuboid, pose, origin, dir).unwrap();
            assert!((a.toi - b.toi).abs() < TOL && (a.normal - b.normal).length() < TOL);
            // The hit point lies on the surface: on the plane of the reported face.
            let p = Ray::new(origin, dir).point_at(a.toi);
            let local = pose.inverse_transform_point(p);
            assert!(
                (local.abs() - Vec3::new(1.0, 0.5, 2.0)).max_element().abs() < TOL,
                "{local}"
            );
        }
        assert_hit(hit(&hull, pose, pose.position, Vec3::X), 0.0, -Vec3::X);
        assert!(hit(&hull, pose, origin, -(Vec3::new(1.0, 2.0, 3.0) - origin)).is_none());
    }

    #[test]
    fn plane_hits_from_above_only() {
        let p = Shape::plane(Vec3::Y);
        let pose = Pose::from_translation(Vec3::new(0.0, -1.0, 0.0));
        let d = Vec3::new(1.0, -1.0, 0.0);
        assert_hit(
            hit(&p, pose, Vec3::new(0.0, 2.0, 0.0), d),
            3.0 * 2f32.sqrt(),
            Vec3::Y,
        );
        assert!(hit(&p, pose, Vec3::new(0.0, 2.0, 0.0), Vec3::Y).is_none());
        assert!(hit(&p, pose, Vec3::new(0.0, 2.0, 0.0), Vec3::X).is_none());
        assert_hit(
            hit(&p, pose, Vec3::new(0.0, -3.0, 0.0), Vec3::X),
            0.0,
            -Vec3::X,
        );
    }

    #[test]
    fn trimesh_world_normal() {
        let v = vec![
            Vec3::new(-1.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, -1.0),
            Vec3::new(0.0, 0.0, 1.0),
        ];
        let mesh = Shape::TriMesh(Arc::new(TriMesh::new(v, vec![[0, 1, 2]]).unwrap()));
        // Mesh turned so its local +Y points along world +X, placed at x = 2.
        let pose = Pose::new(
            Vec3::new(2.0, 0.0, 0.0),
            Quat::from_rotation_z(-std::f32::consts::FRAC_PI_2),
        );
        assert_hit(
            hit(&mesh, pose, Vec3::new(5.0, 0.0, 0.0), -Vec3::X),
            3.0,
            Vec3::X,
        );
        assert_hit(
            hit(&mesh, pose, Vec3::new(-5.0, 0.0, 0.0), Vec3::X),
            7.0,
            -Vec3::X,
        );
        assert!(hit(&mesh, pose, Vec3::new(5.0, 3.0, 0.0), -Vec3::X).is_none());
    }

    #[test]
    fn bad_rays_are_refused() {
        let s = Shape::sphere(1.0);
        let id = Pose::IDENTITY;
        let o = Vec3::new(0.0, 0.0, -5.0);
        for ray in [
            Ray {
                origin: o,
                dir: Vec3::ZERO,
            },
            Ray {
                origin: o,
                dir: Vec3::NAN,
            },
            Ray {
                origin: Vec3::NAN,
                dir: Vec3::Z,
            },
        ] {
            assert!(ray_cast_shape(&s, &id, &ray, 100.0).is_none());
        }
        assert!(ray_cast_shape(&s, &id, &Ray::new(o, Vec3::Z), f32::NAN).is_none());
        assert!(ray_cast_shape(&s, &id, &Ray::new(o, Vec3::Z), -1.0).is_none());
        // Unnormalised direction: toi still in metres.
        let h = ray_cast_shape(
            &s,
            &id,
            &Ray {
                origin: o,
                dir: Vec3::Z * 7.0,
            },
            100.0,
        )
        .unwrap();
        assert!((h.toi - 4.0).abs() < TOL);
        assert!(
            ray_cast_shape(&Shape::sphere(f32::NAN), &id, &Ray::new(o, Vec3::Z), 100.0).is_none()
        );
    }

    #[test]
    fn screen_ray_through_centre_follows_view_direction() {
        let eye = Vec3::new(1.0, 2.0, 3.0);
        let target = Vec3::new(-2.0, 0.5, -1.0);
        let view = glam::camera::rh::view::look_at_mat4(eye, target, Vec3::Y);
        use glam::camera::rh::proj::directx;
        for proj in [
            directx::perspective(1.0, 1.5, 0.1, 100.0),
            directx::perspective_infinite(1.0, 1.5, 0.1),
        ] {
            let inv = (proj * view).inverse();
            let ray = Ray::from_screen(inv, Vec2::ZERO);
            let forward = (target - eye).normalize();
            assert!(
                (ray.dir - forward).length() < 1e-4,
                "{} vs {forward}",
                ray.dir
            );
            // Starts on the near plane, 0.1 m in front of the eye.
            assert!(
                (ray.origin - (eye + 0.1 * forward)).length() < 1e-4,
                "{}",
                ray.origin
            );
            // A corner ray diverges from the centre one but still points forward.
            let corner = Ray::from_screen(inv, Vec2::new(1.0, 1.0));
            assert!(corner.dir.dot(forward) > 0.5 && corner.dir.dot(forward) < 0.999);
        }
        assert!(Ray::try_from_screen(Mat4::ZERO, Vec2::ZERO).is_none());
        let fallback = Ray::from_screen(Mat4::NAN, Vec2::ZERO);
        assert!(fallback.origin.is_finite() && fallback.dir.is_finite());
    }

    fn spawn_body(
        world: &mut hecs::World,
        shape: Shape,
        at: Vec3,
        body: RigidBody,
    ) -> hecs::Entity {
        world.spawn((body, Pose::from_translation(at), Collider::new(shape)))
    }

    #[test]
    fn world_ray_cast_returns_closest_and_respects_filters() {
        let mut world = hecs::World::new();
        let near = spawn_body(
            &mut world,
            Shape::sphere(0.5),
            Vec3::new(0.0, 0.0, -3.0),
            RigidBody::dynamic(),
        );
        let far = spawn_body(
            &mut world,
            Shape::cuboid(Vec3::splat(0.5)),
            Vec3::new(0.0, 0.0, -6.0),
            RigidBody::dynamic(),
        );
        let fixed = spawn_body(
            &mut world,
            Shape::capsule(0.5, 0.25),
            Vec3::new(0.0, 0.0, -9.0),
            RigidBody::fixed(),
        );
        let _aside = spawn_body(
            &mut world,
            Shape::sphere(0.5),
            Vec3::new(3.0, 0.0, -1.0),
            RigidBody::dynamic(),
        );
        let ground = world.spawn((
            RigidBody::fixed(),
            Pose::from_translation(Vec3::new(0.0, -1.0, 0.0)),
            Collider::new(Shape::plane(Vec3::Y)),
        ));
        let scene = SceneQuery::new(&world);
        assert_eq!(scene.len(), 5);
        let ray = Ray::new(Vec3::ZERO, -Vec3::Z);
        let all = QueryFilter::new();
        let h = scene.ray_cast(&world, &ray, 100.0, &all).unwrap().unwrap();
        assert_eq!(h.entity, near);
        assert!((h.toi - 2.5).abs() < TOL && (h.normal - Vec3::Z).length() < TOL);
        assert!((h.point - Vec3::new(0.0, 0.0, -2.5)).length() < TOL);
        let h = scene
            .ray_cast(&world, &ray, 100.0, &all.clone().excluding(near))
            .unwrap()
            .unwrap();
        assert_eq!(h.entity, far);
        assert!((h.toi - 5.5).abs() < TOL);
        let h = scene
            .ray_cast(
                &world,
                &ray,
                100.0,
                &all.clone().excluding(near).excluding(far),
            )
            .unwrap()
            .unwrap();
        assert_eq!(h.entity, fixed);
        assert!((h.toi - 8.75).abs() < TOL);
        let only_dyn = QueryFilter::new()
            .only_dynamic()
            .excluding(near)
            .excluding(far);
        assert!(
            scene
                .ray_cast(&world, &ray, 100.0, &only_dyn)
                .unwrap()
                .is_none()
        );
        assert!(scene.ray_cast(&world, &ray, 2.0, &all).unwrap().is_none());
        // Groups: a query that sees only group 2 sees nothing here (all colliders in group 1).
        assert!(
            scene
                .ray_cast(
                    &world,
                    &ray,
                    100.0,
                    &QueryFilter::new().with_groups(u32::MAX, 2)
                )
                .unwrap()
                .is_none()
        );
        // Down at the ground plane from above, missing every body.
        let down = Ray::new(Vec3::new(-3.0, 4.0, 0.0), -Vec3::Y);
        let h = scene.ray_cast(&world, &down, 100.0, &all).unwrap().unwrap();
        assert_eq!(h.entity, ground);
        assert!((h.toi - 5.0).abs() < TOL && (h.normal - Vec3::Y).length() < TOL);
    }

    #[test]
    fn world_update_follows_moves_spawns_and_despawns() {
        let mut world = hecs::World::new();
        let a = spawn_body(
            &mut world,
            Shape::sphere(0.5),
            Vec3::new(0.0, 0.0, -3.0),
            RigidBody::dynamic(),
        );
        let mut scene = SceneQuery::new(&world);
        let ray = Ray::new(Vec3::ZERO, -Vec3::Z);
        assert_eq!(
            scene
                .ray_cast(&world, &ray, 100.0, &QueryFilter::new())
                .unwrap()
                .unwrap()
                .entity,
            a
        );
        // Move it off the ray; a new body goes on it.
        *world.get::<&mut Pose>(a).unwrap() = Pose::from_translation(Vec3::new(5.0, 0.0, -3.0));
        let b = spawn_body(
            &mut world,
            Shape::sphere(0.5),
            Vec3::new(0.0, 0.0, -8.0),
            RigidBody::dynamic(),
        );
        scene.update(&world);
        let h = scene
            .ray_cast(&world, &ray, 100.0, &QueryFilter::new())
            .unwrap()
            .unwrap();
        assert_eq!(h.entity, b);
        assert!((h.toi - 7.5).abs() < TOL);
        world.despawn(b).unwrap();
        scene.update(&world);
        assert!(
            scene
                .ray_cast(&world, &ray, 100.0, &QueryFilter::new())
                .unwrap()
                .is_none()
        );
        assert_eq!(scene.len(), 1);
    }

    #[test]
    fn bodies_in_aabb_sorted_and_filtered() {
        let mut world = hecs::World::new();
        let mut inside = Vec::new();
        for i in 0..6 {
            let e = spawn_body(
                &mut world,
                Shape::sphere(0.4),
                Vec3::new(i as f32, 0.0, 0.0),
                RigidBody::dynamic(),
            );
            if i <= 2 {
                inside.push(e);
            }
        }
        let static_box = spawn_body(
            &mut world,
            Shape::cuboid(Vec3::splat(0.5)),
            Vec3::new(1.0, 1.0, 0.0),
            RigidBody::fixed(),
        );
        let ground = world.spawn((
            RigidBody::fixed(),
            Pose::from_translation(Vec3::new(0.0, -0.5, 0.0)),
            Collider::new(Shape::plane(Vec3::Y)),
        ));
        let scene = SceneQuery::new(&world);
        // Box over x in [-0.5, 2.5]: spheres 0, 1, 2 (sphere 3 starts at 2.6), the static box,
        // and the ground (the box reaches down to y = -1 < -0.5).
        let q = Aabb::new(Vec3::new(-0.5, -1.0, -0.5), Vec3::new(2.5, 0.6, 0.5));
        let mut out = Vec::new();
        scene
            .bodies_in_aabb(&world, &q, &QueryFilter::new(), &mut out)
            .unwrap();
        let mut expect = inside.clone();
        expect.push(static_box);
        expect.push(ground);
        expect.sort_by_key(|e| e.to_bits());
        assert_eq!(out, expect);
        let mut dynamic = Vec::new();
        scene
            .bodies_in_aabb(
                &world,
                &q,
                &QueryFilter::new().only_dynamic().excluding(inside[1]),
                &mut dynamic,
            )
            .unwrap();
        let mut expect = vec![inside[0], inside[2]];
        expect.sort_by_key(|e| e.to_bits());
        assert_eq!(dynamic, expect);
        // Above the ground: the plane is not reported.
        let mut high = Vec::new();
        scene
            .bodies_in_aabb(
                &world,
                &Aabb::new(Vec3::new(-10.0, 5.0, -1.0), Vec3::new(10.0, 6.0, 1.0)),
                &QueryFilter::new(),
                &mut high,
            )
            .unwrap();
        assert!(high.is_empty());
    }
}
