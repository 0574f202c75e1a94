//! What the solver's arrays cost: bytes per body, per joint and per contact manifold in the
//! arrays a step fills, and the bytes the context's reusable buffers hold.
//!
//! Every array of a step is a `Vec` kept from step to step (cleared, never freed), so once a
//! world stops growing its buffers stop growing too; [`MemoryReport::buffer_bytes`] is their
//! total capacity, which a test holds flat.

use crate::context::{Contact, PhysicsContext};
use crate::solver::body::{BodyIntegration, SolverBody};
use crate::solver::{ContactConstraint, JointConstraint, JointImpulses};

/// Memory figures of a [`PhysicsContext`] after its last step.
///
/// ```
/// use marionette_physics::scenes;
///
/// let mut scene = scenes::box_stack(3, 0.5);
/// scene.step(1.0 / 60.0).unwrap();
/// let m = scene.context.memory_report();
/// assert_eq!(m.bodies, 4); // the ground and three boxes
/// assert!(m.bytes_per_body > 0 && m.buffer_bytes > 0);
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MemoryReport {
    /// Bodies gathered in the last step.
    pub bodies: usize,
    /// Joints solved in the last step.
    pub joints: usize,
    /// Contact manifolds solved in the last step.
    pub manifolds: usize,
    /// Bytes per body in the solver's arrays: the solver body and its integration constants,
    /// once for the step and once in its island group, with the group's id and flag.
    pub bytes_per_body: usize,
    /// Bytes per joint: the prepared constraint (and its copy while grouping), its warm-start
    /// impulses (double-buffered), entity, event thresholds and group bookkeeping.
    pub bytes_per_joint: usize,
    /// Bytes per contact manifold: the prepared constraint (and its copy while grouping), the
    /// cached contact (double-buffered) and group bookkeeping.
    pub bytes_per_manifold: usize,
    /// Total capacity of the context's reusable buffers (bytes; the broadphase's BVH not
    /// counted).
    pub buffer_bytes: usize,
}

/// Capacity in bytes of a vector.
pub(crate) fn capacity_bytes<T>(v: &Vec<T>) -> usize {
    v.capacity() * std::mem::size_of::<T>()
}

impl PhysicsContext {
    /// The memory figures after the last step (see [`MemoryReport`]).
    pub fn memory_report(&self) -> MemoryReport {
        use std::mem::size_of;
        let s = &self.scratch;
        let group_ids = 2 * size_of::<u32>() + size_of::<bool>();
        MemoryReport {
            bodies: s.entities.len(),
            joints: s.joint_constraints.len(),
            manifolds: s.contact_constraints.len(),
            bytes_per_body: 2 * (size_of::<SolverBody>() + size_of::<BodyIntegration>())
                + group_ids,
            bytes_per_joint: 2 * size_of::<JointConstraint>()
                + 2 * (size_of::<u64>() + size_of::<JointImpulses>())
                + size_of::<hecs::Entity>()
                + size_of::<crate::events::JointThresholds>()
                + 4 * size_of::<u32>(),
            bytes_per_manifold: 2 * size_of::<ContactConstraint>()
                + 2 * size_of::<Contact>()
                + 5 * size_of::<u32>(),
            buffer_bytes: s.buffer_bytes()
                + capacity_bytes(&self.contacts)
                + capacity_bytes(&self.apart)
                + self.contact_index.buffer_bytes()
                + capacity_bytes(&self.joint_impulses)
                + capacity_bytes(&self.touching)
                + capacity_bytes(&self.events)
                + self.islands.buffer_bytes(),
        }
    }
}
