//! Benchmark and test scenes, defined once (as `../shared/BENCH_SCENES.md` specifies them)
//! and shared by tests, benches, the peer comparison and the viewer.
//!
//! - [`capsule_humanoid_parts`]: the 19-body, 76 kg capsule humanoid, as data.
//! - [`spawn_capsule_humanoid`]: that humanoid spawned into a world at a pose.
//! - [`pile160`], [`hang`], [`box_stack`], [`pyramid`], [`capsule_humanoid_drop`]: whole scenes.
//! - [`Scene::quality`]: the figures every report prints (joint gap, speeds, moving bodies).

use glam::{Quat, Vec3};
use std::f32::consts::PI;

use crate::collider::Collider;
use crate::components::{RigidBody, Velocity};
use crate::context::PhysicsContext;
use crate::error::PhysicsError;
use crate::joint::{Drive, Joint, JointAxis};
use crate::math::Pose;
use crate::settings::Settings;
use crate::shape::Shape;

/// The shape of one humanoid part, in the T-pose's world axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PartShape {
    /// A capsule whose segment lies along `axis` (a unit world axis).
    Capsule {
        /// Segment direction.
        axis: Vec3,
        /// Half of the segment length (m).
        half_height: f32,
        /// Radius (m).
        radius: f32,
    },
    /// A sphere.
    Sphere {
        /// Radius (m).
        radius: f32,
    },
}

/// Angular limits of a part's joint, about the X / Y / Z axes of its joint frame (rad).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PartLimits {
    /// A ball joint limited per axis: `[min, max]` for X (twist), Y and Z (swing).
    Spherical([[f32; 2]; 3]),
    /// A hinge about the frame axis `axis` (0 = X, 1 = Y, 2 = Z) with range `[min, max]`;
    /// the two other angular axes are locked.
    Hinge {
        /// Hinge axis index.
        axis: usize,
        /// Range (rad).
        range: [f32; 2],
    },
}

/// One body of the capsule humanoid, in the T-pose (Y up, +Z forward).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HumanoidPart {
    /// Canonical bone name, with `_l` / `_r` for the sides.
    pub name: &'static str,
    /// Index of the parent part in the table, `None` for the pelvis.
    pub parent: Option<usize>,
    /// World centre of the part in the T-pose (m).
    pub center: Vec3,
    /// Collision shape.
    pub shape: PartShape,
    /// Mass (kg).
    pub mass: f32,
    /// World joint anchor in the T-pose (m); unused for the pelvis.
    pub joint_anchor: Vec3,
    /// Joint limits (joint frames are aligned with the world axes in the T-pose).
    pub limits: PartLimits,
}

