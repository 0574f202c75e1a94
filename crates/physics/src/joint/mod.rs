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
    /// Target relative angular velocity of B with respect to A (rad/s), in the target frame
    /// (frame A turned by `target`): the drive's rows are that frame's axes. For a target
    /// moving as `q(t)`, that is the body-form rate `2 log(conj(q) dq)/dt`.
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
    /// How this joint's rows see the two bodies' masses (default: as they are). See
    /// [`JointMassScale`].
    pub mass_scale: JointMassScale,
}

/// Scales of the inverse masses and inertias with which one joint's hard rows (locked axes,
/// limits) see its two bodies.
///
/// A sequential-impulse solver converges slowly where a heavy body hangs on light ones (a
/// 70 kg body on 0.45 kg hands): each pass moves the light bodies and barely the heavy one,
/// so the chain stays stretched. Seeing the heavy body as lighter *in this joint only* (a
/// scale above 1 on its inverse mass and inertia) lets one pass share the correction as if
/// the masses were closer. Only the ratio of the two sides' scales changes the motion.
///
/// The price is momentum: the joint's equal and opposite impulse then changes the two bodies'
/// momenta by different amounts whenever the joint carries load. A conditioned joint holding
/// a weight still passes on only `1 / scale` of it (the weight is held, the body above feels
/// less), and a spinning pair's centre of mass drifts; a joint without load is exact. Drives
/// and every other constraint on the same bodies see the true masses. Other engines know the
/// same trade as joint mass or inverse-mass scaling.
///
/// All four scales are dimensionless, finite and non-negative; 0 makes the joint see that
/// body as immovable. [`JointMassScale::conditioned`] picks them from the two masses and a
/// largest ratio.
///
/// ```
/// use marionette_physics::JointMassScale;
/// // A 30 kg body on a 1 kg one, conditioned to at most 4:1.
/// let s = JointMassScale::conditioned(30.0, 1.0, 4.0);
/// assert_eq!(s.inv_mass_b, 1.0);
/// assert!((30.0 / s.inv_mass_a - 4.0).abs() < 1e-5);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointMassScale {
    /// Scale of body A's inverse mass.
    pub inv_mass_a: f32,
    /// Scale of body A's inverse inertia.
    pub inv_inertia_a: f32,
    /// Scale of body B's inverse mass.
    pub inv_mass_b: f32,
    /// Scale of body B's inverse inertia.
    pub inv_inertia_b: f32,
}

impl Default for JointMassScale {
    fn default() -> Self {
        Self::NONE
    }
}

impl JointMassScale {
    /// The bodies as they are.
    pub const NONE: JointMassScale = JointMassScale {
        inv_mass_a: 1.0,
        inv_inertia_a: 1.0,
        inv_mass_b: 1.0,
        inv_inertia_b: 1.0,
    };

    /// The scales that make the joint see the heavier of two bodies of `mass_a` and `mass_b`
    /// (kg) as at most `max_ratio` times the lighter (its inverse mass and inertia scaled by
    /// `mass_ratio / max_ratio`); [`NONE`](Self::NONE) when the ratio is already within it,
    /// when either mass is not positive and finite (a static or kinematic side), or when
    /// `max_ratio` is not finite and at least 1.
    pub fn conditioned(mass_a: f32, mass_b: f32, max_ratio: f32) -> JointMassScale {
        let valid = |m: f32| m.is_finite() && m > 0.0;
        if !(valid(mass_a) && valid(mass_b) && max_ratio.is_finite() && max_ratio >= 1.0) {
            return Self::NONE;
        }
        let ratio = mass_a.max(mass_b) / mass_a.min(mass_b);
        if ratio <= max_ratio {
            return Self::NONE;
        }
        let scale = ratio / max_ratio;
        if mass_a > mass_b {
            JointMassScale {
                inv_mass_a: scale,
                inv_inertia_a: scale,
                ..Self::NONE
            }
        } else {
            JointMassScale {
                inv_mass_b: scale,
                inv_inertia_b: scale,
                ..Self::NONE
            }
        }
    }

    /// True when every scale is 1.
    pub fn is_none(&self) -> bool {
        *self == Self::NONE
    }

    /// True when every scale is finite and non-negative.
    pub fn is_valid(&self) -> bool {
        [
            self.inv_mass_a,
            self.inv_inertia_a,
            self.inv_mass_b,
            self.inv_inertia_b,
        ]
        .iter()
        .all(|s| s.is_finite() && *s >= 0.0)
    }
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
            mass_scale: JointMassScale::NONE,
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

    /// Builder: how the joint's rows see the bodies' masses ([`JointMassScale`]).
    pub fn with_mass_scale(mut self, scale: JointMassScale) -> Self {
        self.mass_scale = scale;
        self
    }

    /// Builder: whether the two bodies collide.
    pub fn with_collide_connected(mut self, collide: bool) -> Self {
        self.collide_connected = collide;
        self
    }
}
