//! The runtime ragdoll: this module owns the step from [`RagdollSettings`] to entities of a
//! `hecs::World` (a dynamic body per part, a 6-DOF joint per joint, the excluded pairs), and
//! the two ways between bodies and skin: bone transforms from the body poses (for skinning),
//! and body poses from a pose of the skeleton (to place the ragdoll in an animation frame).
//!
//! A bone with a body follows it rigidly: the body frame is attached to the bone at the
//! bind pose, so `bone_to_world = body_pose * inverse(body_frame) * bind_transform`. A bone
//! without a body follows its nearest ancestor that has one, keeping its bind-pose offset;
//! a bone with no such ancestor (an armature root outside the body) follows the first body,
//! the ragdoll's root.

use std::sync::Arc;

use glam::{Mat4, Quat, Vec3};
use marionette_physics::math::rotation_vector;
use marionette_physics::{
    AxisMotion, Collider, CollisionFilter, ConvexHull, Joint, JointAxis, MassProperties,
    PhysicsContext, Pose, RigidBody, Shape, SwingLimit, Velocity,
};

use crate::error::RigError;
use crate::settings::{AngleRange, LinearRange, PartShape, RagdollSettings};

/// A spawned ragdoll: the entities made from a [`RagdollSettings`].
#[derive(Clone, Debug, PartialEq)]
pub struct Ragdoll {
    /// One body per part, in the order of `settings.parts`.
    pub bodies: Vec<hecs::Entity>,
    /// One joint entity per joint, in the order of `settings.joints`.
    pub joints: Vec<hecs::Entity>,
    /// For every bone of the skeleton, the part it follows (its own, its nearest ancestor's,
    /// or part 0 for a bone with neither).
    pub bone_parts: Vec<usize>,
}

