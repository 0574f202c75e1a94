//! The 6-DOF joint constraint, built from small row parts.
//!
//! Frames: `frame_a` is the joint frame on body A relative to A's centre of mass, in A's body
//! axes (likewise `frame_b`). Per substep the geometry is recomputed from the bodies' current
//! rotations and position deltas:
//!
//! ```text
//! rA = qA * frame_a.p,  rB = qB * frame_b.p,  d = (xB + rB) - (xA + rA)
//! linear axis k (world) u_k = qA * frame_a.q * e_k,   C_k = dot(d, u_k)
//!   J = [-u, -(rA + d) x u, u, rB x u]     (A's lever reaches B's anchor: d/dt u = wA x u)
//! point block (3 linear axes locked): C = d, K = (mA + mB) I - [rA]x IA^-1 [rA]x - [rB]x IB^-1 [rB]x
//! q_rel = conj(qA fa) * (qB fb) = swing * twist   (twist about X, swing about Y and Z)
//! twist angle psi = 2 atan2(twist.x, twist.w),  d psi/dt = dot(x_a + b, w_rel) / (1 + x_a . b)
//!   (b: B's X axis in frame A, w_rel = wB - wA in frame A)
//! swing rotation vector (0, t_y, t_z) of the shortest rotation taking x_a to b; its exact rows
//!   are b x grad(t_k), perpendicular to b (see `swing_rows`)
//! rotation block (3 angular axes locked): C = rotation vector of (qB fb)(qA fa)^-1, K = IA^-1 + IB^-1
//! ```
//!
//! Order inside a joint: drives first, then limits, then locked rows, so the hard rows have
//! the last word. Limit rows are always on and predictive: while a limit is not reached its
//! row is speculative (it only stops the axis from crossing the limit within the substep), so
//! nothing toggles between frames.

use glam::{Mat3, Mat3A, Quat, Vec3, Vec3A};

use super::body::SolverBody;
use super::contact::write_pair;
use super::softness::{Softness, SpringMap};
use crate::joint::{
    AxisMotion, Drive, Joint, JointAxis, JointMassScale, OrientationDrive, Spring, SwingLimit,
};
use crate::math::{Pose, invert_or_zero, rotation_vector, skew};

/// Accumulated impulses of one joint, kept across steps for warm starting.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointImpulses {
    /// Point block impulse (N s, world).
    pub point: Vec3,
    /// Per linear axis: locked or lower limit, upper limit, drive (N s).
    pub linear: [[f32; 3]; 3],
    /// Rotation block impulse (N m s, world).
    pub rotation: Vec3,
    /// Per angular axis: locked or lower limit, upper limit, drive (N m s).
    pub angular: [[f32; 3]; 3],
    /// Cone limit impulse (N m s).
    pub cone: f32,
    /// Orientation drive impulses per target axis (N m s).
    pub orientation: Vec3,
}

impl JointImpulses {
    /// Magnitudes of the constraint force (N) and torque (N m) these impulses of one substep
    /// stand for, `inv_h` being 1 / the substep.
    pub fn force_torque(&self, inv_h: f32) -> (f32, f32) {
        let axis_sum = |rows: &[[f32; 3]; 3]| {
            Vec3::new(
                rows[0].iter().sum(),
                rows[1].iter().sum(),
                rows[2].iter().sum(),
            )
        };
        // The per-axis rows act along the joint frame's axes, the blocks in the world; both
        // are orthogonal sets, so the magnitudes add in quadrature within each set.
        let force = (self.point.length_squared() + axis_sum(&self.linear).length_squared()).sqrt();
        let torque = (self.rotation.length_squared()
            + axis_sum(&self.angular).length_squared()
            + self.cone * self.cone
            + self.orientation.length_squared())
        .sqrt();
        (force * inv_h, torque * inv_h)
    }

    /// True when every impulse is finite.
    pub fn is_finite(&self) -> bool {
        self.point.is_finite()
            && self.rotation.is_finite()
            && self.orientation.is_finite()
            && self.cone.is_finite()
            && self
                .linear
                .iter()
                .chain(self.angular.iter())
                .flatten()
                .all(|x| x.is_finite())
    }

    /// The linear impulse this joint applied to body B over the last step (N s, world).
    pub fn total_force_impulse(&self, linear_axes: &[Vec3; 3]) -> Vec3 {
        let mut f = self.point;
        for (k, axis) in linear_axes.iter().enumerate() {
            let l = self.linear[k];
            f += *axis * (l[0] - l[1] + l[2]);
        }
        f
    }
}

