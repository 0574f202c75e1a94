//! A character: one spawned ragdoll seen as a whole. This module owns the bookkeeping that
//! controllers and the state need and the rig does not keep: part and joint names, which
//! parts are feet, masses, the facing, which side of each joint carries the load in stance,
//! and the joints' drives as spawned (the baseline the supervisor restores after a
//! controller).

use glam::{Quat, Vec3};
use marionette_physics::{
    Joint, JointMassScale, OrientationDrive, PhysicsContext, Pose, RigidBody,
};
use marionette_rig::ragdoll::{Ragdoll, spawn_ragdoll};
use marionette_rig::settings::{PartShape, RagdollSettings};

use crate::error::ControllerError;

/// The drives of one joint (what a controller may change).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointDrives {
    /// Per-axis drives of the linear axes.
    pub linear: [Option<marionette_physics::Drive>; 3],
    /// Per-axis drives of the angular axes (twist, swing Y, swing Z).
    pub angular: [Option<marionette_physics::Drive>; 3],
    /// The whole-orientation drive.
    pub orientation: Option<OrientationDrive>,
}

/// A drive as it acts in a character's time running `s` times the world's: springs
/// `s` times faster (stiffness x s^2, damping x s), target velocities x s, force limits x s^2.
pub fn time_scaled_drive(d: marionette_physics::Drive, s: f32) -> marionette_physics::Drive {
    marionette_physics::Drive {
        target_position: d.target_position,
        target_velocity: d.target_velocity * s,
        spring: time_scaled_spring(d.spring, s),
        max_force: d.max_force * s * s,
    }
}

/// An orientation drive in a character's time running `s` times the world's (see
/// [`time_scaled_drive`]).
pub fn time_scaled_orientation(d: OrientationDrive, s: f32) -> OrientationDrive {
    OrientationDrive {
        target: d.target,
        target_angular_velocity: d.target_angular_velocity * s,
        spring: time_scaled_spring(d.spring, s),
        max_torque: d.max_torque * s * s,
    }
}

fn time_scaled_spring(spring: marionette_physics::Spring, s: f32) -> marionette_physics::Spring {
    use marionette_physics::Spring;
    match spring {
        Spring::Frequency {
            hertz,
            damping_ratio,
        } => Spring::Frequency {
            hertz: hertz * s,
            damping_ratio,
        },
        Spring::Stiffness { stiffness, damping } => Spring::Stiffness {
            stiffness: stiffness * s * s,
            damping: damping * s,
        },
    }
}

impl JointDrives {
    /// These drives in a character's time running `s` times the world's.
    pub fn time_scaled(&self, s: f32) -> JointDrives {
        JointDrives {
            linear: self.linear.map(|d| d.map(|d| time_scaled_drive(d, s))),
            angular: self.angular.map(|d| d.map(|d| time_scaled_drive(d, s))),
            orientation: self.orientation.map(|d| time_scaled_orientation(d, s)),
        }
    }

    /// The drives of a joint component.
    pub fn of(joint: &Joint) -> Self {
        JointDrives {
            linear: joint.linear.map(|a| a.drive),
            angular: joint.angular.map(|a| a.drive),
            orientation: joint.orientation_drive,
        }
    }

    /// Writes these drives into a joint component (motions and limits are untouched).
    pub fn write_to(&self, joint: &mut Joint) {
        for (axis, d) in joint.linear.iter_mut().zip(self.linear) {
            axis.drive = d;
        }
        for (axis, d) in joint.angular.iter_mut().zip(self.angular) {
            axis.drive = d;
        }
        joint.orientation_drive = self.orientation;
    }

    /// True when no drive is set.
    pub fn is_empty(&self) -> bool {
        self.orientation.is_none()
            && self.linear.iter().all(Option::is_none)
            && self.angular.iter().all(Option::is_none)
    }
}

