//! ECS components of the physics world.
//!
//! A rigid body is an entity with a [`RigidBody`], a [`Pose`] (of the body's origin, world
//! frame) and a [`Velocity`]; it may carry a [`Collider`](crate::Collider) and an
//! [`ExternalForce`]. Joints are entities of their own (see [`Joint`](crate::Joint)).
//! Everything is public data in SI units; [`step`](crate::PhysicsContext::step) checks it
//! before it changes anything.

use glam::{Mat3, Quat, Vec3};

use crate::error::PhysicsError;
use crate::math::{Pose, symmetric_eigen};
use crate::shape::MassProperties;

/// The lightest dynamic body (kg): a milligram. A sanity bound, not a precision limit: a
/// lighter body is a unit mistake (grams given as kilograms scaled twice, say), and beside
/// the kilogram bodies of a character its rows would be conditioned beyond what a
/// sequential-impulse solver resolves.
pub const MIN_MASS: f32 = 1.0e-6;

/// The heaviest dynamic body (kg): a million tonnes; likewise a sanity bound (a target mass
/// of 1e30 kg is a typo) that keeps impulses and energies far inside single precision.
pub const MAX_MASS: f32 = 1.0e9;

/// How a body moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BodyKind {
    /// Moved by forces, contacts and joints.
    Dynamic,
    /// Moved by its velocity alone (set by the user); infinite mass to everything else.
    Kinematic,
    /// Never moves.
    Static,
}

/// Velocity of a body: of its centre of mass, and its angular velocity, both in the world frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Velocity {
    /// Linear velocity of the centre of mass (m/s).
    pub linear: Vec3,
    /// Angular velocity (rad/s).
    pub angular: Vec3,
}

/// Force and torque accumulated on a body for the next step, cleared after it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ExternalForce {
    /// Force at the centre of mass (N), world frame.
    pub force: Vec3,
    /// Torque (N m), world frame.
    pub torque: Vec3,
}

impl ExternalForce {
    /// Adds a force applied at a world point, which also produces a torque about `world_com`.
    pub fn add_force_at_point(&mut self, force: Vec3, world_point: Vec3, world_com: Vec3) {
        self.force += force;
        self.torque += (world_point - world_com).cross(force);
    }
}

/// Where a kinematic body must be at the end of the next step: the step gives it the
/// velocity that takes it there in `dt` (so what it pushes feels that velocity) and ends it
/// exactly on the target. Ignored on dynamic and static bodies; kept until removed, so a body
/// left with the same target stays put.
///
/// ```
/// use marionette_physics::glam::Vec3;
/// use marionette_physics::{KinematicTarget, PhysicsContext, Pose, RigidBody, Settings, Velocity};
///
/// let mut world = hecs::World::new();
/// let platform = world.spawn((RigidBody::kinematic(), Pose::IDENTITY, Velocity::default()));
/// let target = Pose::from_translation(Vec3::new(0.1, 0.0, 0.0));
/// world.insert_one(platform, KinematicTarget { pose: target }).unwrap();
/// let mut physics = PhysicsContext::new(Settings::default());
/// physics.step(&mut world, 0.02).unwrap();
/// assert!((world.get::<&Pose>(platform).unwrap().position.x - 0.1).abs() < 1e-6);
/// // It moved at the velocity that implies: 0.1 m in 0.02 s.
/// assert!((world.get::<&Velocity>(platform).unwrap().linear.x - 5.0).abs() < 1e-3);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KinematicTarget {
    /// The body's pose at the end of the next step (world frame).
    pub pose: Pose,
}

/// Sleep bookkeeping of a body.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SleepState {
    /// True while the body is asleep (not simulated until woken).
    pub sleeping: bool,
    /// How long the body has been slow enough to sleep (s).
    pub idle_time: f32,
}

/// The rigid-body component: kind, mass properties, damping and sleep state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidBody {
    /// How the body moves.
    pub kind: BodyKind,
    mass: f32,
    inv_mass: f32,
    local_com: Vec3,
    principal_inertia: Vec3,
    inv_principal_inertia: Vec3,
    principal_rotation: Quat,
    /// Linear velocity damping (1/s): `v *= 1 / (1 + h c)` per substep.
    pub linear_damping: f32,
    /// Angular velocity damping (1/s).
    pub angular_damping: f32,
    /// Gravity multiplier (1 = normal gravity).
    pub gravity_scale: f32,
    /// Whether the body may fall asleep.
    pub can_sleep: bool,
    /// Sleep state.
    pub sleep: SleepState,
}

impl RigidBody {
    fn with_kind(kind: BodyKind) -> Self {
        RigidBody {
            kind,
            mass: 0.0,
            inv_mass: 0.0,
            local_com: Vec3::ZERO,
            principal_inertia: Vec3::ZERO,
            inv_principal_inertia: Vec3::ZERO,
            principal_rotation: Quat::IDENTITY,
            linear_damping: 0.0,
            angular_damping: 0.0,
            gravity_scale: 1.0,
            can_sleep: true,
            sleep: SleepState::default(),
        }
    }