/// A joint prepared for the solver.
#[derive(Clone, Debug)]
pub struct JointConstraint {
    /// Dense index of body A.
    pub body_a: u32,
    /// Dense index of body B.
    pub body_b: u32,
    /// Joint frame on A relative to A's centre of mass, A's body axes.
    pub frame_a: Pose,
    /// Joint frame on B relative to B's centre of mass, B's body axes.
    pub frame_b: Pose,
    /// World `com_b - com_a` at the start of the step (m).
    pub com_offset: Vec3,
    /// Linear axes.
    pub linear: [JointAxis; 3],
    /// Angular axes.
    pub angular: [JointAxis; 3],
    /// Swing limit mode.
    pub swing_limit: SwingLimit,
    /// Orientation drive.
    pub orientation_drive: Option<OrientationDrive>,
    /// Softness of the hard rows while biased.
    pub softness: Softness,
    /// Accumulated impulses.
    pub impulses: JointImpulses,
    /// How the rows see the two bodies' masses; `scaled` is false when it is the identity.
    mass_scale: JointMassScale,
    scaled: bool,
    /// Spring maps of the drives (3 linear, 3 angular, orientation) when they do not depend
    /// on the effective mass; `None` means computed per row.
    drive_maps: [Option<SpringMap>; 7],
    linear_all_locked: bool,
    angular_all_locked: bool,
    /// Inverse of the point block's K at the start of the step (the lever arms turn little
    /// within a step; solving with a fixed K is the usual trade for not inverting per pass).
    point_mass: Mat3A,
    /// Inverse of the rotation block's K (`IA^-1 + IB^-1`), fixed for the step.
    rotation_mass: Mat3A,
    /// The geometry at the bodies' current positions. Positions only change when the solver
    /// integrates them, so one evaluation per substep serves the relax pass and the next
    /// substep's warm start and solve.
    geometry: Geometry,
    geometry_valid: bool,
    /// Effective mass and spring map of each drive row (3 linear, 3 angular, 3 orientation)
    /// at the current geometry: the relax pass and the next substep's solve see the same
    /// geometry and masses, so one evaluation per substep serves both drive passes.
    drive_rows: [DriveRow; 9],
}

/// A drive row's effective mass and spring map, evaluated once per geometry.
#[derive(Clone, Copy, Debug, Default)]
enum DriveRow {
    /// Not evaluated at the current geometry.
    #[default]
    Unknown,
    /// The row carries no impulse (no effective mass, or a vanishing axis).
    Skip,
    /// Effective mass (kg or kg m^2) and spring map.
    Ready(f32, SpringMap),
}

/// The joint's geometry at the bodies' current state.
#[derive(Clone, Copy, Debug, Default)]
struct Geometry {
    ra: Vec3A,
    rb: Vec3A,
    d: Vec3A,
    linear_axes: [Vec3A; 3],
    /// World rows of twist, swing Y, swing Z (the twist row scaled to be exact).
    angular_axes: [Vec3A; 3],
    /// Twist angle and swing rotation-vector components (rad).
    angles: [f32; 3],
    /// Rotation error of frame B from frame A (world rotation vector).
    rotation_error: Vec3A,
    /// World rotation of frame A.
    frame_a_rotation: Quat,
    /// The rotation vector from the orientation drive's target to the relative rotation
    /// (zero without an orientation drive): the drive's solve and relax read the same one.
    orientation_error: Vec3,
    /// Cosine of the swing angle (B's X axis against A's).
    swing_cos: f32,
}

/// Which accumulated impulses a warm start applies.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Rows {
    All,
    Hard,
    Drives,
}

/// Applies a joint's linear impulse (at B's anchor; A's lever is rA + d) and angular impulse,
/// equal and opposite, to the pair.
#[inline(always)]
fn apply_pair(a: &mut SolverBody, b: &mut SolverBody, g: &Geometry, linear: Vec3A, angular: Vec3A) {
    a.apply_impulse(-linear, g.ra + g.d);
    b.apply_impulse(linear, g.rb);
    a.apply_angular_impulse(-angular);
    b.apply_angular_impulse(angular);
}

/// Step constants of the joint rows.
#[derive(Clone, Copy, Debug)]
pub struct JointParams {
    /// Substep (s).
    pub h: f32,
    /// 1 / h.
    pub inv_h: f32,
    /// Whether drives act in both the solve and the relax pass (the exact two-pass spring);
    /// false when the solver runs no relax pass.
    pub two_pass_drives: bool,
    /// Largest natural frequency a drive may have on its row's effective mass (rad/s): the
    /// joint stiffness cap. A stiffer drive reaches its target in about one substep, which a
    /// single Gauss-Seidel pass over a chain of light and heavy bodies turns into an
    /// oscillation that grows (measured: a humanoid with every joint driven at 5000 N m/rad
    /// flies apart), so its stiffness is lowered to this, as a locked row's is.
    pub max_drive_omega: f32,
}

/// Splits `q` into `swing * twist` with the twist about X; both with non-negative w.
pub fn swing_twist(q: Quat) -> (Quat, Quat) {
    let q = if q.w < 0.0 { -q } else { q };
    let len = (q.x * q.x + q.w * q.w).sqrt();
    let twist = if len < 1e-9 {
        // A swing of 180 degrees: the twist is undefined, take none.
        Quat::IDENTITY
    } else {
        Quat::from_xyzw(q.x / len, 0.0, 0.0, q.w / len)
    };
    let swing = q * twist.conjugate();
    (swing, twist)
}

impl JointConstraint {
    /// Prepares a joint. `local_com_a` / `local_com_b` are the bodies' centres of mass in their
    /// body frames; `com_a`, `com_b` the world centres at the start of the step.
    #[allow(clippy::too_many_arguments)]
    pub fn prepare(
        body_a: u32,
        body_b: u32,
        joint: &Joint,
        local_com_a: Vec3,
        local_com_b: Vec3,
        com_a: Vec3,
        com_b: Vec3,
        softness: Softness,
        impulses: JointImpulses,
        params: &JointParams,
    ) -> JointConstraint {
        let map_of = |spring: Option<Spring>| {
            let spring = spring?;
            SpringMap::is_mass_independent(&spring).then(|| drive_map(&spring, 1.0, params))
        };
        let mut drive_maps = [None; 7];
        for k in 0..3 {
            drive_maps[k] = map_of(joint.linear[k].drive.map(|d| d.spring));
            drive_maps[3 + k] = map_of(joint.angular[k].drive.map(|d| d.spring));
        }
        drive_maps[6] = map_of(joint.orientation_drive.map(|d| d.spring));
        let locked = |a: &JointAxis| a.motion == AxisMotion::Locked && a.drive.is_none();
        JointConstraint {
            body_a,
            body_b,
            frame_a: Pose::new(
                joint.local_frame_a.position - local_com_a,
                joint.local_frame_a.rotation,
            ),
            frame_b: Pose::new(
                joint.local_frame_b.position - local_com_b,
                joint.local_frame_b.rotation,
            ),
            com_offset: com_b - com_a,
            linear: joint.linear,
            angular: joint.angular,
            swing_limit: joint.swing_limit,
            orientation_drive: joint.orientation_drive,
            softness,
            impulses,
            mass_scale: joint.mass_scale,
            scaled: !joint.mass_scale.is_none(),
            drive_maps,
            linear_all_locked: joint.linear.iter().all(locked),
            angular_all_locked: joint.angular.iter().all(locked)
                && joint.orientation_drive.is_none(),
            point_mass: Mat3A::ZERO,
            rotation_mass: Mat3A::ZERO,
            geometry: Geometry::default(),
            geometry_valid: false,
            drive_rows: [DriveRow::Unknown; 9],
        }
    }