/// One spawned character: its entities, names and the facts controllers build on.
#[derive(Clone, Debug)]
pub struct Character {
    /// A name for logs and the timeline.
    pub name: String,
    /// Body entities, one per part (parents before children).
    pub bodies: Vec<hecs::Entity>,
    /// Joint entities, one per joint.
    pub joints: Vec<hecs::Entity>,
    /// Canonical part names (`pelvis`, `foot_l`, ...), one per body.
    pub part_names: Vec<String>,
    /// Parent and child part of each joint.
    pub joint_parts: Vec<(usize, usize)>,
    /// Part masses (kg).
    pub part_masses: Vec<f32>,
    /// Parts that stand on the ground: the feet (and toes).
    pub feet: Vec<usize>,
    /// For each joint, whether the support (the feet) lies on the child's side: then the
    /// parent's side is the load the joint carries in stance (legs), else the child's (arms,
    /// spine, head).
    pub support_on_child_side: Vec<bool>,
    /// For each joint, the parts on its child's side (the subtree below the joint).
    pub child_subtree: Vec<Vec<usize>>,
    /// Facing at spawn: rotation about +Y of the model's +Z (rad), counter-clockwise seen
    /// from above.
    pub facing_yaw: f32,
    /// The joints' drives as spawned, restored whenever a controller is deactivated.
    pub baseline_drives: Vec<JointDrives>,
    /// Each foot's sole: its shape's vertices within 3 mm of its lowest at spawn, in the
    /// foot's body frame (in the order of `feet`). Controllers place a foot's centre of
    /// pressure on its sole.
    pub foot_soles: Vec<Vec<Vec3>>,
    /// The spawned ragdoll (bodies, joints and bone-to-part map, for skinning).
    pub ragdoll: Ragdoll,
}

impl Character {
    /// Spawns `settings` standing on a floor at height `floor_y`: the model's lowest hull
    /// point on the floor, its origin over `position_xz` (x, z), turned by `facing_yaw`
    /// about +Y, and detects contacts ([`PhysicsContext::detect_contacts`]) so that the
    /// supervisor's first round sees the feet on the floor: spawn the scenery first.
    ///
    /// Errors: a ragdoll the rig or the physics refuses; a non-finite placement.
    ///
    /// ```
    /// use marionette_controllers::Character;
    /// use marionette_physics::{PhysicsContext, Settings};
    ///
    /// let settings = marionette_rig::humanoid::load_humanoid().unwrap();
    /// let mut world = hecs::World::new();
    /// let mut physics = PhysicsContext::new(Settings::default());
    /// let character = Character::spawn_standing(
    ///     "hero", &mut world, &mut physics, &settings, 0.0, glam::Vec2::ZERO, 0.0,
    /// )
    /// .unwrap();
    /// assert_eq!(character.feet.len(), 2);
    /// ```
    pub fn spawn_standing(
        name: &str,
        world: &mut hecs::World,
        physics: &mut PhysicsContext,
        settings: &RagdollSettings,
        floor_y: f32,
        position_xz: glam::Vec2,
        facing_yaw: f32,
    ) -> Result<Character, ControllerError> {
        let lowest = lowest_point(settings);
        let placement = Pose::new(
            Vec3::new(position_xz.x, floor_y - lowest, position_xz.y),
            Quat::from_rotation_y(facing_yaw),
        );
        if !placement.is_finite() {
            return Err(ControllerError::config(
                "the character's placement is not finite",
            ));
        }
        let ragdoll = spawn_ragdoll(world, physics, settings, &placement)?;
        // Controllers judge the stance from contacts: let them see the feet on the floor
        // before the first step.
        physics.detect_contacts(world)?;
        Character::from_ragdoll(name, world, settings, ragdoll, facing_yaw)
    }