/// Spawns `settings` into `world`, its model space placed in the world by `placement`, at
/// rest; excludes the settings' pairs from collision in `context`.
///
/// Each part becomes a dynamic [`RigidBody`] with the part's mass properties, a [`Pose`]
/// `placement * body_frame`, a zero [`Velocity`] and a [`Collider`] (the hull, or the
/// capsule) with the part's friction and restitution; a part that does not collide gets a
/// collider whose [`CollisionFilter`] is empty (groups and mask 0), so it is still drawn
/// and queried but touches nothing. Each joint becomes a [`Joint`] entity with the settings'
/// local frames and limits (pyramid swing limits) and no drive.
///
/// Errors: a part index out of range in a joint or an excluded pair, a bone index out of
/// range in a part, non-finite frames, a limit with `min > max` or not finite
/// ([`RigError::InvalidSettings`]); a body or hull the physics engine refuses
/// ([`RigError::Physics`]). On error nothing is spawned.
///
/// ```
/// use glam::{Mat4, Vec3};
/// use marionette_physics::{PhysicsContext, Pose, Settings};
/// use marionette_rig::build::{BuildOptions, build_ragdoll};
/// use marionette_rig::model::MAX_INFLUENCES;
/// use marionette_rig::ragdoll::spawn_ragdoll;
/// use marionette_rig::{Bone, Skeleton, SkinnedMesh, SkinnedModel};
///
/// let mut mesh = SkinnedMesh::default();
/// for i in 0..8 {
///     let p = Vec3::new((i & 1) as f32 * 0.4, (i >> 1 & 1) as f32 * 0.1, (i >> 2) as f32 * 0.1);
///     mesh.positions.push(p);
///     let mut influences = [(0, 0.0); MAX_INFLUENCES];
///     influences[0] = (0, 1.0);
///     mesh.influences.push(influences);
/// }
/// let bone = Bone {
///     name: "bar".into(),
///     parent: None,
///     bind_transform: Mat4::IDENTITY,
///     rest_local: Mat4::IDENTITY,
/// };
/// let model = SkinnedModel {
///     source: "bar".into(),
///     skeleton: Skeleton { bones: vec![bone] },
///     mesh,
///     animations: vec![],
/// };
/// let settings = build_ragdoll(&model, &BuildOptions::default()).unwrap();
/// let mut world = hecs::World::new();
/// let mut context = PhysicsContext::new(Settings::default());
/// let placement = Pose::from_translation(Vec3::new(0.0, 1.0, 0.0));
/// let ragdoll = spawn_ragdoll(&mut world, &mut context, &settings, &placement).unwrap();
/// assert_eq!(ragdoll.bodies.len(), 1);
/// context.step(&mut world, 1.0 / 60.0).unwrap();
/// ```
pub fn spawn_ragdoll(
    world: &mut hecs::World,
    context: &mut PhysicsContext,
    settings: &RagdollSettings,
    placement: &Pose,
) -> Result<Ragdoll, RigError> {
    validate_settings(settings)?;
    if !placement.is_finite() {
        return Err(RigError::settings(
            settings.source.as_str(),
            "the placement pose is not finite",
        ));
    }
    let bone_parts = bone_parts(settings);

    // Build every component first, so that an error leaves the world untouched.
    let mut bodies = Vec::with_capacity(settings.parts.len());
    for part in &settings.parts {
        let what = || format!("body for bone '{}'", part.name);
        let mp = MassProperties {
            mass: part.mass,
            local_com: part.local_com,
            inertia: part.inertia,
        };
        let body = RigidBody::dynamic()
            .with_mass_properties(mp)
            .map_err(|source| RigError::Physics {
                context: what(),
                source,
            })?;
        let collider = match &part.shape {
            PartShape::Hull { points } => {
                let hull = ConvexHull::from_points(points).map_err(|e| RigError::Physics {
                    context: what(),
                    source: e.into(),
                })?;
                Collider::new(Shape::ConvexHull(Arc::new(hull)))
            }
            PartShape::Capsule {
                half_height,
                radius,
                center,
            } => {
                let c = Collider::capsule_along(Vec3::X, *half_height, *radius);
                let local_pose = Pose::new(*center, c.local_pose.rotation);
                c.with_local_pose(local_pose)
            }
        };
        let mut collider = collider
            .with_friction(part.friction)
            .with_restitution(part.restitution);
        if !part.collides {
            collider = collider.with_filter(CollisionFilter { groups: 0, mask: 0 });
        }
        let pose = placement.mul_pose(&part.body_frame.to_pose());
        bodies.push((body, pose, Velocity::default(), collider));
    }
    let mut joint_specs = Vec::with_capacity(settings.joints.len());
    for j in &settings.joints {
        let angular = [
            angular_axis(j.limits.twist),
            angular_axis(j.limits.swing_y),
            angular_axis(j.limits.swing_z),
        ];
        let linear = j.limits.linear.map(linear_axis);
        joint_specs.push((j, angular, linear));
    }

    let entities: Vec<hecs::Entity> = bodies.into_iter().map(|c| world.spawn(c)).collect();
    let mut joints = Vec::with_capacity(joint_specs.len());
    for (j, angular, linear) in joint_specs {
        let joint = Joint::spherical(
            entities[j.parent],
            entities[j.child],
            j.frame_in_parent.to_pose(),
            j.frame_in_child.to_pose(),
        )
        .with_angular(angular)
        .with_linear(linear)
        .with_swing_limit(SwingLimit::Pyramid);
        joints.push(world.spawn((joint,)));
    }
    for &(a, b) in &settings.excluded_pairs {
        context.exclude_pair(entities[a], entities[b]);
    }
    Ok(Ragdoll {
        bodies: entities,
        joints,
        bone_parts,
    })
}

/// Writes into `out` the bone-to-world transform of every bone of `settings.skeleton`, from
/// the bodies' current poses (see the module documentation for the rule), for skinning.
/// With the ragdoll as spawned these are `placement * bind_transform`.
///
/// Errors: the ragdoll does not match the settings, or a body has no [`Pose`].
pub fn bone_transforms(
    world: &hecs::World,
    ragdoll: &Ragdoll,
    settings: &RagdollSettings,
    out: &mut Vec<Mat4>,
) -> Result<(), RigError> {
    check_matches(ragdoll, settings)?;
    let mut body_to_bind = Vec::with_capacity(settings.parts.len());
    for (i, part) in settings.parts.iter().enumerate() {
        let pose = body_pose(world, ragdoll.bodies[i], &part.name, settings)?;
        // body pose * inverse(body frame): model space (bind pose) to world.
        let m = pose_matrix(&pose) * pose_matrix(&part.body_frame.to_pose().inverse());
        body_to_bind.push(m);
    }
    out.clear();
    out.extend(
        settings
            .skeleton
            .bones
            .iter()
            .zip(&ragdoll.bone_parts)
            .map(|(bone, &p)| body_to_bind[p] * bone.bind_transform),
    );
    Ok(())
}