    /// Computes the block masses from the bodies at the start of the step.
    pub fn prepare_masses(&mut self, bodies: &[SolverBody]) {
        let (mut a, mut b) = self.load_pair(bodies);
        if self.scaled {
            self.scale_pair(&mut a, &mut b);
        }
        if self.linear_all_locked {
            let (sa, sb) = (
                skew(a.rotation * self.frame_a.position),
                skew(b.rotation * self.frame_b.position),
            );
            let (ia, ib) = (Mat3::from(a.inv_inertia), Mat3::from(b.inv_inertia));
            let k = Mat3::from_diagonal(Vec3::splat(a.inv_mass + b.inv_mass))
                - sa * ia * sa
                - sb * ib * sb;
            self.point_mass = invert_or_zero(k).into();
        }
        if self.angular_all_locked {
            self.rotation_mass = invert_or_zero(Mat3::from(a.inv_inertia + b.inv_inertia)).into();
        }
    }

    /// Copies of the two bodies.
    #[inline(always)]
    fn load_pair(&self, bodies: &[SolverBody]) -> (SolverBody, SolverBody) {
        (bodies[self.body_a as usize], bodies[self.body_b as usize])
    }

    /// The two bodies as the joint's hard rows see them: with the joint's mass scales.
    #[inline(always)]
    fn scale_pair(&self, a: &mut SolverBody, b: &mut SolverBody) {
        let s = &self.mass_scale;
        a.inv_mass *= s.inv_mass_a;
        a.inv_inertia *= s.inv_inertia_a;
        b.inv_mass *= s.inv_mass_b;
        b.inv_inertia *= s.inv_inertia_b;
    }

    /// Writes back what a pass changed: the velocities (the scaled masses stay with the joint).
    #[inline(always)]
    fn store_pair(&self, bodies: &mut [SolverBody], a: &SolverBody, b: &SolverBody) {
        write_pair(bodies, self.body_a as usize, self.body_b as usize, a, b);
    }

    /// Re-evaluates the cached geometry when the bodies moved or it was never evaluated.
    #[inline(always)]
    fn refresh_geometry(&mut self, a: &SolverBody, b: &SolverBody, refresh: bool) {
        if refresh || !self.geometry_valid {
            let geometry = self.geometry(a, b);
            // Rows only jump near the swing singularity: elsewhere nothing to check.
            if self.geometry_valid
                && self.geometry.swing_cos.min(geometry.swing_cos) < JUMPY_SWING_COS
            {
                self.carry_angular_impulses(&geometry);
            }
            self.geometry = geometry;
            self.geometry_valid = true;
            self.drive_rows = [DriveRow::Unknown; 9];
        }
    }

    /// Keeps the warm start of the twist, swing and cone rows a world impulse when their rows
    /// jump between two evaluations (checked only with a swing beyond [`JUMPY_SWING_COS`]).
    /// Those rows are not unit vectors: near a swing of 180 degrees (a limit violated by two
    /// radians or more) they stretch like `phi / sin(phi)` and turn within a substep, so an
    /// accumulated impulse (in row units) reapplied on the new row is another torque, measured
    /// up to 27 times the old one and a hand at 10^5 rad/s inside a step. A row that moved by
    /// more than [`ROW_JUMP`] of its length gets the component of its old world impulse along
    /// the new row; smaller changes keep the impulse as it is (the solve corrects the
    /// difference, and ordinary motion is unchanged bit for bit). Drive impulses are left
    /// alone: their force cap bounds them.
    fn carry_angular_impulses(&mut self, new: &Geometry) {
        let old = &self.geometry;
        for k in 0..3 {
            let Some(f) = reexpress(old.angular_axes[k], new.angular_axes[k]) else {
                continue;
            };
            let acc = &mut self.impulses.angular[k];
            if self.angular[k].motion == AxisMotion::Locked {
                acc[0] *= f;
            } else {
                // Limit impulses only push: one that turned against its row is dropped.
                acc[0] = (acc[0] * f).max(0.0);
                acc[1] = (acc[1] * f).max(0.0);
            }
        }
        if let (Some((old_axis, _)), Some((new_axis, _))) =
            (self.cone_axis(old), self.cone_axis(new))
            && let Some(f) = reexpress(old_axis, new_axis)
        {
            self.impulses.cone = (self.impulses.cone * f).max(0.0);
        }
    }

