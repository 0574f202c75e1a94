//! The 6-DOF joint component and its configuration.
//!
//! A joint is an entity of its own that names two bodies. Each body carries a frame
//! (`local_frame_a`, `local_frame_b`, in that body's frame); at spawn the two frames usually
//! coincide in the world. The joint constrains frame B relative to frame A:
//!
//! - **Linear axes** X, Y, Z of frame A: the offset of B's origin from A's origin.
//! - **Angular axes**: the rotation of frame B in frame A is split as `swing * twist`, the
//!   twist about frame X (along the child bone), the swing about Y and Z. Twist is limited
//!   about X, swing either per axis (a pyramid, on the swing's rotation vector) or by an
//!   elliptical cone. Ranges are asymmetric, in radians, and may span more than 180 degrees.
//!
//! Each axis is [`AxisMotion::Free`], `Locked` or `Limited`, and may carry a [`Drive`].
//! A whole-orientation [`OrientationDrive`] drives all three angular axes to a target
//! rotation (a controller's pose target).

use glam::{Quat, Vec3};

use crate::math::Pose;

/// How a joint axis may move.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AxisMotion {
    /// No constraint.
    Free,
    /// Held at zero.
    Locked,
    /// Kept within `[min, max]` (m or rad); predictive, always-on limit rows.
    Limited {
        /// Lower bound (m or rad).
        min: f32,
        /// Upper bound (m or rad).
        max: f32,
    },
}

/// The spring of a drive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Spring {
    /// Frequency (Hz) and damping ratio: the same response whatever the bodies' masses.
    Frequency {
        /// Natural frequency (Hz); 0 gives a pure velocity drive.
        hertz: f32,
        /// Damping ratio (1 = critical).
        damping_ratio: f32,
    },
    /// Absolute stiffness (N/m or N m/rad) and damping (N s/m or N m s/rad).
    Stiffness {
        /// Stiffness.
        stiffness: f32,
        /// Damping.
        damping: f32,
    },
}

/// A drive (motor) on one axis: an implicit spring towards a target position and velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Drive {
    /// Target position (m or rad).
    pub target_position: f32,
    /// Target velocity (m/s or rad/s).
    pub target_velocity: f32,
    /// The spring.
    pub spring: Spring,
    /// Largest force or torque the drive may apply (N or N m).
    pub max_force: f32,
}

impl Drive {
    /// A position drive by frequency (Hz) and damping ratio, unbounded force.
    pub fn position(target: f32, hertz: f32, damping_ratio: f32) -> Self {
        Drive {
            target_position: target,
            target_velocity: 0.0,
            spring: Spring::Frequency {
                hertz,
                damping_ratio,
            },
            max_force: f32::INFINITY,
        }
    }

    /// A velocity drive (a motor) with a force cap: pure damping towards `target_velocity`.
    pub fn velocity(target_velocity: f32, max_force: f32) -> Self {
        Drive {
            target_position: 0.0,
            target_velocity,
            spring: Spring::Stiffness {
                stiffness: 0.0,
                damping: f32::INFINITY,
            },
            max_force,
        }
    }
}

/// One axis of the joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointAxis {
    /// The motion allowed.
    pub motion: AxisMotion,
    /// An optional drive.
    pub drive: Option<Drive>,
}

impl JointAxis {
    /// A free axis.
    pub const FREE: JointAxis = JointAxis {
        motion: AxisMotion::Free,
        drive: None,
    };
    /// A locked axis.
    pub const LOCKED: JointAxis = JointAxis {
        motion: AxisMotion::Locked,
        drive: None,
    };

    /// A limited axis.
    pub fn limited(min: f32, max: f32) -> Self {
        JointAxis {
            motion: AxisMotion::Limited { min, max },
            drive: None,
        }
    }
}

/// How the swing (about Y and Z) is limited when those axes are `Limited`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SwingLimit {
    /// Each of the swing's rotation-vector components in its own range (a pyramid).
    #[default]
    Pyramid,
    /// An elliptical cone through the symmetric half-ranges `max(|min|, |max|)` of Y and Z,
    /// centred on zero.
    Cone,
}

/// A drive of the whole relative orientation towards a target (all three angular axes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrientationDrive {
    /// Target rotation of frame B in frame A.
    pub target: Quat,
    /// Target relative angular velocity, in frame A (rad/s).
    pub target_angular_velocity: Vec3,
    /// The spring.
    pub spring: Spring,
    /// Largest torque per axis (N m).
    pub max_torque: f32,
}