    /// Puts the character in frame `(clip, time)` (animation name, s) of `model` (the model the
    /// settings were built from), turned by its facing about +Y over its current position,
    /// with its lowest point on the floor at `floor_y`, at rest; then refreshes the contacts.
    ///
    /// Errors: no animation of that name, a pose the rig refuses, a non-finite time.
    pub fn place_in_animation(
        &self,
        world: &mut hecs::World,
        physics: &mut PhysicsContext,
        settings: &RagdollSettings,
        model: &marionette_rig::SkinnedModel,
        (clip, time): (&str, f32),
        floor_y: f32,
    ) -> Result<(), ControllerError> {
        if !time.is_finite() {
            return Err(ControllerError::config(format!(
                "the pose time {time} s is not finite"
            )));
        }
        let index = clip_index(model, clip)?;
        let root = *world
            .get::<&Pose>(self.bodies[0])
            .map_err(|_| ControllerError::MissingEntity(self.part_names[0].clone()))?;
        let bone_to_model = marionette_rig::animation::pose_at(model, index, time);
        let facing = Quat::from_rotation_y(self.facing_yaw);
        let placement = Pose::new(Vec3::new(root.position.x, 0.0, root.position.z), facing);
        marionette_rig::ragdoll::place_in_pose(
            world,
            &self.ragdoll,
            settings,
            &bone_to_model,
            &placement,
        )?;
        // Lower (or raise) the whole body onto the floor.
        let mut lowest = f32::INFINITY;
        for &e in &self.bodies {
            let (Ok(c), Ok(p)) = (
                world.get::<&marionette_physics::Collider>(e),
                world.get::<&Pose>(e),
            ) else {
                continue;
            };
            for v in crate::state::collider_vertices(&c) {
                lowest = lowest.min(p.transform_point(v).y);
            }
        }
        if lowest.is_finite() {
            for &e in &self.bodies {
                if let Ok(mut p) = world.get::<&mut Pose>(e) {
                    p.position.y += floor_y - lowest;
                }
            }
        }
        physics.detect_contacts(world)?;
        Ok(())
    }

    /// Puts the character in frame `(clip, time)` of `model`, placed in the world by
    /// `placement` (the model's origin and facing), moving as the animation moves it plus
    /// the placement's own motion: `velocity` is the placement's linear velocity (m/s) and
    /// angular velocity (rad/s, about the placement's origin), both world frame. So a running
    /// character handed to the ragdoll when it is shot keeps its momentum instead of dropping
    /// straight down. Velocities come from the poses at `time - h` and `time`, h = 1/480 s
    /// (the animation's own velocity to well under 1 % for motion slower than h allows).
    /// Refreshes the contacts.
    ///
    /// Errors: no animation of that name, a pose the rig refuses, a non-finite time, pose or
    /// velocity.
    #[allow(clippy::too_many_arguments)]
    pub fn place_in_motion(
        &self,
        world: &mut hecs::World,
        physics: &mut PhysicsContext,
        settings: &RagdollSettings,
        model: &marionette_rig::SkinnedModel,
        (clip, time): (&str, f32),
        placement: &Pose,
        (linear, angular): (Vec3, Vec3),
    ) -> Result<(), ControllerError> {
        if !(time.is_finite() && placement.is_finite() && linear.is_finite() && angular.is_finite())
        {
            return Err(ControllerError::config(format!(
                "placing in motion at {time} s, {placement:?}, velocity {linear} / {angular}: \
                 every number must be finite"
            )));
        }
        let index = clip_index(model, clip)?;
        const H: f32 = 1.0 / 480.0;
        let current = marionette_rig::animation::pose_at(model, index, time);
        let previous = marionette_rig::animation::pose_at(model, index, time - H);
        // Where the placement was h ago: back along its velocity and rotation.
        let turn = Quat::from_scaled_axis(-angular * H);
        let placement_previous = Pose::new(
            placement.position - linear * H,
            (turn * placement.rotation).normalize(),
        );
        marionette_rig::ragdoll::place_in_motion(
            world,
            &self.ragdoll,
            settings,
            (&previous, &placement_previous),
            (&current, placement),
            H,
        )?;
        physics.detect_contacts(world)?;
        Ok(())
    }