/// The 19 parts of the capsule humanoid, parents before children.
pub fn capsule_humanoid_parts() -> Vec<HumanoidPart> {
    let cap = |axis: Vec3, half_height: f32, radius: f32| PartShape::Capsule {
        axis,
        half_height,
        radius,
    };
    let sym = |x: f32, y: f32, z: f32| PartLimits::Spherical([[-x, x], [-y, y], [-z, z]]);
    let mut parts = vec![
        HumanoidPart {
            name: "pelvis",
            parent: None,
            center: Vec3::new(0.0, 0.95, 0.0),
            shape: cap(Vec3::X, 0.07, 0.11),
            mass: 10.7,
            joint_anchor: Vec3::new(0.0, 0.95, 0.0),
            limits: sym(0.0, 0.0, 0.0),
        },
        HumanoidPart {
            name: "spine",
            parent: Some(0),
            center: Vec3::new(0.0, 1.12, 0.0),
            shape: cap(Vec3::X, 0.07, 0.11),
            mass: 10.4,
            joint_anchor: Vec3::new(0.0, 1.03, 0.0),
            limits: sym(0.5, 0.3, 0.3),
        },
        HumanoidPart {
            name: "chest",
            parent: Some(1),
            center: Vec3::new(0.0, 1.32, 0.0),
            shape: cap(Vec3::X, 0.08, 0.12),
            mass: 15.2,
            joint_anchor: Vec3::new(0.0, 1.21, 0.0),
            limits: sym(0.4, 0.3, 0.3),
        },
        HumanoidPart {
            name: "neck",
            parent: Some(2),
            center: Vec3::new(0.0, 1.52, 0.0),
            shape: cap(Vec3::Y, 0.02, 0.05),
            mass: 1.1,
            joint_anchor: Vec3::new(0.0, 1.46, 0.0),
            limits: sym(0.5, 0.6, 0.4),
        },
        HumanoidPart {
            name: "head",
            parent: Some(3),
            center: Vec3::new(0.0, 1.67, 0.0),
            shape: PartShape::Sphere { radius: 0.10 },
            mass: 5.0,
            joint_anchor: Vec3::new(0.0, 1.57, 0.0),
            limits: sym(0.5, 0.6, 0.4),
        },
    ];
    for (side, s) in [("l", 1.0f32), ("r", -1.0f32)] {
        let name = |base: &str| -> &'static str {
            // A fixed set of names: leak-free lookup instead of allocation.
            match (base, side) {
                ("clavicle", "l") => "clavicle_l",
                ("clavicle", _) => "clavicle_r",
                ("upper_arm", "l") => "upper_arm_l",
                ("upper_arm", _) => "upper_arm_r",
                ("forearm", "l") => "forearm_l",
                ("forearm", _) => "forearm_r",
                ("hand", "l") => "hand_l",
                ("hand", _) => "hand_r",
                ("thigh", "l") => "thigh_l",
                ("thigh", _) => "thigh_r",
                ("shin", "l") => "shin_l",
                ("shin", _) => "shin_r",
                ("foot", "l") => "foot_l",
                _ => "foot_r",
            }
        };
        let base = parts.len();
        let elbow = if s > 0.0 { [-2.5, 0.0] } else { [0.0, 2.5] };
        parts.extend([
            HumanoidPart {
                name: name("clavicle"),
                parent: Some(2),
                center: Vec3::new(0.11 * s, 1.42, 0.0),
                shape: cap(Vec3::X, 0.05, 0.04),
                mass: 1.0,
                joint_anchor: Vec3::new(0.03 * s, 1.42, 0.0),
                limits: sym(0.2, 0.3, 0.3),
            },
            HumanoidPart {
                name: name("upper_arm"),
                parent: Some(base),
                center: Vec3::new(0.34 * s, 1.42, 0.0),
                shape: cap(Vec3::X, 0.10, 0.05),
                mass: 2.1,
                joint_anchor: Vec3::new(0.20 * s, 1.42, 0.0),
                limits: sym(1.0, 1.2, 1.4),
            },
            HumanoidPart {
                name: name("forearm"),
                parent: Some(base + 1),
                center: Vec3::new(0.60 * s, 1.42, 0.0),
                shape: cap(Vec3::X, 0.09, 0.04),
                mass: 1.2,
                joint_anchor: Vec3::new(0.49 * s, 1.42, 0.0),
                limits: PartLimits::Hinge {
                    axis: 1,
                    range: elbow,
                },
            },
            HumanoidPart {
                name: name("hand"),
                parent: Some(base + 2),
                center: Vec3::new(0.82 * s, 1.42, 0.0),
                shape: cap(Vec3::X, 0.04, 0.035),
                mass: 0.45,
                joint_anchor: Vec3::new(0.74 * s, 1.42, 0.0),
                limits: sym(0.5, 0.5, 1.0),
            },
            HumanoidPart {
                name: name("thigh"),
                parent: Some(0),
                center: Vec3::new(0.10 * s, 0.68, 0.0),
                shape: cap(Vec3::Y, 0.15, 0.07),
                mass: 7.5,
                joint_anchor: Vec3::new(0.10 * s, 0.88, 0.0),
                limits: PartLimits::Spherical([[-1.6, 0.4], [-0.5, 0.5], [-0.6, 0.6]]),
            },
            HumanoidPart {
                name: name("shin"),
                parent: Some(base + 4),
                center: Vec3::new(0.10 * s, 0.27, 0.0),
                shape: cap(Vec3::Y, 0.15, 0.055),
                mass: 3.5,
                joint_anchor: Vec3::new(0.10 * s, 0.46, 0.0),
                limits: PartLimits::Hinge {
                    axis: 0,
                    range: [0.0, 2.3],
                },
            },
            HumanoidPart {
                name: name("foot"),
                parent: Some(base + 5),
                center: Vec3::new(0.10 * s, 0.045, 0.05),
                shape: cap(Vec3::Z, 0.07, 0.045),
                mass: 1.1,
                joint_anchor: Vec3::new(0.10 * s, 0.09, 0.0),
                limits: sym(0.6, 0.2, 0.3),
            },
        ]);
    }
    parts
}