/// Writes into `out` the skinning matrix of every bone: `bone_transforms * inverse(bind)`,
/// which takes a bind-pose model-space vertex to the world.
///
/// Errors: as [`bone_transforms`].
pub fn skinning_matrices(
    world: &hecs::World,
    ragdoll: &Ragdoll,
    settings: &RagdollSettings,
    out: &mut Vec<Mat4>,
) -> Result<(), RigError> {
    bone_transforms(world, ragdoll, settings, out)?;
    for (m, bone) in out.iter_mut().zip(&settings.skeleton.bones) {
        *m *= bone.bind_transform.inverse();
    }
    Ok(())
}

/// Places every body as the skeleton pose `bone_to_model` says (one bone-to-model matrix
/// per bone, e.g. an animation frame; at the bind pose, the bind transforms), the model
/// placed in the world by `placement`, at rest (zero velocities), and wakes the bodies.
///
/// Each body keeps its bind-pose offset from its bone: `body_pose = placement *
/// bone_to_model * inverse(bind_transform) * body_frame`, with any scale or shear stripped.
///
/// Errors: the ragdoll does not match the settings, `bone_to_model` has the wrong length or
/// a matrix that is not finite, or a body is missing.
pub fn place_in_pose(
    world: &mut hecs::World,
    ragdoll: &Ragdoll,
    settings: &RagdollSettings,
    bone_to_model: &[Mat4],
    placement: &Pose,
) -> Result<(), RigError> {
    let poses = poses_from_skeleton(ragdoll, settings, bone_to_model, placement)?;
    for (i, pose) in poses.into_iter().enumerate() {
        set_state(
            world,
            ragdoll.bodies[i],
            &settings.parts[i].name,
            settings,
            pose,
            Velocity::default(),
        )?;
    }
    Ok(())
}

/// As [`place_in_pose`] at the pose `current`, with the velocities that carry each body
/// from the pose `previous` to `current` in `dt` seconds (linear velocity of the centre of
/// mass, angular velocity from the relative rotation).
///
/// Errors: as [`place_in_pose`], and a `dt` that is not finite and positive.
pub fn place_in_pose_with_velocity(
    world: &mut hecs::World,
    ragdoll: &Ragdoll,
    settings: &RagdollSettings,
    previous: &[Mat4],
    current: &[Mat4],
    dt: f32,
    placement: &Pose,
) -> Result<(), RigError> {
    place_in_motion(
        world,
        ragdoll,
        settings,
        (previous, placement),
        (current, placement),
        dt,
    )
}

/// As [`place_in_pose_with_velocity`] for a model that also moves in the world: the pose
/// `previous` placed by `placement_previous`, then `current` placed by `placement_current`
/// `dt` seconds later. Each body gets the pose of `current` and the velocity that carries it
/// between the two, so the velocities hold the animation's motion and the placement's (a
/// running character's root motion, or the game's character controller moving it).
///
/// Errors: as [`place_in_pose_with_velocity`].
#[allow(clippy::too_many_arguments)]
pub fn place_in_motion(
    world: &mut hecs::World,
    ragdoll: &Ragdoll,
    settings: &RagdollSettings,
    (previous, placement_previous): (&[Mat4], &Pose),
    (current, placement_current): (&[Mat4], &Pose),
    dt: f32,
) -> Result<(), RigError> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(RigError::settings(
            settings.source.as_str(),
            format!("time step {dt} s between poses must be finite and positive"),
        ));
    }
    let before = poses_from_skeleton(ragdoll, settings, previous, placement_previous)?;
    let after = poses_from_skeleton(ragdoll, settings, current, placement_current)?;
    for (i, (p0, p1)) in before.into_iter().zip(after).enumerate() {
        let part = &settings.parts[i];
        let linear = (p1.transform_point(part.local_com) - p0.transform_point(part.local_com)) / dt;
        let angular = rotation_vector((p1.rotation * p0.rotation.inverse()).normalize()) / dt;
        let v = Velocity { linear, angular };
        set_state(world, ragdoll.bodies[i], &part.name, settings, p1, v)?;
    }
    Ok(())
}

fn poses_from_skeleton(
    ragdoll: &Ragdoll,
    settings: &RagdollSettings,
    bone_to_model: &[Mat4],
    placement: &Pose,
) -> Result<Vec<Pose>, RigError> {
    check_matches(ragdoll, settings)?;
    let bones = &settings.skeleton.bones;
    let bad = |msg: String| Err(RigError::settings(settings.source.as_str(), msg));
    if bone_to_model.len() != bones.len() {
        return bad(format!(
            "a skeleton pose has {} bone matrices, the skeleton has {} bones",
            bone_to_model.len(),
            bones.len()
        ));
    }
    if !placement.is_finite() {
        return bad("the placement pose is not finite".into());
    }
    let placement_m = pose_matrix(placement);
    let mut out = Vec::with_capacity(settings.parts.len());
    for part in &settings.parts {
        let m = bone_to_model[part.bone];
        if !m.to_cols_array().iter().all(|c| c.is_finite()) {
            return bad(format!("bone '{}': pose matrix is not finite", part.name));
        }
        let body = placement_m
            * m
            * bones[part.bone].bind_transform.inverse()
            * pose_matrix(&part.body_frame.to_pose());
        let pose = rigid_part(&body).ok_or_else(|| {
            RigError::settings(
                settings.source.as_str(),
                format!("bone '{}': pose matrix is singular", part.name),
            )
        })?;
        out.push(pose);
    }
    Ok(out)
}