    /// Scales gravity on every body of the character (1: normal; 0: weightless). Errors: a
    /// scale that is not finite, a missing body.
    pub fn set_gravity_scale(
        &self,
        world: &mut hecs::World,
        scale: f32,
    ) -> Result<(), ControllerError> {
        if !scale.is_finite() {
            return Err(ControllerError::config(format!(
                "gravity scale {scale} is not finite"
            )));
        }
        for (i, &e) in self.bodies.iter().enumerate() {
            world
                .get::<&mut marionette_physics::RigidBody>(e)
                .map_err(|_| ControllerError::MissingEntity(self.part_names[i].clone()))?
                .gravity_scale = scale;
        }
        Ok(())
    }

    /// The mass-ratio conditioning switch: with `Some(max_ratio)` every joint of the character
    /// sees the heavier of its two parts as at most `max_ratio` times the lighter (see
    /// [`JointMassScale`], set on each joint from the parts' masses); `None` turns it off (the
    /// true masses, the default).
    ///
    /// What it buys: a heavy body held by light ones stays together at fewer substeps. The
    /// shipped humanoid hanging by its kinematic hands at 4 substeps: RMS joint gap 6.6 mm
    /// without, 3.5 mm at a ratio of 4 (peak 15.9 -> 6.8 mm); at 12 substeps 2.5 -> 1.4 mm.
    /// What it costs: joints stop conserving momentum while they carry load. The same body
    /// spun rigidly at 6 rad/s in zero gravity gains about 1.4 m/s of centre-of-mass velocity
    /// over 3 s at a ratio of 4 (0.17 m/s at 10) from nothing; without conditioning it keeps
    /// its momentum to 1e-4 N s. A character standing on its feet suffers from that: the legs
    /// pass on less of the body's weight than it has, and at 4 substeps the balance controller
    /// loses the shipped humanoid within 2 s at ratios of 4 or less (it stood the 10 s of the
    /// test at 10, and to 9.75 s without). So it suits characters held or moved from outside
    /// (hung, carried, animated from the hips), not free flight or standing. Drives and
    /// contacts always see the true masses. Unlike the rig's build-time
    /// [`condition_mass_ratios`](marionette_rig::build::condition_mass_ratios), which changes
    /// the parts' real masses (and so the motion), this changes only how the solver weighs the
    /// joints, and can be switched at any time.
    ///
    /// ```
    /// use marionette_controllers::{Character, character_settings};
    /// use marionette_controllers::scene::load_model;
    /// use marionette_physics::{Joint, PhysicsContext, glam::Vec2};
    ///
    /// let (_, settings) = load_model("humanoid", None, None).unwrap();
    /// let mut world = hecs::World::new();
    /// let mut physics = PhysicsContext::new(character_settings());
    /// let ch = Character::spawn_standing("a", &mut world, &mut physics, &settings, 0.0, Vec2::ZERO, 0.0)
    ///     .unwrap();
    /// ch.set_mass_conditioning(&mut world, Some(4.0)).unwrap();
    /// let conditioned = ch.joints.iter().filter(|&&j| !world.get::<&Joint>(j).unwrap().mass_scale.is_none());
    /// assert!(conditioned.count() > 0);
    /// ch.set_mass_conditioning(&mut world, None).unwrap();
    /// assert!(ch.joints.iter().all(|&j| world.get::<&Joint>(j).unwrap().mass_scale.is_none()));
    /// ```
    ///
    /// Errors: a ratio that is not finite or below 1, a missing joint.
    pub fn set_mass_conditioning(
        &self,
        world: &mut hecs::World,
        max_ratio: Option<f32>,
    ) -> Result<(), ControllerError> {
        if let Some(r) = max_ratio
            && !(r.is_finite() && r >= 1.0)
        {
            return Err(ControllerError::config(format!(
                "mass-ratio conditioning {r}: the largest ratio must be finite and at least 1"
            )));
        }
        for (j, &e) in self.joints.iter().enumerate() {
            let (parent, child) = self.joint_parts[j];
            let scale = match max_ratio {
                Some(r) => JointMassScale::conditioned(
                    self.part_masses[parent],
                    self.part_masses[child],
                    r,
                ),
                None => JointMassScale::NONE,
            };
            let mut joint = world.get::<&mut Joint>(e).map_err(|_| {
                ControllerError::MissingEntity(format!(
                    "joint {j} ({} - {})",
                    self.part_names[parent], self.part_names[child]
                ))
            })?;
            // The rig's joints name the parent as body A.
            joint.mass_scale = if joint.body_a == self.bodies[parent] {
                scale
            } else {
                JointMassScale {
                    inv_mass_a: scale.inv_mass_b,
                    inv_inertia_a: scale.inv_inertia_b,
                    inv_mass_b: scale.inv_mass_a,
                    inv_inertia_b: scale.inv_inertia_a,
                }
            };
        }
        Ok(())
    }