/// The friction coefficient of every benchmark scene.
pub const BENCH_FRICTION: f32 = 0.8;

/// Options of a spawned capsule humanoid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HumanoidOptions {
    /// Drive every angular axis to the T-pose with this spring (Hz, damping ratio).
    pub powered: Option<(f32, f32)>,
    /// Whether bodies may sleep.
    pub can_sleep: bool,
    /// Rolling resistance of every collider (0 in the benchmark pile, which compares with an
    /// engine that has none; a little by default, so a resting head does not roll on).
    pub rolling_resistance: f32,
}

impl Default for HumanoidOptions {
    fn default() -> Self {
        Self {
            powered: None,
            can_sleep: true,
            rolling_resistance: 0.1,
        }
    }
}

/// The entities of one spawned humanoid.
#[derive(Clone, Debug, Default)]
pub struct SpawnedHumanoid {
    /// One body per part, in table order.
    pub bodies: Vec<hecs::Entity>,
    /// One joint per non-root part (table order, pelvis skipped).
    pub joints: Vec<hecs::Entity>,
}

/// Spawns the capsule humanoid with its T-pose placed by `placement` (the pose maps T-pose
/// world coordinates, relative to the pelvis centre, to the world), at rest.
pub fn spawn_capsule_humanoid(
    world: &mut hecs::World,
    placement: &Pose,
    options: HumanoidOptions,
) -> Result<SpawnedHumanoid, PhysicsError> {
    let parts = capsule_humanoid_parts();
    let pelvis_center = parts[0].center;
    let to_world = |p: Vec3| placement.transform_point(p - pelvis_center);
    let mut out = SpawnedHumanoid::default();
    for part in &parts {
        let (shape, local_rot) = match part.shape {
            PartShape::Capsule {
                axis,
                half_height,
                radius,
            } => (
                Shape::capsule(half_height, radius),
                Quat::from_rotation_arc(Vec3::Y, axis),
            ),
            PartShape::Sphere { radius } => (Shape::sphere(radius), Quat::IDENTITY),
        };
        let mp = shape
            .mass_properties_with_mass(part.mass)
            .ok_or_else(|| PhysicsError::InvalidShape(format!("part {}", part.name)))?
            .transformed(&Pose::new(Vec3::ZERO, local_rot));
        let body = RigidBody::dynamic()
            .with_mass_properties(mp)?
            .with_can_sleep(options.can_sleep);
        let collider = Collider::new(shape)
            .with_local_pose(Pose::new(Vec3::ZERO, local_rot))
            .with_friction(BENCH_FRICTION)
            .with_rolling_resistance(options.rolling_resistance);
        let pose = Pose::new(to_world(part.center), placement.rotation);
        out.bodies
            .push(world.spawn((body, pose, Velocity::default(), collider)));
    }
    for (i, part) in parts.iter().enumerate() {
        let Some(parent) = part.parent else { continue };
        let (a, b) = (out.bodies[parent], out.bodies[i]);
        let pose_a = *world
            .get::<&Pose>(a)
            .map_err(|_| PhysicsError::NoSuchBody(a))?;
        let pose_b = *world
            .get::<&Pose>(b)
            .map_err(|_| PhysicsError::NoSuchBody(b))?;
        let mut joint = Joint::at_world_frame(
            a,
            &pose_a,
            b,
            &pose_b,
            to_world(part.joint_anchor),
            placement.rotation,
        );
        joint.angular = match part.limits {
            PartLimits::Spherical(l) => [
                JointAxis::limited(l[0][0], l[0][1]),
                JointAxis::limited(l[1][0], l[1][1]),
                JointAxis::limited(l[2][0], l[2][1]),
            ],
            PartLimits::Hinge { axis, range } => {
                let mut axes = [JointAxis::LOCKED; 3];
                axes[axis] = JointAxis::limited(range[0], range[1]);
                axes
            }
        };
        if let Some((hertz, ratio)) = options.powered {
            for axis in joint.angular.iter_mut() {
                if axis.motion != crate::joint::AxisMotion::Locked {
                    axis.drive = Some(Drive::position(0.0, hertz, ratio));
                }
            }
        }
        out.joints.push(world.spawn((joint,)));
    }
    Ok(out)
}