    fn geometry(&self, a: &SolverBody, b: &SolverBody) -> Geometry {
        let ra = Vec3A::from(a.rotation * self.frame_a.position);
        let rb = Vec3A::from(b.rotation * self.frame_b.position);
        let d = Vec3A::from(self.com_offset) + (b.delta_position - a.delta_position) + (rb - ra);
        // Products of unit quaternions (the integrator normalises the bodies' rotations).
        let qa = a.rotation * self.frame_a.rotation;
        let qb = b.rotation * self.frame_b.rotation;
        let ma = Mat3A::from_quat(qa);
        let mut relative = qa.conjugate() * qb;
        if relative.w < 0.0 {
            relative = -relative;
        }
        // The twist of the swing-twist split is normalize(w, x, 0, 0): its angle needs no
        // normalisation.
        let twist_angle = 2.0 * relative.x.atan2(relative.w);
        // The swing is the shortest rotation taking frame A's X to B's X axis `b` (in frame A):
        // the first column of the relative rotation.
        let (x, y, z, w) = (relative.x, relative.y, relative.z, relative.w);
        let b_axis = Vec3::new(
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y + w * z),
            2.0 * (x * z - w * y),
        );
        let (swing_angles, swing_rows) = swing_rows(b_axis);
        // d(twist)/dt = dot(x_a + b, w_rel) / (1 + x_a . b), exact for the swing-twist split.
        let twist_row = (Vec3::X + b_axis) / (1.0 + b_axis.x).max(0.02);
        // Only the all-locked rotation block needs the full error (an atan2 saved otherwise).
        let rotation_error = if self.angular_all_locked {
            rotation_vector((qb * qa.conjugate()).normalize()).into()
        } else {
            Vec3A::ZERO
        };
        let orientation_error = match self.orientation_drive {
            Some(od) => rotation_vector((od.target.conjugate() * relative).normalize()),
            None => Vec3::ZERO,
        };
        Geometry {
            ra,
            rb,
            d,
            linear_axes: [ma.x_axis, ma.y_axis, ma.z_axis],
            angular_axes: [
                ma * Vec3A::from(twist_row),
                ma * Vec3A::from(swing_rows[0]),
                ma * Vec3A::from(swing_rows[1]),
            ],
            angles: [twist_angle, swing_angles[0], swing_angles[1]],
            rotation_error,
            frame_a_rotation: qa,
            orientation_error,
            swing_cos: b_axis.x,
        }
    }

    /// Applies the accumulated impulses. `refresh` says that the bodies moved since the
    /// geometry was last evaluated.
    pub fn warm_start(&mut self, bodies: &mut [SolverBody], refresh: bool) {
        let (mut a, mut b) = self.load_pair(bodies);
        self.refresh_geometry(&a, &b, refresh);
        // Borrowed, not copied: the passes read the geometry while they write impulses.
        let g = &self.geometry;
        if self.scaled {
            // Drives with the true masses, the hard rows as the joint's mass scales see them.
            let (linear, angular) = self.warm_impulses(g, Rows::Drives);
            apply_pair(&mut a, &mut b, g, linear, angular);
            self.scale_pair(&mut a, &mut b);
            let (linear, angular) = self.warm_impulses(g, Rows::Hard);
            apply_pair(&mut a, &mut b, g, linear, angular);
        } else {
            let (linear, angular) = self.warm_impulses(g, Rows::All);
            apply_pair(&mut a, &mut b, g, linear, angular);
        }
        self.store_pair(bodies, &a, &b);
    }

    /// The linear (at B's anchor) and angular impulse of the accumulated impulses of `rows`.
    fn warm_impulses(&self, g: &Geometry, rows: Rows) -> (Vec3A, Vec3A) {
        let imp = &self.impulses;
        let hard = rows != Rows::Drives;
        let per_axis = |l: [f32; 3]| match rows {
            Rows::All => l[0] - l[1] + l[2],
            Rows::Hard => l[0] - l[1],
            Rows::Drives => l[2],
        };
        let mut linear = if hard { imp.point.into() } else { Vec3A::ZERO };
        for k in 0..3 {
            linear += g.linear_axes[k] * per_axis(imp.linear[k]);
        }
        let mut angular = if hard {
            imp.rotation.into()
        } else {
            Vec3A::ZERO
        };
        for k in 0..3 {
            angular += g.angular_axes[k] * per_axis(imp.angular[k]);
        }
        if let (true, Some(axis)) = (hard, self.cone_axis(g)) {
            angular += axis.0 * imp.cone;
        }
        if rows != Rows::Hard && self.orientation_drive.is_some() {
            angular += self
                .orientation_axes(g)
                .iter()
                .zip(imp.orientation.to_array())
                .fold(Vec3A::ZERO, |s, (ax, l)| s + *ax * l);
        }
        (linear, angular)
    }

    /// One pass over the joint's rows; `use_bias` false is the relax pass. Drives act only
    /// when `drives` is set (the first iteration of each pass), as their spring map assumes.
    /// `refresh` says that the bodies moved since the geometry was last evaluated (the first
    /// pass after integrating positions).
    pub fn solve(
        &mut self,
        bodies: &mut [SolverBody],
        params: &JointParams,
        use_bias: bool,
        drives: bool,
        refresh: bool,
    ) {
        let (mut a, mut b) = self.load_pair(bodies);
        self.refresh_geometry(&a, &b, refresh);
        // Borrowed, not copied: the passes read the geometry while they write impulses.
        let g = &self.geometry;
        let hard = if use_bias {
            self.softness
        } else {
            Softness::RIGID
        };

        // 1. Drives: the spring's first half in the biased pass, its second in the relax pass.
        let pass = match (use_bias, params.two_pass_drives) {
            (true, _) => Some(DrivePass::First),
            (false, true) => Some(DrivePass::Second),
            (false, false) => None,
        };
        if let (true, Some(pass)) = (drives, pass) {
            for k in 0..3 {
                if let Some(drive) = self.linear[k].drive {
                    let u = g.linear_axes[k];
                    let c = g.d.dot(u) - drive.target_position;
                    let acc = &mut self.impulses.linear[k][2];
                    let row = (self.drive_maps[k], &mut self.drive_rows[k]);
                    linear_drive(&mut a, &mut b, g, u, c, &drive, row, pass, acc, params);
                }
            }
            for k in 0..3 {
                if let Some(drive) = self.angular[k].drive {
                    let axis = g.angular_axes[k];
                    let c = wrap_angle(g.angles[k] - drive.target_position);
                    let acc = &mut self.impulses.angular[k][2];
                    let row = (self.drive_maps[3 + k], &mut self.drive_rows[3 + k]);
                    angular_drive(&mut a, &mut b, axis, c, &drive, row, pass, acc, params);
                }
            }
            if let Some(od) = self.orientation_drive {
                let axes = self.orientation_axes(g);
                let error = g.orientation_error;
                for k in 0..3 {
                    let drive = Drive {
                        target_position: 0.0,
                        target_velocity: od.target_angular_velocity[k],
                        spring: od.spring,
                        max_force: od.max_torque,
                    };
                    let mut acc = self.impulses.orientation[k];
                    angular_drive(
                        &mut a,
                        &mut b,
                        axes[k],
                        error[k],
                        &drive,
                        (self.drive_maps[6], &mut self.drive_rows[6 + k]),
                        pass,
                        &mut acc,
                        params,
                    );
                    self.impulses.orientation[k] = acc;
                }
            }
        }

        // Drives keep the true masses (their springs are tuned on them); the hard rows see
        // the joint's mass scales.
        if self.scaled {
            self.scale_pair(&mut a, &mut b);
        }

        // 2. Limits.
        for k in 0..3 {
            if let AxisMotion::Limited { min, max } = self.linear[k].motion {
                let u = g.linear_axes[k];
                let c = g.d.dot(u);
                let [lo, hi, _] = &mut self.impulses.linear[k];
                linear_row(
                    &mut a,
                    &mut b,
                    g,
                    u,
                    c - min,
                    RowSoft::Hard(hard),
                    lo,
                    RowKind::Lower,
                    params,
                );
                linear_row(
                    &mut a,
                    &mut b,
                    g,
                    u,
                    c - max,
                    RowSoft::Hard(hard),
                    hi,
                    RowKind::Upper,
                    params,
                );
            }
        }
        let cone = self.swing_limit == SwingLimit::Cone;
        for k in 0..3 {
            if cone && k > 0 {
                continue;
            }
            if let AxisMotion::Limited { min, max } = self.angular[k].motion {
                let axis = g.angular_axes[k];
                let c = g.angles[k];
                let [lo, hi, _] = &mut self.impulses.angular[k];
                angular_row(
                    &mut a,
                    &mut b,
                    axis,
                    c - min,
                    RowSoft::Hard(hard),
                    lo,
                    RowKind::Lower,
                    params,
                );
                angular_row(
                    &mut a,
                    &mut b,
                    axis,
                    c - max,
                    RowSoft::Hard(hard),
                    hi,
                    RowKind::Upper,
                    params,
                );
            }
        }
        if let Some((axis, c)) = self.cone_axis(g) {
            angular_row(
                &mut a,
                &mut b,
                axis,
                c,
                RowSoft::Hard(hard),
                &mut self.impulses.cone,
                RowKind::Lower,
                params,
            );
        }

        // 3. Locked rows, last: they matter most.
        if self.angular_all_locked {
            rotation_block(
                &mut a,
                &mut b,
                g.rotation_error,
                self.rotation_mass,
                hard,
                &mut self.impulses.rotation,
            );
        } else {
            for k in 0..3 {
                if self.angular[k].motion == AxisMotion::Locked {
                    let axis = g.angular_axes[k];
                    let acc = &mut self.impulses.angular[k][0];
                    angular_row(
                        &mut a,
                        &mut b,
                        axis,
                        g.angles[k],
                        RowSoft::Hard(hard),
                        acc,
                        RowKind::Equal,
                        params,
                    );
                }
            }
        }
        if self.linear_all_locked {
            point_block(
                &mut a,
                &mut b,
                g,
                self.point_mass,
                hard,
                &mut self.impulses.point,
            );
        } else {
            for k in 0..3 {
                if self.linear[k].motion == AxisMotion::Locked {
                    let u = g.linear_axes[k];
                    let c = g.d.dot(u);
                    let acc = &mut self.impulses.linear[k][0];
                    linear_row(
                        &mut a,
                        &mut b,
                        g,
                        u,
                        c,
                        RowSoft::Hard(hard),
                        acc,
                        RowKind::Equal,
                        params,
                    );
                }
            }
        }
        self.store_pair(bodies, &a, &b);
    }

    /// The cone row: world axis (pointing into the cone) and position error (>= 0 inside).
    fn cone_axis(&self, g: &Geometry) -> Option<(Vec3A, f32)> {
        if self.swing_limit != SwingLimit::Cone {
            return None;
        }
        let half = |axis: &JointAxis| match axis.motion {
            AxisMotion::Limited { min, max } => Some(min.abs().max(max.abs()).max(1e-3)),
            AxisMotion::Locked => Some(1e-3),
            AxisMotion::Free => None,
        };
        let (ay, az) = (half(&self.angular[1])?, half(&self.angular[2])?);
        let (sy, sz) = (g.angles[1], g.angles[2]);
        let r = ((sy / ay).powi(2) + (sz / az).powi(2)).sqrt();
        if r < 1e-6 {
            // At the cone's axis: far from the limit, any row direction is as good.
            return Some((g.angular_axes[1], ay.min(az)));
        }
        // Gradient of r in the swing plane; the error is the distance to r = 1 along it.
        let grad = Vec3::new(0.0, sy / (ay * ay * r), sz / (az * az * r));
        let grad_len = grad.length();
        let world = -(g.angular_axes[1] * grad.y + g.angular_axes[2] * grad.z) / grad_len;
        Some((world, (1.0 - r) / grad_len))
    }

    fn orientation_axes(&self, g: &Geometry) -> [Vec3A; 3] {
        let target = self
            .orientation_drive
            .map(|d| d.target)
            .unwrap_or(Quat::IDENTITY);
        let m = Mat3::from_quat(g.frame_a_rotation * target);
        [m.x_axis.into(), m.y_axis.into(), m.z_axis.into()]
    }

    /// World linear axes of frame A at these bodies' state (for reports).
    pub fn world_linear_axes(&self, bodies: &[SolverBody]) -> [Vec3; 3] {
        self.geometry(&bodies[self.body_a as usize], &bodies[self.body_b as usize])
            .linear_axes
            .map(Vec3::from)
    }

    /// Distance between the two anchors at these bodies' state (m).
    pub fn anchor_gap(&self, bodies: &[SolverBody]) -> f32 {
        self.geometry(&bodies[self.body_a as usize], &bodies[self.body_b as usize])
            .d
            .length()
    }
}

