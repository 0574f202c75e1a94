//! Shape queries over a [`SceneQuery`]: shape casts (a sphere, capsule, box or convex hull
//! swept along a direction: first hit with its distance, point and normal) and overlap tests
//! (which colliders a shape at a pose overlaps).
//!
//! Both reuse the narrowphase ([`collide`]) rather than a second set of distance routines.
//! A cast is **conservative advancement**: the shape moves along a unit direction, so no
//! distance can shrink faster than the shape advances; each step moves it forward by a lower
//! bound of its distance to the target (the narrowphase's separation: exact for round shapes
//! through GJK, a separating-axis lower bound for polytopes) until that bound is below
//! [`CAST_TOLERANCE`]. The margin handed to the narrowphase is the distance still to sweep, so
//! a target farther than that ends the cast early, and a triangle mesh only tests the
//! triangles within reach.

use glam::Vec3;

use crate::collider::Collider;
use crate::components::RigidBody;
use crate::error::PhysicsError;
use crate::math::Pose;
use crate::narrowphase::{ContactManifold, collide};
use crate::query::{QueryFilter, SceneQuery};
use crate::shape::{Aabb, Shape};

/// A cast ends when the shape is this close to what it hits (m).
pub const CAST_TOLERANCE: f32 = 1.0e-4;
/// Most advancement steps per target; a cast that has not converged by then reports the hit
/// where it stopped, which is never past the true one.
const MAX_ADVANCES: u32 = 128;

/// Where a shape cast hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShapeCastHit {
    /// The entity of the collider hit.
    pub entity: hecs::Entity,
    /// Distance travelled along the (unit) direction before touching (m); 0 when the shape
    /// overlaps at its start.
    pub toi: f32,
    /// The contact point at the time of impact (world, m).
    pub point: Vec3,
    /// Unit normal of the surface hit, pointing back towards the cast shape (world).
    pub normal: Vec3,
}

/// The first contact of `shape` at `pose`, moved along unit `dir` by at most `max_distance`,
/// with `target` at `target_pose`: distance, point, normal (towards the cast shape).
pub fn cast_shape_against(
    shape: &Shape,
    pose: &Pose,
    dir: Vec3,
    max_distance: f32,
    target: &Shape,
    target_pose: &Pose,
) -> Option<(f32, Vec3, Vec3)> {
    let mut manifolds: Vec<ContactManifold> = Vec::new();
    let mut t = 0.0f32;
    for _ in 0..MAX_ADVANCES {
        let at = Pose::new(pose.position + dir * t, pose.rotation);
        let reach = (max_distance - t).max(0.0) + CAST_TOLERANCE;
        manifolds.clear();
        collide(shape, &at, target, target_pose, reach, &mut manifolds);
        let (separation, point, normal) = closest_point(&manifolds)?;
        if separation <= CAST_TOLERANCE {
            return Some((t, point, -normal));
        }
        t += separation;
        if t > max_distance {
            return None;
        }
    }
    // Not converged (a shallow grazing approach): report where it got, which is before the
    // true contact.
    let at = Pose::new(pose.position + dir * t, pose.rotation);
    manifolds.clear();
    collide(
        shape,
        &at,
        target,
        target_pose,
        CAST_TOLERANCE + 1e-3,
        &mut manifolds,
    );
    closest_point(&manifolds).map(|(_, point, normal)| (t, point, -normal))
}