/// The rotation and translation of an affine matrix, scale and shear stripped
/// (Gram-Schmidt on X then Y, as the body frames are built).
fn rigid_part(m: &Mat4) -> Option<Pose> {
    let x = m.x_axis.truncate().try_normalize()?;
    let y0 = m.y_axis.truncate();
    let y = (y0 - x * x.dot(y0)).try_normalize()?;
    // Right-handed even when the matrix mirrors: a pose is a rotation.
    let z = x.cross(y);
    let rotation = Quat::from_mat3(&glam::Mat3::from_cols(x, y, z)).normalize();
    let position = m.w_axis.truncate();
    let pose = Pose::new(position, rotation);
    pose.is_finite().then_some(pose)
}

fn set_state(
    world: &mut hecs::World,
    entity: hecs::Entity,
    name: &str,
    settings: &RagdollSettings,
    pose: Pose,
    velocity: Velocity,
) -> Result<(), RigError> {
    let missing = || {
        RigError::settings(
            settings.source.as_str(),
            format!("the body of part '{name}' is missing from the world"),
        )
    };
    let (p, v, rb) = world
        .query_one_mut::<(&mut Pose, &mut Velocity, &mut RigidBody)>(entity)
        .map_err(|_| missing())?;
    *p = pose;
    *v = velocity;
    rb.sleep = Default::default();
    Ok(())
}

fn body_pose(
    world: &hecs::World,
    entity: hecs::Entity,
    name: &str,
    settings: &RagdollSettings,
) -> Result<Pose, RigError> {
    world.get::<&Pose>(entity).map(|p| *p).map_err(|_| {
        RigError::settings(
            settings.source.as_str(),
            format!("the body of part '{name}' has no pose in the world"),
        )
    })
}

fn pose_matrix(p: &Pose) -> Mat4 {
    Mat4::from_rotation_translation(p.rotation, p.position)
}

fn check_matches(ragdoll: &Ragdoll, settings: &RagdollSettings) -> Result<(), RigError> {
    if ragdoll.bodies.len() != settings.parts.len()
        || ragdoll.bone_parts.len() != settings.skeleton.bones.len()
        || ragdoll
            .bone_parts
            .iter()
            .any(|&p| p >= settings.parts.len())
    {
        return Err(RigError::settings(
            settings.source.as_str(),
            format!(
                "the ragdoll ({} bodies, {} bones) was not spawned from these settings ({} \
                 parts, {} bones)",
                ragdoll.bodies.len(),
                ragdoll.bone_parts.len(),
                settings.parts.len(),
                settings.skeleton.bones.len()
            ),
        ));
    }
    Ok(())
}

/// For every bone, the part it follows (validated settings: at least one part).
fn bone_parts(settings: &RagdollSettings) -> Vec<usize> {
    let bones = &settings.skeleton.bones;
    let mut own: Vec<Option<usize>> = vec![None; bones.len()];
    for (i, part) in settings.parts.iter().enumerate() {
        own[part.bone] = Some(i);
    }
    let mut out: Vec<Option<usize>> = vec![None; bones.len()];
    for b in 0..bones.len() {
        // Parents come before children (validated), so the parent's entry is ready.
        out[b] = own[b].or_else(|| bones[b].parent.and_then(|p| out[p]));
    }
    out.into_iter().map(|p| p.unwrap_or(0)).collect()
}

fn angular_axis(range: AngleRange) -> JointAxis {
    match range {
        AngleRange::Free => JointAxis::FREE,
        AngleRange::Locked => JointAxis::LOCKED,
        AngleRange::Limited { min, max } => JointAxis::limited(min, max),
    }
}

fn linear_axis(range: LinearRange) -> JointAxis {
    match range {
        LinearRange::Free => JointAxis::FREE,
        LinearRange::Locked => JointAxis::LOCKED,
        LinearRange::Limited { min, max } => JointAxis {
            motion: AxisMotion::Limited { min, max },
            drive: None,
        },
    }
}