/// Which pile160 variant.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PileVariant {
    /// Limp ragdolls.
    Limp,
    /// Every angular axis driven to the T-pose by a 4 Hz, damping-ratio-1 spring.
    Powered,
}

/// Pelvis placements of the 160 ragdolls of `pile160`: 4 x 4 piles, 4 m apart, 10 ragdolls
/// each, lying on their backs, yawed by `2 pi i / 10`, pelvis at height `0.5 + 0.6 i`.
pub fn pile160_placements() -> Vec<Pose> {
    let mut out = Vec::with_capacity(160);
    for px in [-6.0f32, -2.0, 2.0, 6.0] {
        for pz in [-6.0f32, -2.0, 2.0, 6.0] {
            for i in 0..10 {
                let rot = Quat::from_rotation_y(2.0 * PI * i as f32 / 10.0)
                    * Quat::from_rotation_x(-PI / 2.0);
                out.push(Pose::new(Vec3::new(px, 0.5 + 0.6 * i as f32, pz), rot));
            }
        }
    }
    out
}

/// The ground of the benchmark scenes: a static box of half-extents (100, 1, 100), top at y = 0.
pub fn spawn_ground(world: &mut hecs::World) -> hecs::Entity {
    let collider =
        Collider::new(Shape::cuboid(Vec3::new(100.0, 1.0, 100.0))).with_friction(BENCH_FRICTION);
    world.spawn((
        RigidBody::fixed(),
        Pose::from_translation(Vec3::new(0.0, -1.0, 0.0)),
        Velocity::default(),
        collider,
    ))
}

/// A world, its physics context and the entities a report needs.
pub struct Scene {
    /// The ECS world.
    pub world: hecs::World,
    /// The physics context.
    pub context: PhysicsContext,
    /// Dynamic bodies of the scene.
    pub bodies: Vec<hecs::Entity>,
    /// Joints of the scene.
    pub joints: Vec<hecs::Entity>,
}

/// Quality figures of a scene at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SceneQuality {
    /// RMS distance between the two world anchors of each joint (m).
    pub rms_joint_gap: f32,
    /// Largest anchor distance of any joint (m).
    pub peak_joint_gap: f32,
    /// Largest linear speed of a body (m/s).
    pub max_linear_speed: f32,
    /// Largest angular speed of a body (rad/s).
    pub max_angular_speed: f32,
    /// Number of bodies faster than 0.1 m/s.
    pub moving_bodies: usize,
    /// Total kinetic energy (J).
    pub kinetic_energy: f32,
}

impl Scene {
    /// An empty scene with these settings.
    pub fn new(settings: Settings) -> Self {
        Scene {
            world: hecs::World::new(),
            context: PhysicsContext::new(settings),
            bodies: Vec::new(),
            joints: Vec::new(),
        }
    }

    /// One step of `dt` seconds.
    pub fn step(&mut self, dt: f32) -> Result<(), PhysicsError> {
        self.context.step(&mut self.world, dt).map(|_| ())
    }

    /// Total kinetic energy of the scene's bodies (J).
    pub fn kinetic_energy(&self) -> f32 {
        self.quality().kinetic_energy
    }