/// The swing's rotation-vector components `(theta_y, theta_z)` for B's X axis at `b` (unit,
/// frame A), and their exact Jacobian rows in frame A: `d theta_k / dt = dot(row_k, w_rel)`.
///
/// With `s = |(b_y, b_z)|` and `phi = atan2(s, b_x)`: `theta_y = -phi b_z / s`,
/// `theta_z = phi b_y / s`. Since `db/dt = w x b`, `d theta_k = grad_k . (w x b) =
/// w . (b x grad_k)`, so each row is `b x grad_k`: perpendicular to `b`, so a twist of B
/// about its own axis never shows up as swing.
fn swing_rows(b: Vec3) -> ([f32; 2], [Vec3; 2]) {
    let s = (b.y * b.y + b.z * b.z).sqrt();
    if s < 1e-6 {
        // No swing: the rows are frame A's Y and Z (or flipped, at a swing of 180 degrees).
        let sign = if b.x >= 0.0 { 1.0 } else { -1.0 };
        let grad_y = Vec3::new(0.0, 0.0, -sign);
        let grad_z = Vec3::new(0.0, sign, 0.0);
        return ([0.0, 0.0], [b.cross(grad_y), b.cross(grad_z)]);
    }
    let phi = s.atan2(b.x);
    let u = Vec3::new(0.0, b.y / s, b.z / s);
    // d phi / d b = b_x u - s X (|b| = 1).
    let dphi = u * b.x - Vec3::X * s;
    let (cy, cz) = (b.y / s, b.z / s);
    // d(b_y / s)/db = (e_y - c_y u) / s, and likewise for z.
    let dcy = (Vec3::Y - u * cy) / s;
    let dcz = (Vec3::Z - u * cz) / s;
    let grad_y = -(dphi * cz + dcz * phi);
    let grad_z = dphi * cy + dcy * phi;
    ([-phi * cz, phi * cy], [b.cross(grad_y), b.cross(grad_z)])
}