/// The least separated point over every manifold (a mesh gives one per triangle):
/// separation, point and the manifold's normal.
fn closest_point(manifolds: &[ContactManifold]) -> Option<(f32, Vec3, Vec3)> {
    manifolds
        .iter()
        .flat_map(|m| {
            m.points()
                .iter()
                .map(move |p| (p.separation, p.point, m.normal))
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
}

/// Whether `a` at `pose_a` and `b` at `pose_b` overlap (touching counts).
pub fn shapes_overlap(a: &Shape, pose_a: &Pose, b: &Shape, pose_b: &Pose) -> bool {
    let mut manifolds = Vec::new();
    collide(a, pose_a, b, pose_b, 0.0, &mut manifolds);
    manifolds
        .iter()
        .any(|m| m.points().iter().any(|p| p.separation <= 0.0))
}

fn valid_query_shape(shape: &Shape, pose: &Pose) -> bool {
    pose.is_finite()
        && !shape.is_static_only()
        && shape
            .local_aabb()
            .is_some_and(|b| b.min.is_finite() && b.max.is_finite())
}

impl SceneQuery {
    /// The first collider `filter` accepts that `shape` (a sphere, capsule, box or convex
    /// hull; not a plane or mesh) hits when swept from `pose` along `dir` by at most
    /// `max_distance`, without rotating; ties go to the smaller entity id. `None` on a miss,
    /// a zero or non-finite direction, a non-finite pose or distance, or a static-only
    /// shape.
    ///
    /// ```
    /// use marionette_physics::glam::Vec3;
    /// use marionette_physics::query::{QueryFilter, SceneQuery};
    /// use marionette_physics::{Collider, Pose, RigidBody, Shape, Velocity};
    ///
    /// let mut world = hecs::World::new();
    /// let wall = world.spawn((
    ///     RigidBody::fixed(),
    ///     Pose::from_translation(Vec3::new(5.0, 0.0, 0.0)),
    ///     Velocity::default(),
    ///     Collider::new(Shape::cuboid(Vec3::splat(1.0))),
    /// ));
    /// let query = SceneQuery::new(&world);
    /// let capsule = Shape::capsule(0.5, 0.25);
    /// let hit = query
    ///     .shape_cast(&world, &capsule, &Pose::IDENTITY, Vec3::X, 10.0, &QueryFilter::new())
    ///     .unwrap()
    ///     .unwrap();
    /// assert_eq!(hit.entity, wall);
    /// // The wall's face is at x = 4; the capsule's side reaches 0.25 m ahead of its axis.
    /// assert!((hit.toi - 3.75).abs() < 1e-3);
    /// assert!((hit.normal - Vec3::NEG_X).length() < 1e-3);
    /// ```
    pub fn shape_cast(
        &self,
        world: &hecs::World,
        shape: &Shape,
        pose: &Pose,
        dir: Vec3,
        max_distance: f32,
        filter: &QueryFilter,
    ) -> Result<Option<ShapeCastHit>, PhysicsError> {
        let direction = dir.try_normalize();
        let valid =
            valid_query_shape(shape, pose) && max_distance.is_finite() && max_distance >= 0.0;
        let (Some(dir), true) = (direction, valid) else {
            return Err(PhysicsError::InvalidQuery(format!(
                "shape cast along {dir} up to {max_distance}: the shape must be a finite sphere, \
                 capsule, box or hull at a finite pose, the direction non-zero, the distance \
                 finite and >= 0"
            )));
        };
        let Some(local) = shape.local_aabb() else {
            return Ok(None);
        };
        let start = local.transformed(pose);
        let end = local.transformed(&Pose::new(
            pose.position + dir * max_distance,
            pose.rotation,
        ));
        let swept = start.union(&end).expanded(CAST_TOLERANCE);
        let mut candidates = Vec::new();
        self.bodies_in_aabb(world, &swept, filter, &mut candidates)?;
        let view = world.view::<(&Collider, &Pose, Option<&RigidBody>)>();
        let mut best: Option<ShapeCastHit> = None;
        // Candidates come sorted by entity id: a strictly closer hit replaces, so ties keep
        // the smaller id.
        for entity in candidates {
            let Some((collider, body_pose, _)) = view.get(entity) else {
                continue;
            };
            let limit = best.map_or(max_distance, |b| b.toi);
            let target_pose = collider.world_pose(body_pose);
            if let Some((toi, point, normal)) =
                cast_shape_against(shape, pose, dir, limit, &collider.shape, &target_pose)
                && best.is_none_or(|b| toi < b.toi)
            {
                best = Some(ShapeCastHit {
                    entity,
                    toi,
                    point,
                    normal,
                });
            }
        }
        Ok(best)
    }

    /// Pushes onto `out` (not cleared) the colliders `filter` accepts that `shape` at `pose`
    /// overlaps (touching counts), sorted by entity id. Errors
    /// ([`PhysicsError::InvalidQuery`]): a static-only shape (plane, mesh) or a non-finite
    /// pose or shape.
    ///
    /// ```
    /// use marionette_physics::glam::Vec3;
    /// use marionette_physics::query::{QueryFilter, SceneQuery};
    /// use marionette_physics::{Collider, Pose, RigidBody, Shape, Velocity};
    ///
    /// let mut world = hecs::World::new();
    /// let ball = world.spawn((
    ///     RigidBody::fixed(),
    ///     Pose::from_translation(Vec3::new(1.0, 0.0, 0.0)),
    ///     Velocity::default(),
    ///     Collider::new(Shape::sphere(0.5)),
    /// ));
    /// let query = SceneQuery::new(&world);
    /// let mut hits = Vec::new();
    /// let probe = Shape::cuboid(Vec3::splat(0.3));
    /// query.overlaps(&world, &probe, &Pose::from_translation(Vec3::new(0.3, 0.0, 0.0)), &QueryFilter::new(), &mut hits).unwrap();
    /// assert_eq!(hits, [ball]);
    /// hits.clear();
    /// query.overlaps(&world, &probe, &Pose::from_translation(Vec3::new(-0.3, 0.0, 0.0)), &QueryFilter::new(), &mut hits).unwrap();
    /// assert!(hits.is_empty());
    /// ```
    pub fn overlaps(
        &self,
        world: &hecs::World,
        shape: &Shape,
        pose: &Pose,
        filter: &QueryFilter,
        out: &mut Vec<hecs::Entity>,
    ) -> Result<(), PhysicsError> {
        if !valid_query_shape(shape, pose) {
            return Err(PhysicsError::InvalidQuery(
                "overlap: the shape must be a finite sphere, capsule, box or hull at a finite pose"
                    .to_owned(),
            ));
        }
        let Some(local) = shape.local_aabb() else {
            return Ok(());
        };
        let bounds: Aabb = local.transformed(pose);
        let start = out.len();
        self.bodies_in_aabb(world, &bounds, filter, out)?;
        let view = world.view::<(&Collider, &Pose, Option<&RigidBody>)>();
        let mut keep = start;
        for i in start..out.len() {
            let entity = out[i];
            let Some((collider, body_pose, _)) = view.get(entity) else {
                continue;
            };
            if shapes_overlap(
                shape,
                pose,
                &collider.shape,
                &collider.world_pose(body_pose),
            ) {
                out[keep] = entity;
                keep += 1;
            }
        }
        out.truncate(keep);
        Ok(())
    }
}