    /// Joint gaps, speeds and energy right now.
    pub fn quality(&self) -> SceneQuality {
        let mut q = SceneQuality::default();
        for &e in &self.bodies {
            let (Ok(body), Ok(vel), Ok(pose)) = (
                self.world.get::<&RigidBody>(e),
                self.world.get::<&Velocity>(e),
                self.world.get::<&Pose>(e),
            ) else {
                continue;
            };
            let v = vel.linear.length();
            let w = vel.angular.length();
            q.max_linear_speed = q.max_linear_speed.max(v);
            q.max_angular_speed = q.max_angular_speed.max(w);
            if v > 0.1 {
                q.moving_bodies += 1;
            }
            let inertia = body.world_inertia(&pose);
            q.kinetic_energy +=
                0.5 * body.mass() * v * v + 0.5 * vel.angular.dot(inertia * vel.angular);
        }
        let mut sum = 0.0f64;
        let mut n = 0usize;
        for &j in &self.joints {
            let Some(gap) = joint_gap(&self.world, j) else {
                continue;
            };
            sum += (gap as f64) * (gap as f64);
            n += 1;
            q.peak_joint_gap = q.peak_joint_gap.max(gap);
        }
        if n > 0 {
            q.rms_joint_gap = (sum / n as f64).sqrt() as f32;
        }
        q
    }
}

/// Distance between a joint's two world anchors (m), `None` if the joint or a body is gone.
pub fn joint_gap(world: &hecs::World, joint: hecs::Entity) -> Option<f32> {
    let j = world.get::<&Joint>(joint).ok()?;
    let pa = *world.get::<&Pose>(j.body_a).ok()?;
    let pb = *world.get::<&Pose>(j.body_b).ok()?;
    let a = pa.transform_point(j.local_frame_a.position);
    let b = pb.transform_point(j.local_frame_b.position);
    Some((a - b).length())
}

/// The benchmark settings: 4 substeps (or as given), sleeping off.
pub fn bench_settings(substeps: u32) -> Settings {
    Settings {
        substeps,
        sleeping: false,
        ..Settings::default()
    }
}

/// `pile160`: 160 capsule humanoids dropped in 16 piles on the ground box.
pub fn pile160(variant: PileVariant, substeps: u32) -> Scene {
    let mut scene = Scene::new(bench_settings(substeps));
    spawn_ground(&mut scene.world);
    let options = HumanoidOptions {
        powered: (variant == PileVariant::Powered).then_some((4.0, 1.0)),
        can_sleep: false,
        rolling_resistance: 0.0,
    };
    for placement in pile160_placements() {
        let h = spawn_capsule_humanoid(&mut scene.world, &placement, options)
            .expect("the bench humanoid is valid");
        scene.bodies.extend(h.bodies);
        scene.joints.extend(h.joints);
    }
    scene
}

/// Hang variant: one humanoid, pelvis 1 m above its standing height, both hands pinned to
/// fixed points by spherical joints (run 600 steps).
pub fn hang(substeps: u32) -> Scene {
    let mut scene = Scene::new(bench_settings(substeps));
    spawn_ground(&mut scene.world);
    let placement = Pose::from_translation(Vec3::new(0.0, 1.95, 0.0));
    let h = spawn_capsule_humanoid(
        &mut scene.world,
        &placement,
        HumanoidOptions {
            powered: None,
            can_sleep: false,
            rolling_resistance: 0.0,
        },
    )
    .expect("the bench humanoid is valid");
    let parts = capsule_humanoid_parts();
    for (i, part) in parts.iter().enumerate() {
        if !part.name.starts_with("hand") {
            continue;
        }
        let hand = h.bodies[i];
        let hand_pose = *scene.world.get::<&Pose>(hand).expect("spawned");
        let pin_point = hand_pose.position;
        let pin = scene.world.spawn((
            RigidBody::fixed(),
            Pose::from_translation(pin_point),
            Velocity::default(),
        ));
        let joint = Joint::at_world_frame(
            pin,
            &Pose::from_translation(pin_point),
            hand,
            &hand_pose,
            pin_point,
            Quat::IDENTITY,
        );
        scene.joints.push(scene.world.spawn((joint,)));
    }
    scene.bodies.extend(h.bodies);
    scene.joints.extend(h.joints);
    scene
}