/// Keeps a drive error on the short way round.
fn wrap_angle(a: f32) -> f32 {
    use std::f32::consts::{PI, TAU};
    if a > PI {
        a - TAU
    } else if a < -PI {
        a + TAU
    } else {
        a
    }
}

#[derive(Clone, Copy)]
enum RowKind {
    /// C == 0.
    Equal,
    /// C >= 0 (lower limit, C = value - min).
    Lower,
    /// C <= 0 (upper limit, C = value - max).
    Upper,
}

#[derive(Clone, Copy)]
enum RowSoft {
    /// A hard row with this softness while biased.
    Hard(Softness),
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum DrivePass {
    First,
    Second,
}

fn drive_map(spring: &Spring, m: f32, params: &JointParams) -> SpringMap {
    if matches!(spring, Spring::Stiffness { .. }) && !(m > 0.0) {
        return SpringMap::default();
    }
    let (b, a) = spring_coefficients(spring, m);
    let b_max = (params.max_drive_omega as f64).powi(2);
    let b = if b.is_nan() { 0.0 } else { b.min(b_max) };
    if params.two_pass_drives {
        SpringMap::new(b, a, params.h as f64)
    } else {
        SpringMap::single_pass(b, a, params.h as f64)
    }
}

/// `b = k / m` and `a = c / m` of a spring on effective mass `m`.
fn spring_coefficients(spring: &Spring, m: f32) -> (f64, f64) {
    match *spring {
        Spring::Frequency {
            hertz,
            damping_ratio,
        } => {
            if hertz <= 0.0 {
                return (0.0, f64::INFINITY);
            }
            let w = 2.0 * std::f64::consts::PI * hertz as f64;
            (w * w, 2.0 * damping_ratio as f64 * w)
        }
        Spring::Stiffness { stiffness, damping } => {
            (stiffness as f64 / m as f64, damping as f64 / m as f64)
        }
    }
}

/// One pass of a drive row: `v <- alpha v + beta x` for the row's relative velocity `v`
/// (minus the target velocity) and error `x`, the impulse capped by the force limit. In the
/// first pass the row's own warm-start impulse is taken back (`- alpha acc`), so the result
/// does not depend on what the previous substep left.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn drive_impulse(
    cdot: f32,
    m: f32,
    c: f32,
    drive: &Drive,
    map: SpringMap,
    pass: DrivePass,
    acc: &mut f32,
    params: &JointParams,
) -> f32 {
    let v = cdot - drive.target_velocity;
    let (alpha, beta) = match pass {
        DrivePass::First => (map.alpha1, map.beta1),
        DrivePass::Second => (map.alpha2, map.beta2),
    };
    let mut impulse = m * (alpha * v + beta * c - v);
    if pass == DrivePass::First {
        impulse -= alpha * *acc;
    }
    let cap = drive.max_force * params.h;
    let old = *acc;
    let new = (old + impulse).clamp(-cap, cap);
    *acc = new;
    new - old
}

