//! Snapshot and restore of the whole physics state.
//!
//! A [`PhysicsSnapshot`] holds every body's components (rigid body with its sleep state, pose,
//! velocity, accumulated force, collider), every joint, and the context's persistent state
//! (contact cache with its warm-start impulses, joint impulses, pair exclusions, step count,
//! settings). Restoring it into the same world makes the simulation continue bit-identically
//! to the original: the step's scratch data is rebuilt from these every step.

use std::collections::BTreeSet;

use crate::collider::Collider;
use crate::components::{ExternalForce, RigidBody, Velocity};
use crate::context::{Contact, PhysicsContext};
use crate::error::PhysicsError;
use crate::events::Touching;
use crate::joint::Joint;
use crate::math::Pose;
use crate::settings::Settings;
use crate::solver::JointImpulses;

/// One body's saved components.
#[derive(Clone, Debug)]
struct BodyState {
    entity: hecs::Entity,
    body: RigidBody,
    pose: Pose,
    velocity: Velocity,
    force: Option<ExternalForce>,
    collider: Option<Collider>,
}

/// The whole physics state of a world and its context at one instant.
#[derive(Clone, Debug)]
pub struct PhysicsSnapshot {
    bodies: Vec<BodyState>,
    joints: Vec<(hecs::Entity, Joint)>,
    contacts: Vec<Contact>,
    joint_impulses: Vec<(u64, JointImpulses)>,
    excluded_pairs: BTreeSet<(u64, u64)>,
    touching: Vec<Touching>,
    step_count: u64,
    settings: Settings,
}

impl PhysicsSnapshot {
    /// Number of bodies saved.
    pub fn body_count(&self) -> usize {
        self.bodies.len()
    }

    /// Number of joints saved.
    pub fn joint_count(&self) -> usize {
        self.joints.len()
    }
}

impl PhysicsContext {
    /// Saves the physics state of `world` and of this context.
    ///
    /// ```
    /// # use marionette_physics::scenes;
    /// let mut scene = scenes::box_stack(3, 0.5);
    /// scene.step(1.0 / 60.0).unwrap();
    /// let saved = scene.context.snapshot(&scene.world);
    /// scene.step(1.0 / 60.0).unwrap();
    /// scene.context.restore(&mut scene.world, &saved).unwrap();
    /// assert_eq!(scene.context.step_count(), 1);
    /// ```
    pub fn snapshot(&self, world: &hecs::World) -> PhysicsSnapshot {
        let mut bodies = Vec::new();
        for (entity, body, pose, velocity, force, collider) in world
            .query::<(
                hecs::Entity,
                &RigidBody,
                &Pose,
                &Velocity,
                Option<&ExternalForce>,
                Option<&Collider>,
            )>()
            .iter()
        {
            bodies.push(BodyState {
                entity,
                body: *body,
                pose: *pose,
                velocity: *velocity,
                force: force.copied(),
                collider: collider.cloned(),
            });
        }
        let joints = world
            .query::<(hecs::Entity, &Joint)>()
            .iter()
            .map(|(e, j)| (e, j.clone()))
            .collect();
        PhysicsSnapshot {
            bodies,
            joints,
            contacts: self.contacts.clone(),
            joint_impulses: self.joint_impulses.clone(),
            excluded_pairs: self.excluded_pairs.clone(),
            touching: self.touching.clone(),
            step_count: self.step_count,
            settings: self.settings,
        }
    }

    /// Restores a snapshot taken from this world. Every saved entity must still exist (with a
    /// rigid body, or a joint); otherwise nothing is changed and an error says which is missing.
    pub fn restore(
        &mut self,
        world: &mut hecs::World,
        snapshot: &PhysicsSnapshot,
    ) -> Result<(), PhysicsError> {
        for b in &snapshot.bodies {
            if world.get::<&RigidBody>(b.entity).is_err() {
                return Err(PhysicsError::SnapshotMismatch(format!(
                    "body {:?} is gone",
                    b.entity
                )));
            }
        }
        for (e, _) in &snapshot.joints {
            if world.get::<&Joint>(*e).is_err() {
                return Err(PhysicsError::SnapshotMismatch(format!(
                    "joint {e:?} is gone"
                )));
            }
        }
        for b in &snapshot.bodies {
            // Checked above: these lookups cannot fail.
            if let Ok((body, pose, velocity)) =
                world.query_one_mut::<(&mut RigidBody, &mut Pose, &mut Velocity)>(b.entity)
            {
                *body = b.body;
                *pose = b.pose;
                *velocity = b.velocity;
            }
            match b.force {
                Some(f) => {
                    let _ = world.insert_one(b.entity, f);
                }
                None => {
                    let _ = world.remove_one::<ExternalForce>(b.entity);
                }
            }
            match &b.collider {
                Some(c) => {
                    let _ = world.insert_one(b.entity, c.clone());
                }
                None => {
                    let _ = world.remove_one::<Collider>(b.entity);
                }
            }
        }
        for (e, j) in &snapshot.joints {
            if let Ok(mut joint) = world.get::<&mut Joint>(*e) {
                *joint = j.clone();
            }
        }
        self.contacts = snapshot.contacts.clone();
        self.contact_index.rebuild(&self.contacts);
        // The apart cache only saves work (it never changes a result): start it afresh.
        self.apart.clear();
        self.joint_impulses = snapshot.joint_impulses.clone();
        self.excluded_pairs = snapshot.excluded_pairs.clone();
        self.touching = snapshot.touching.clone();
        // Events belong to the run they happened in.
        self.events.clear();
        self.step_count = snapshot.step_count;
        self.settings = snapshot.settings;
        Ok(())
    }
}

/// A hash (FNV-1a over the bits) of every body's pose and velocity, in entity order (so it
/// does not depend on how hecs happens to lay the components out): equal hashes mean
/// bit-identical states.
pub fn state_hash(world: &hecs::World) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut feed = |x: f32| {
        for byte in x.to_bits().to_le_bytes() {
            h ^= byte as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    let mut q = world
        .query::<(hecs::Entity, &Pose, &Velocity)>()
        .with::<&RigidBody>();
    let mut bodies: Vec<(u64, Pose, Velocity)> = q
        .iter()
        .map(|(e, pose, vel)| (e.to_bits().get(), *pose, *vel))
        .collect();
    bodies.sort_unstable_by_key(|b| b.0);
    for (_, pose, vel) in bodies {
        for x in pose
            .position
            .to_array()
            .into_iter()
            .chain(pose.rotation.to_array())
            .chain(vel.linear.to_array())
            .chain(vel.angular.to_array())
        {
            feed(x);
        }
    }
    h
}