    /// Wraps a ragdoll already spawned from `settings`.
    ///
    /// Errors: an entity of the ragdoll is missing from `world`, or the ragdoll does not match
    /// the settings.
    pub fn from_ragdoll(
        name: &str,
        world: &hecs::World,
        settings: &RagdollSettings,
        ragdoll: Ragdoll,
        facing_yaw: f32,
    ) -> Result<Character, ControllerError> {
        if ragdoll.bodies.len() != settings.parts.len()
            || ragdoll.joints.len() != settings.joints.len()
        {
            return Err(ControllerError::config(
                "the ragdoll does not match its settings",
            ));
        }
        let part_names: Vec<String> = settings.parts.iter().map(|p| p.name.clone()).collect();
        let mut part_masses = Vec::with_capacity(ragdoll.bodies.len());
        for (i, &e) in ragdoll.bodies.iter().enumerate() {
            let body = world
                .get::<&RigidBody>(e)
                .map_err(|_| ControllerError::MissingEntity(part_names[i].clone()))?;
            part_masses.push(body.mass());
        }
        let mut baseline_drives = Vec::with_capacity(ragdoll.joints.len());
        for (i, &e) in ragdoll.joints.iter().enumerate() {
            let joint = world
                .get::<&Joint>(e)
                .map_err(|_| ControllerError::MissingEntity(format!("joint {i}")))?;
            baseline_drives.push(JointDrives::of(&joint));
        }
        let joint_parts: Vec<(usize, usize)> = settings
            .joints
            .iter()
            .map(|j| (j.parent, j.child))
            .collect();
        let feet: Vec<usize> = part_names
            .iter()
            .enumerate()
            .filter(|(_, n)| n.starts_with("foot") || n.starts_with("toe"))
            .map(|(i, _)| i)
            .collect();
        let n = part_names.len();
        let mut children = vec![Vec::new(); n];
        for &(p, c) in &joint_parts {
            if p < n && c < n {
                children[p].push(c);
            }
        }
        let child_subtree: Vec<Vec<usize>> = joint_parts
            .iter()
            .map(|&(_, c)| {
                let mut out = Vec::new();
                let mut stack = vec![c];
                while let Some(k) = stack.pop() {
                    if k < n && !out.contains(&k) {
                        out.push(k);
                        stack.extend(children[k].iter().copied());
                    }
                }
                out.sort_unstable();
                out
            })
            .collect();
        let foot_soles = feet
            .iter()
            .map(|&f| sole_of(world, ragdoll.bodies[f]))
            .collect();
        let support_on_child_side = child_subtree
            .iter()
            .map(|sub| sub.iter().any(|k| feet.contains(k)))
            .collect();
        Ok(Character {
            name: name.to_owned(),
            bodies: ragdoll.bodies.clone(),
            joints: ragdoll.joints.clone(),
            part_names,
            joint_parts,
            part_masses,
            feet,
            support_on_child_side,
            child_subtree,
            facing_yaw,
            baseline_drives,
            foot_soles,
            ragdoll,
        })
    }