/// The capsule humanoid standing in the T-pose, dropped from `height` m above the ground box.
pub fn capsule_humanoid_drop(height: f32) -> Scene {
    let mut scene = Scene::new(Settings::default());
    spawn_ground(&mut scene.world);
    let placement = Pose::from_translation(Vec3::new(0.0, 0.95 + height, 0.0));
    let h = spawn_capsule_humanoid(&mut scene.world, &placement, HumanoidOptions::default())
        .expect("valid");
    scene.bodies.extend(h.bodies);
    scene.joints.extend(h.joints);
    scene
}

/// `count` capsule humanoids lying on their sides in heaps of three (0.5 m apart in height),
/// the heaps 4 m apart along x and every other one 0.3 m back, over the ground box; sleeping
/// off. Thirty make a world past the parallel pair search's and preparation's thresholds
/// (571 colliders, over 256 manifolds once they land), for the thread and allocation tests.
pub fn ragdoll_heaps(count: usize, options: HumanoidOptions) -> Scene {
    let mut scene = Scene::new(Settings {
        sleeping: false,
        ..Settings::default()
    });
    spawn_ground(&mut scene.world);
    for k in 0..count {
        let (heap, level) = (k / 3, k % 3);
        let placement = Pose::new(
            Vec3::new(
                4.0 * heap as f32 + 0.2 * level as f32,
                0.6 + 0.5 * level as f32,
                0.3 * (heap % 2) as f32,
            ),
            Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
        );
        let h = spawn_capsule_humanoid(&mut scene.world, &placement, options).expect("valid");
        scene.bodies.extend(h.bodies);
        scene.joints.extend(h.joints);
    }
    scene
}

/// A stack of `count` boxes of half-extent `half` m on the ground box, with a small gap.
pub fn box_stack(count: usize, half: f32) -> Scene {
    let mut scene = Scene::new(Settings::default());
    spawn_ground(&mut scene.world);
    for i in 0..count {
        let shape = Shape::cuboid(Vec3::splat(half));
        let mp = shape.mass_properties(1000.0).expect("box");
        let body = RigidBody::dynamic()
            .with_mass_properties(mp)
            .expect("valid box");
        let y = half + i as f32 * (2.0 * half + 0.001);
        let e = scene.world.spawn((
            body,
            Pose::from_translation(Vec3::new(0.0, y, 0.0)),
            Velocity::default(),
            Collider::new(shape).with_friction(0.6),
        ));
        scene.bodies.push(e);
    }
    scene
}

/// A 2D pyramid of boxes with `base` boxes in its bottom row.
pub fn pyramid(base: usize, half: f32) -> Scene {
    let mut scene = Scene::new(Settings::default());
    spawn_ground(&mut scene.world);
    for row in 0..base {
        let n = base - row;
        for k in 0..n {
            let x = (k as f32 - (n as f32 - 1.0) * 0.5) * 2.1 * half;
            let y = half + row as f32 * (2.0 * half + 0.001);
            let shape = Shape::cuboid(Vec3::splat(half));
            let mp = shape.mass_properties(1000.0).expect("box");
            let body = RigidBody::dynamic()
                .with_mass_properties(mp)
                .expect("valid box");
            let e = scene.world.spawn((
                body,
                Pose::from_translation(Vec3::new(x, y, 0.0)),
                Velocity::default(),
                Collider::new(shape).with_friction(0.6),
            ));
            scene.bodies.push(e);
        }
    }
    scene
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn humanoid_table_matches_the_spec() {
        let parts = capsule_humanoid_parts();
        assert_eq!(parts.len(), 19);
        let total: f32 = parts.iter().map(|p| p.mass).sum();
        assert!((total - 76.1).abs() < 0.05, "total mass {total}");
        for (i, p) in parts.iter().enumerate() {
            if let Some(parent) = p.parent {
                assert!(parent < i, "parents come first");
            }
        }
    }

    #[test]
    fn pile_has_160_placements() {
        let p = pile160_placements();
        assert_eq!(p.len(), 160);
        // Lying on the back: the humanoid's +Z front turned to +Y.
        let front = p[0].rotation * Vec3::Z;
        assert!((front - Vec3::Y).length() < 1e-5);
    }
}