/// A 6-DOF joint between two bodies, as an entity of its own.
///
/// ```
/// use marionette_physics::{Joint, JointAxis, Pose};
/// # let mut world = hecs::World::new();
/// # let a = world.spawn(()); let b = world.spawn(());
/// // A hinge about frame X with a 0..2 rad range; the linear axes are locked.
/// let joint = Joint::spherical(a, b, Pose::IDENTITY, Pose::IDENTITY)
///     .with_angular([JointAxis::limited(0.0, 2.0), JointAxis::LOCKED, JointAxis::LOCKED]);
/// world.spawn((joint,));
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// First body (the parent in a rig).
    pub body_a: hecs::Entity,
    /// Second body (the child in a rig).
    pub body_b: hecs::Entity,
    /// Joint frame in body A's frame.
    pub local_frame_a: Pose,
    /// Joint frame in body B's frame.
    pub local_frame_b: Pose,
    /// Linear axes X, Y, Z of frame A.
    pub linear: [JointAxis; 3],
    /// Angular axes: twist (X), swing Y, swing Z.
    pub angular: [JointAxis; 3],
    /// How limited swing axes are combined.
    pub swing_limit: SwingLimit,
    /// Optional whole-orientation drive, solved with the per-axis drives.
    pub orientation_drive: Option<OrientationDrive>,
    /// Whether the two bodies still collide with each other (default false).
    pub collide_connected: bool,
    /// The joint breaks when its constraint force passes this (N): it is marked
    /// [`broken`](Self::broken) and a [`JointBroke`](crate::PhysicsEvent::JointBroke) event
    /// is sent. `None`: unbreakable.
    pub break_force: Option<f32>,
    /// As [`break_force`](Self::break_force), for the constraint torque (N m).
    pub break_torque: Option<f32>,
    /// A [`JointForce`](crate::PhysicsEvent::JointForce) event is sent in every step whose
    /// constraint force passes this (N). `None`: no reports.
    pub report_force_above: Option<f32>,
    /// Set when the joint broke: a broken joint is not solved and its bodies collide again.
    /// Clear it to mend the joint.
    pub broken: bool,
}

impl Joint {
    /// A ball joint: linear axes locked, angular axes free.
    pub fn spherical(
        body_a: hecs::Entity,
        body_b: hecs::Entity,
        local_frame_a: Pose,
        local_frame_b: Pose,
    ) -> Self {
        Joint {
            body_a,
            body_b,
            local_frame_a,
            local_frame_b,
            linear: [JointAxis::LOCKED; 3],
            angular: [JointAxis::FREE; 3],
            swing_limit: SwingLimit::Pyramid,
            orientation_drive: None,
            collide_connected: false,
            break_force: None,
            break_torque: None,
            report_force_above: None,
            broken: false,
        }
    }

    /// A fixed joint: every axis locked.
    pub fn fixed(
        body_a: hecs::Entity,
        body_b: hecs::Entity,
        local_frame_a: Pose,
        local_frame_b: Pose,
    ) -> Self {
        Joint {
            angular: [JointAxis::LOCKED; 3],
            ..Self::spherical(body_a, body_b, local_frame_a, local_frame_b)
        }
    }

    /// A joint whose frames coincide at `world_anchor` with the world axes rotated by
    /// `world_rotation`, for two bodies at `pose_a` and `pose_b` (as spawned).
    pub fn at_world_frame(
        body_a: hecs::Entity,
        pose_a: &Pose,
        body_b: hecs::Entity,
        pose_b: &Pose,
        world_anchor: Vec3,
        world_rotation: Quat,
    ) -> Self {
        let frame = Pose::new(world_anchor, world_rotation);
        Self::spherical(
            body_a,
            body_b,
            pose_a.inverse().mul_pose(&frame),
            pose_b.inverse().mul_pose(&frame),
        )
    }

    /// Builder: the linear axes.
    pub fn with_linear(mut self, axes: [JointAxis; 3]) -> Self {
        self.linear = axes;
        self
    }

    /// Builder: the angular axes (twist X, swing Y, swing Z).
    pub fn with_angular(mut self, axes: [JointAxis; 3]) -> Self {
        self.angular = axes;
        self
    }

    /// Builder: the swing limit shape.
    pub fn with_swing_limit(mut self, swing: SwingLimit) -> Self {
        self.swing_limit = swing;
        self
    }

    /// Builder: break at a force (N) or a torque (N m) above these (`None`: never).
    pub fn with_break_limits(mut self, force: Option<f32>, torque: Option<f32>) -> Self {
        self.break_force = force;
        self.break_torque = torque;
        self
    }

    /// Builder: report the steps whose force passes `force` (N).
    pub fn with_force_report(mut self, force: f32) -> Self {
        self.report_force_above = Some(force);
        self
    }

    /// Builder: the orientation drive.
    pub fn with_orientation_drive(mut self, drive: OrientationDrive) -> Self {
        self.orientation_drive = Some(drive);
        self
    }

    /// Builder: whether the two bodies collide.
    pub fn with_collide_connected(mut self, collide: bool) -> Self {
        self.collide_connected = collide;
        self
    }
}
