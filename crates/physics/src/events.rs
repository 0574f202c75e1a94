//! Events of a step: contacts that began and ended (with the point, normal and impulse, for
//! sound and damage), joints whose force passed their report threshold or broke, bodies that
//! fell asleep or woke up.
//!
//! Every [`step`](crate::PhysicsContext::step) replaces the list with its own events; take
//! them with [`drain_events`](crate::PhysicsContext::drain_events) after each step. The
//! list's memory is kept, so a world that has stopped changing does not allocate for it.
//! Within a step the
//! order is fixed, so the same inputs give the same list: contacts ended, contacts began (each
//! by pair, smaller entity id first), joint reports and breaks (by joint entity id), then
//! bodies woken and put to sleep (by entity id).
//!
//! A pair **touches** in a step when its contact impulse over the step is positive; a
//! speculative contact (close but not pressing) does not. A pair whose bodies are both asleep
//! or static is not solved, and keeps the state it had.

use glam::Vec3;

/// Something that happened in a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PhysicsEvent {
    /// Two colliders started touching.
    ContactBegan {
        /// The body with the smaller entity id.
        entity_a: hecs::Entity,
        /// The other body.
        entity_b: hecs::Entity,
        /// The contact point that took the largest impulse (world, m).
        point: Vec3,
        /// Contact normal, from `entity_a` towards `entity_b` (world).
        normal: Vec3,
        /// Total normal impulse of the pair over the step (N s).
        impulse: f32,
    },
    /// Two colliders stopped touching (or one of them was despawned).
    ContactEnded {
        /// The body with the smaller entity id.
        entity_a: hecs::Entity,
        /// The other body.
        entity_b: hecs::Entity,
    },
    /// A joint's force or torque was above its [`report_force_above`] threshold.
    ///
    /// [`report_force_above`]: crate::Joint::report_force_above
    JointForce {
        /// The joint entity.
        joint: hecs::Entity,
        /// Magnitude of the constraint force (N), from the last substep's impulse.
        force: f32,
        /// Magnitude of the constraint torque (N m).
        torque: f32,
    },
    /// A joint broke: its force or torque passed [`break_force`] or [`break_torque`]. It is
    /// marked [`broken`](crate::Joint::broken) and no longer acts from the next step.
    ///
    /// [`break_force`]: crate::Joint::break_force
    /// [`break_torque`]: crate::Joint::break_torque
    JointBroke {
        /// The joint entity.
        joint: hecs::Entity,
        /// Magnitude of the constraint force (N).
        force: f32,
        /// Magnitude of the constraint torque (N m).
        torque: f32,
    },
    /// A body woke up.
    Woke {
        /// The body.
        body: hecs::Entity,
    },
    /// A body fell asleep.
    Slept {
        /// The body.
        body: hecs::Entity,
    },
}

/// A pair touching at the end of a step, sorted by `(a, b)` entity bits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Touching {
    pub key: (u64, u64),
    pub entity_a: hecs::Entity,
    pub entity_b: hecs::Entity,
}

/// Thresholds of one prepared joint (infinite when not set).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct JointThresholds {
    pub report_force: f32,
    pub break_force: f32,
    pub break_torque: f32,
}

impl JointThresholds {
    pub fn of(joint: &crate::Joint) -> Self {
        JointThresholds {
            report_force: joint.report_force_above.unwrap_or(f32::INFINITY),
            break_force: joint.break_force.unwrap_or(f32::INFINITY),
            break_torque: joint.break_torque.unwrap_or(f32::INFINITY),
        }
    }

    pub fn any(&self) -> bool {
        self.report_force.is_finite()
            || self.break_force.is_finite()
            || self.break_torque.is_finite()
    }
}