    /// A dynamic body of 1 kg with the inertia of a 1 kg solid ball of radius 0.1 m; set its
    /// real mass properties with [`with_mass_properties`](Self::with_mass_properties).
    pub fn dynamic() -> Self {
        let mut b = Self::with_kind(BodyKind::Dynamic);
        let i = 0.4 * 1.0 * 0.01;
        b.set_mass_properties_unchecked(1.0, Vec3::ZERO, Vec3::splat(i), Quat::IDENTITY);
        b
    }

    /// A kinematic body.
    pub fn kinematic() -> Self {
        Self::with_kind(BodyKind::Kinematic)
    }

    /// A static body.
    pub fn fixed() -> Self {
        Self::with_kind(BodyKind::Static)
    }

    /// Sets mass, centre of mass and inertia (about the COM, in body axes); checks them.
    ///
    /// ```
    /// use marionette_physics::{RigidBody, Shape};
    /// let mp = Shape::sphere(0.1).mass_properties_with_mass(2.0).unwrap();
    /// let body = RigidBody::dynamic().with_mass_properties(mp).unwrap();
    /// assert_eq!(body.mass(), 2.0);
    /// ```
    pub fn with_mass_properties(mut self, mp: MassProperties) -> Result<Self, PhysicsError> {
        self.set_mass_properties(mp)?;
        Ok(self)
    }

    /// Sets mass properties in place; on error nothing changes.
    pub fn set_mass_properties(&mut self, mp: MassProperties) -> Result<(), PhysicsError> {
        if !(mp.mass >= MIN_MASS && mp.mass <= MAX_MASS) {
            return Err(PhysicsError::InvalidMass(mp.mass));
        }
        if !mp.local_com.is_finite() {
            return Err(PhysicsError::InvalidShape(
                "centre of mass is not finite".into(),
            ));
        }
        let cols = [mp.inertia.x_axis, mp.inertia.y_axis, mp.inertia.z_axis];
        if !cols.iter().all(|c| c.is_finite()) {
            return Err(PhysicsError::InvalidInertia([f32::NAN; 3]));
        }
        let (moments, rot) = symmetric_eigen(mp.inertia);
        let scale = moments.max_element().max(0.0);
        if !(moments.min_element() > 1e-7 * scale) || !(scale > 0.0) || scale > 1.0e12 {
            return Err(PhysicsError::InvalidInertia(moments.to_array()));
        }
        self.set_mass_properties_unchecked(mp.mass, mp.local_com, moments, rot);
        Ok(())
    }

    fn set_mass_properties_unchecked(&mut self, mass: f32, com: Vec3, moments: Vec3, rot: Quat) {
        self.mass = mass;
        self.inv_mass = 1.0 / mass;
        self.local_com = com;
        self.principal_inertia = moments;
        self.inv_principal_inertia = moments.recip();
        self.principal_rotation = rot;
    }

    /// Builder: linear and angular damping (1/s).
    pub fn with_damping(mut self, linear: f32, angular: f32) -> Self {
        self.linear_damping = linear;
        self.angular_damping = angular;
        self
    }

    /// Builder: whether the body may sleep.
    pub fn with_can_sleep(mut self, can_sleep: bool) -> Self {
        self.can_sleep = can_sleep;
        self
    }

    /// Mass (kg); 0 for static and kinematic bodies.
    pub fn mass(&self) -> f32 {
        if self.kind == BodyKind::Dynamic {
            self.mass
        } else {
            0.0
        }
    }

    /// Inverse mass (1/kg); 0 for static and kinematic bodies.
    pub fn inv_mass(&self) -> f32 {
        if self.kind == BodyKind::Dynamic {
            self.inv_mass
        } else {
            0.0
        }
    }

    /// Centre of mass in the body frame (m).
    pub fn local_com(&self) -> Vec3 {
        self.local_com
    }

    /// Principal moments of inertia (kg m^2).
    pub fn principal_inertia(&self) -> Vec3 {
        self.principal_inertia
    }

    /// Inverse principal moments (1/(kg m^2)); zero for static and kinematic bodies.
    pub fn inv_principal_inertia(&self) -> Vec3 {
        if self.kind == BodyKind::Dynamic {
            self.inv_principal_inertia
        } else {
            Vec3::ZERO
        }
    }

    /// Rotation of the principal inertia frame relative to the body frame.
    pub fn principal_rotation(&self) -> Quat {
        self.principal_rotation
    }

    /// World centre of mass for a body at `pose`.
    pub fn world_com(&self, pose: &Pose) -> Vec3 {
        pose.transform_point(self.local_com)
    }

    /// World inverse inertia tensor for a body at `pose`.
    pub fn world_inv_inertia(&self, pose: &Pose) -> Mat3 {
        let r = Mat3::from_quat(pose.rotation * self.principal_rotation);
        r * Mat3::from_diagonal(self.inv_principal_inertia()) * r.transpose()
    }

    /// World inertia tensor for a body at `pose` (kg m^2); zero unless dynamic.
    pub fn world_inertia(&self, pose: &Pose) -> Mat3 {
        if self.kind != BodyKind::Dynamic {
            return Mat3::ZERO;
        }
        let r = Mat3::from_quat(pose.rotation * self.principal_rotation);
        r * Mat3::from_diagonal(self.principal_inertia) * r.transpose()
    }

    /// True when the body is dynamic.
    pub fn is_dynamic(&self) -> bool {
        self.kind == BodyKind::Dynamic
    }
}