    /// Total mass (kg).
    pub fn total_mass(&self) -> f32 {
        self.part_masses.iter().sum()
    }

    /// Index of the part named `name`.
    pub fn part(&self, name: &str) -> Option<usize> {
        self.part_names.iter().position(|n| n == name)
    }

    /// Index of the part named `name`, or [`ControllerError::MissingBody`].
    pub fn require_part(&self, name: &str) -> Result<usize, ControllerError> {
        self.part(name)
            .ok_or_else(|| ControllerError::MissingBody(name.to_owned()))
    }

    /// Index of the joint whose child is part `child`.
    pub fn joint_of_child(&self, child: usize) -> Option<usize> {
        self.joint_parts.iter().position(|&(_, c)| c == child)
    }

    /// The name of a joint: its child part's name.
    pub fn joint_name(&self, joint: usize) -> &str {
        &self.part_names[self.joint_parts[joint].1]
    }

    /// Whether `entity` is one of this character's bodies.
    pub fn owns_body(&self, entity: hecs::Entity) -> bool {
        self.bodies.contains(&entity)
    }

    /// The character's facing direction in the world (horizontal unit vector).
    pub fn facing(&self) -> Vec3 {
        Quat::from_rotation_y(self.facing_yaw) * Vec3::Z
    }

    /// The horizontal direction `degrees` counter-clockwise (seen from above) from the facing.
    pub fn direction(&self, degrees: f32) -> Vec3 {
        Quat::from_rotation_y(self.facing_yaw + degrees.to_radians()) * Vec3::Z
    }
}

/// The vertices of a body's polytope collider within 3 mm of its lowest (world Y), in the
/// body's frame.
fn sole_of(world: &hecs::World, body: hecs::Entity) -> Vec<Vec3> {
    let (Ok(collider), Ok(pose)) = (
        world.get::<&marionette_physics::Collider>(body),
        world.get::<&Pose>(body),
    ) else {
        return Vec::new();
    };
    let in_body = crate::state::collider_vertices(&collider);
    let lowest = in_body
        .iter()
        .map(|&v| pose.transform_point(v).y)
        .fold(f32::INFINITY, f32::min);
    in_body
        .into_iter()
        .filter(|&v| pose.transform_point(v).y < lowest + 0.003)
        .collect()
}

/// Lowest point of the ragdoll's shapes in model space at the bind pose (m).
pub fn lowest_point(settings: &RagdollSettings) -> f32 {
    let mut lowest = f32::INFINITY;
    for part in &settings.parts {
        let pose = part.body_frame.to_pose();
        match &part.shape {
            PartShape::Hull { points } => {
                for p in points {
                    lowest = lowest.min(pose.transform_point(*p).y);
                }
            }
            PartShape::Capsule {
                half_height,
                radius,
                center,
            } => {
                for s in [-*half_height, *half_height] {
                    let end = *center + Vec3::X * s;
                    lowest = lowest.min(pose.transform_point(end).y - radius);
                }
            }
        }
    }
    if lowest.is_finite() { lowest } else { 0.0 }
}

/// The index of the animation named `clip`, or an error that lists the model's animations.
pub(crate) fn clip_index(
    model: &marionette_rig::SkinnedModel,
    clip: &str,
) -> Result<usize, ControllerError> {
    model
        .animations
        .iter()
        .position(|a| a.name == clip)
        .ok_or_else(|| {
            let names: Vec<&str> = model.animations.iter().map(|a| a.name.as_str()).collect();
            ControllerError::config(format!(
                "the model has no animation '{clip}' (it has: {})",
                names.join(", ")
            ))
        })
}