/// A drive row's effective mass and map from its `k` (the inverse effective mass); the map
/// is the precomputed one when the spring does not depend on the mass.
#[inline(always)]
fn drive_row(k: f32, map: Option<SpringMap>, drive: &Drive, params: &JointParams) -> DriveRow {
    if k <= 0.0 {
        return DriveRow::Skip;
    }
    let m = 1.0 / k;
    DriveRow::Ready(
        m,
        map.unwrap_or_else(|| drive_map(&drive.spring, m, params)),
    )
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn linear_drive(
    a: &mut SolverBody,
    b: &mut SolverBody,
    g: &Geometry,
    u: Vec3A,
    c: f32,
    drive: &Drive,
    (map, row): (Option<SpringMap>, &mut DriveRow),
    pass: DrivePass,
    acc: &mut f32,
    params: &JointParams,
) {
    let ra = g.ra + g.d;
    if let DriveRow::Unknown = row {
        let rua = ra.cross(u);
        let rub = g.rb.cross(u);
        let k =
            a.inv_mass + b.inv_mass + rua.dot(a.inv_inertia * rua) + rub.dot(b.inv_inertia * rub);
        *row = drive_row(k, map, drive, params);
    }
    let DriveRow::Ready(m, map) = *row else {
        return;
    };
    let cdot = u.dot(b.point_velocity(g.rb) - a.point_velocity(ra));
    let lambda = drive_impulse(cdot, m, c, drive, map, pass, acc, params);
    let p = u * lambda;
    a.apply_impulse(-p, ra);
    b.apply_impulse(p, g.rb);
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn angular_drive(
    a: &mut SolverBody,
    b: &mut SolverBody,
    axis: Vec3A,
    c: f32,
    drive: &Drive,
    (map, row): (Option<SpringMap>, &mut DriveRow),
    pass: DrivePass,
    acc: &mut f32,
    params: &JointParams,
) {
    if let DriveRow::Unknown = row {
        // A vanishing row (the twist row as the swing nears 180 degrees, where twist is
        // undefined) carries no impulse: its effective mass would be infinite.
        *row = if axis.length_squared() < MIN_ROW_LENGTH_SQUARED {
            DriveRow::Skip
        } else {
            let k = axis.dot(a.inv_inertia * axis) + axis.dot(b.inv_inertia * axis);
            drive_row(k, map, drive, params)
        };
    }
    let DriveRow::Ready(m, map) = *row else {
        return;
    };
    let cdot = axis.dot(b.angular_velocity - a.angular_velocity);
    let lambda = drive_impulse(cdot, m, c, drive, map, pass, acc, params);
    let l = axis * lambda;
    a.apply_angular_impulse(-l);
    b.apply_angular_impulse(l);
}

/// Solves one 1D row given its velocity `cdot`, effective mass `m` and error `c`; returns
/// the impulse increment to apply along the row.
#[inline(always)]
fn row_impulse(
    cdot: f32,
    m: f32,
    c: f32,
    soft: RowSoft,
    acc: &mut f32,
    kind: RowKind,
    params: &JointParams,
) -> f32 {
    // Upper limits are solved as lower limits of the negated row, so impulses stay >= 0.
    let (sign, c) = match kind {
        RowKind::Upper => (-1.0, -c),
        _ => (1.0, c),
    };
    let cdot = sign * cdot;
    let RowSoft::Hard(s) = soft;
    let (bias, mass_scale, impulse_scale) = match kind {
        // Speculative: the limit is not reached; stop only what would cross it.
        RowKind::Lower | RowKind::Upper if c > 0.0 => (c * params.inv_h, 1.0, 0.0),
        _ => (s.bias_rate * c, s.mass_scale, s.impulse_scale),
    };
    let impulse = -m * mass_scale * (cdot + bias) - impulse_scale * *acc;
    let old = *acc;
    let new = match kind {
        RowKind::Equal => old + impulse,
        RowKind::Lower | RowKind::Upper => (old + impulse).max(0.0),
    };
    *acc = new;
    sign * (new - old)
}

/// Relative change of an angular row between two evaluations (of its longer length) beyond
/// which its accumulated impulse is re-expressed on the new row (see
/// `JointConstraint::carry_angular_impulses`). Ordinary scenes (the determinism scene,
/// pile160) never reach it; crossing the swing singularity a row changes 2 to 100 times over.
const ROW_JUMP: f32 = 0.25;

/// Cosine of the swing (2 rad, 115 degrees) beyond which the twist and swing rows are more
/// than twice as long as at rest and grow fast: only there can they jump within a substep.
const JUMPY_SWING_COS: f32 = -0.416;

/// The factor taking an impulse along `old` to the component of that world impulse along
/// `new` (`old . new / |new|^2`), when the row jumped by more than [`ROW_JUMP`]; `None` when
/// it did not. `|f new| <= |old|`, so repeated re-expression never grows the torque.
#[inline(always)]
fn reexpress(old: Vec3A, new: Vec3A) -> Option<f32> {
    let (old2, new2) = (old.length_squared(), new.length_squared());
    if (new - old).length_squared() <= ROW_JUMP * ROW_JUMP * old2.max(new2) {
        return None;
    }
    Some(if new2 > 0.0 { old.dot(new) / new2 } else { 0.0 })
}

/// Squared length below which an angular row is degenerate and skipped.
const MIN_ROW_LENGTH_SQUARED: f32 = 1e-6;

/// A limit row that is not reached and holds no impulse, and that the current velocity will
/// not carry across the limit within the substep: its impulse would be clamped to zero, so
/// skip the effective mass. Most limit rows of a ragdoll are in this state most of the time.
#[inline(always)]
fn idle_limit(cdot: f32, c: f32, acc: f32, kind: RowKind, params: &JointParams) -> bool {
    let sign = match kind {
        RowKind::Lower => 1.0,
        RowKind::Upper => -1.0,
        RowKind::Equal => return false,
    };
    let (c, cdot) = (sign * c, sign * cdot);
    acc == 0.0 && c > 0.0 && cdot + c * params.inv_h >= 0.0
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn linear_row(
    a: &mut SolverBody,
    b: &mut SolverBody,
    g: &Geometry,
    u: Vec3A,
    c: f32,
    soft: RowSoft,
    acc: &mut f32,
    kind: RowKind,
    params: &JointParams,
) {
    let ra = g.ra + g.d;
    let cdot = u.dot(b.point_velocity(g.rb) - a.point_velocity(ra));
    if idle_limit(cdot, c, *acc, kind, params) {
        return;
    }
    let rua = ra.cross(u);
    let rub = g.rb.cross(u);
    let k = a.inv_mass + b.inv_mass + rua.dot(a.inv_inertia * rua) + rub.dot(b.inv_inertia * rub);
    if k <= 0.0 {
        return;
    }
    let lambda = row_impulse(cdot, 1.0 / k, c, soft, acc, kind, params);
    let p = u * lambda;
    a.apply_impulse(-p, ra);
    b.apply_impulse(p, g.rb);
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn angular_row(
    a: &mut SolverBody,
    b: &mut SolverBody,
    axis: Vec3A,
    c: f32,
    soft: RowSoft,
    acc: &mut f32,
    kind: RowKind,
    params: &JointParams,
) {
    let cdot = axis.dot(b.angular_velocity - a.angular_velocity);
    if idle_limit(cdot, c, *acc, kind, params) {
        return;
    }
    // A vanishing row (the twist row as the swing nears 180 degrees, where twist is
    // undefined) carries no impulse: its effective mass would be infinite.
    if axis.length_squared() < MIN_ROW_LENGTH_SQUARED {
        return;
    }
    let k = axis.dot(a.inv_inertia * axis) + axis.dot(b.inv_inertia * axis);
    if k <= 0.0 {
        return;
    }
    let lambda = row_impulse(cdot, 1.0 / k, c, soft, acc, kind, params);
    let l = axis * lambda;
    a.apply_angular_impulse(-l);
    b.apply_angular_impulse(l);
}

#[inline(always)]
fn point_block(
    a: &mut SolverBody,
    b: &mut SolverBody,
    g: &Geometry,
    mass: Mat3A,
    soft: Softness,
    acc: &mut Vec3,
) {
    let (ra, rb) = (g.ra, g.rb);
    let cdot = b.point_velocity(rb) - a.point_velocity(ra);
    let acc_a = Vec3A::from(*acc);
    let impulse =
        -(mass * (cdot + soft.bias_rate * g.d)) * soft.mass_scale - soft.impulse_scale * acc_a;
    *acc = Vec3::from(acc_a + impulse);
    a.apply_impulse(-impulse, ra);
    b.apply_impulse(impulse, rb);
}

#[inline(always)]
fn rotation_block(
    a: &mut SolverBody,
    b: &mut SolverBody,
    error: Vec3A,
    mass: Mat3A,
    soft: Softness,
    acc: &mut Vec3,
) {
    let cdot = b.angular_velocity - a.angular_velocity;
    let acc_a = Vec3A::from(*acc);
    let impulse =
        -(mass * (cdot + soft.bias_rate * error)) * soft.mass_scale - soft.impulse_scale * acc_a;
    *acc = Vec3::from(acc_a + impulse);
    a.apply_angular_impulse(-impulse);
    b.apply_angular_impulse(impulse);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn swing_twist_recomposes() {
        let q =
            Quat::from_rotation_z(0.7) * Quat::from_rotation_y(-0.4) * Quat::from_rotation_x(1.1);
        let (s, t) = swing_twist(q);
        assert!((s * t).dot(q).abs() > 1.0 - 1e-5);
        assert!(t.y.abs() < 1e-6 && t.z.abs() < 1e-6);
        assert!(s.x.abs() < 1e-5, "swing has no X component: {s:?}");
        // Pure twist.
        let (s, t) = swing_twist(Quat::from_rotation_x(2.8));
        assert!((2.0 * t.x.atan2(t.w) - 2.8).abs() < 1e-5);
        assert!(s.dot(Quat::IDENTITY).abs() > 1.0 - 1e-6);
    }
}