fn validate_settings(s: &RagdollSettings) -> Result<(), RigError> {
    let bad = |msg: String| Err(RigError::settings(s.source.as_str(), msg));
    let n = s.parts.len();
    let bones = &s.skeleton.bones;
    if n == 0 {
        return bad("the ragdoll has no parts".into());
    }
    for (i, b) in bones.iter().enumerate() {
        if let Some(p) = b.parent
            && p >= i
        {
            return bad(format!(
                "bone {i} '{}': parent {p} does not come before it",
                b.name
            ));
        }
    }
    for (i, part) in s.parts.iter().enumerate() {
        if part.bone >= bones.len() {
            return bad(format!(
                "part {i} '{}' names bone {}, but the skeleton has {} bones",
                part.name,
                part.bone,
                bones.len()
            ));
        }
        if !part.body_frame.to_pose().is_finite() {
            return bad(format!("part '{}': body frame is not finite", part.name));
        }
    }
    for (k, j) in s.joints.iter().enumerate() {
        if j.parent >= n || j.child >= n || j.parent == j.child {
            return bad(format!(
                "joint {k} connects parts {} and {} (of {n})",
                j.parent, j.child
            ));
        }
        if !(j.frame_in_parent.to_pose().is_finite() && j.frame_in_child.to_pose().is_finite()) {
            return bad(format!("joint {k}: frames are not finite"));
        }
        let child = &s.parts[j.child].name;
        let angles = [
            ("twist", j.limits.twist),
            ("swing_y", j.limits.swing_y),
            ("swing_z", j.limits.swing_z),
        ];
        for (axis, r) in angles {
            if let AngleRange::Limited { min, max } = r
                && !(min.is_finite() && max.is_finite() && min <= max)
            {
                return bad(format!(
                    "joint of '{child}': {axis} range [{min}, {max}] rad"
                ));
            }
        }
        for (axis, r) in ["x", "y", "z"].iter().zip(j.limits.linear) {
            if let LinearRange::Limited { min, max } = r
                && !(min.is_finite() && max.is_finite() && min <= max)
            {
                return bad(format!(
                    "joint of '{child}': linear {axis} range [{min}, {max}] m"
                ));
            }
        }
    }
    for &(a, b) in &s.excluded_pairs {
        if a >= n || b >= n {
            return bad(format!(
                "excluded pair ({a}, {b}) names a part out of range (of {n})"
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Bone, Skeleton};
    use crate::settings::{Frame, PartSettings};
    use glam::Mat3;

    #[test]
    fn rigid_part_strips_scale_and_keeps_rotation() {
        let q = Quat::from_euler(glam::EulerRot::XYZ, 0.3, -0.7, 1.2);
        let t = Vec3::new(1.0, -2.0, 0.5);
        let m = Mat4::from_scale_rotation_translation(Vec3::new(2.0, 0.5, 3.0), q, t);
        let p = rigid_part(&m).unwrap();
        assert!(p.rotation.angle_between(q) < 1e-5);
        assert!((p.position - t).length() < 1e-6);
        assert!(rigid_part(&Mat4::ZERO).is_none());
    }

    #[test]
    fn bones_without_a_part_follow_the_nearest_ancestor_or_the_root_part() {
        let bone = |parent| Bone {
            name: "b".into(),
            parent,
            bind_transform: Mat4::IDENTITY,
            rest_local: Mat4::IDENTITY,
        };
        let part = |b| PartSettings {
            bone: b,
            name: format!("p{b}"),
            body_frame: Frame::IDENTITY,
            shape: PartShape::Capsule {
                half_height: 0.1,
                radius: 0.02,
                center: Vec3::ZERO,
            },
            mass: 1.0,
            local_com: Vec3::ZERO,
            inertia: Mat3::IDENTITY,
            friction: 0.8,
            restitution: 0.0,
            collides: true,
            vertex_count: 0,
            repairs: vec![],
        };
        // 0 (no part) -> 1 (part 0) -> 2 (no part) -> 3 (part 1); 1 -> 4 (no part).
        let settings = RagdollSettings {
            skeleton: Skeleton {
                bones: vec![
                    bone(None),
                    bone(Some(0)),
                    bone(Some(1)),
                    bone(Some(2)),
                    bone(Some(1)),
                ],
            },
            parts: vec![part(1), part(3)],
            ..RagdollSettings::default()
        };
        assert_eq!(bone_parts(&settings), vec![0, 0, 0, 1, 0]);
    }
}
