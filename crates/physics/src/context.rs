//! The physics context and the step.
//!
//! [`PhysicsContext`] owns everything that is not an ECS component: the settings, the contact
//! cache (persistent manifolds with their impulses, for warm starting), the joints' warm-start
//! impulses, the pair-exclusion set, the broadphase and the solver's scratch arrays.
//! [`PhysicsContext::step`] reads top to bottom:
//!
//! 1. validate the world (nothing changes if it is invalid),
//! 2. gather: entities to dense ids, flat solver arrays,
//! 3. broadphase -> 4. narrowphase -> 5. islands (wake, and who is solved),
//! 6. prepare constraints -> 7. substeps {integrate velocities, warm start, solve, integrate
//!    positions, relax} -> 8. restitution -> 9. store impulses -> 10. write back -> 11. sleep.

use glam::Vec3;
use std::collections::BTreeSet;

use crate::broadphase::{BroadPhase, UpdateStrategy};
use crate::collider::Collider;
use crate::components::{BodyKind, ExternalForce, KinematicTarget, RigidBody, Velocity};
use crate::error::PhysicsError;
use crate::events::{JointThresholds, PhysicsEvent, Touching};
use crate::islands::Islands;
use crate::joint::Joint;
use crate::math::{Pose, rotation_vector};
use crate::narrowphase::{self, ContactManifold, MAX_MANIFOLD_POINTS};
use crate::settings::Settings;
use crate::shape::{Aabb, Shape};
use crate::solver::body::BodyIntegration;
use crate::solver::groups::{
    Buffered, ConstraintArrays, PermuteBuffers, SolveParams, SolverGroups,
};
use crate::solver::{
    self, ContactConstraint, ContactInput, JointConstraint, JointImpulses, Softness, SolverBody,
};
use crate::validate;

/// Counters of one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepStats {
    /// Bodies solved this step (awake dynamic and kinematic).
    pub awake_bodies: usize,
    /// Candidate pairs from the broadphase.
    pub candidate_pairs: usize,
    /// Contact manifolds with at least one point.
    pub manifolds: usize,
    /// Contact points.
    pub contact_points: usize,
    /// Contact points that matched a point of last step's manifold (warm started).
    pub matched_points: usize,
    /// Box/hull manifolds rebuilt from last step's points instead of a new narrowphase (the
    /// pair had barely moved relative to itself: see [`REUSE_DISTANCE`]).
    pub reused_manifolds: usize,
    /// Box/hull pairs kept apart by the axis that separated them last step (two support
    /// scans instead of GJK and SAT; the same answer, no manifold).
    pub apart_pairs: usize,
    /// Joints solved.
    pub joints: usize,
    /// Awake islands.
    pub islands: usize,
    /// Groups the solve was split into (islands with constraints, plus one for bodies that
    /// only integrate); independent, so solved in parallel when `Settings::parallel` is set.
    pub solver_groups: usize,
    /// Wall-clock time of each stage (s), for profiling and the viewer's performance panel.
    pub timings: StageTimings,
    /// The first body whose velocity the solver found non-finite this step and set to zero
    /// (none in a healthy simulation): contained, and reported here even when
    /// [`StepChecks`](crate::StepChecks) are off.
    pub zeroed_velocity: Option<hecs::Entity>,
}

/// Wall-clock seconds spent in each stage of one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimings {
    /// Validation and gathering into the solver arrays.
    pub gather: f32,
    /// Broadphase and pair filtering.
    pub broadphase: f32,
    /// Narrowphase and contact matching.
    pub narrowphase: f32,
    /// Islands and waking.
    pub islands: f32,
    /// Constraint preparation.
    pub prepare: f32,
    /// Substeps and restitution.
    pub solve: f32,
    /// Storing impulses, writing back and sleeping.
    pub finish: f32,
}

impl StageTimings {
    /// Sum of the stages (s).
    pub fn total(&self) -> f32 {
        self.gather
            + self.broadphase
            + self.narrowphase
            + self.islands
            + self.prepare
            + self.solve
            + self.finish
    }
}

/// Impulses of one contact point, kept across steps.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PointImpulse {
    /// Accumulated normal impulse of the last substep (N s): the warm start of the next step.
    pub normal: f32,
    /// Accumulated friction impulse of the last substep, world vector (N s).
    pub friction: Vec3,
    /// Normal impulse transmitted over the whole last step, all substeps (N s): divided by the
    /// step, the mean contact force.
    pub step_normal: f32,
    /// Friction impulse transmitted over the whole last step, world (N s).
    pub step_friction: Vec3,
    /// Static-friction anchor: where the point stuck, on A and on B, each relative to its
    /// body's centre of mass in body axes (m). While the point sticks, friction pulls the two
    /// anchors back together, so that a resting foot does not creep; it is reset where the
    /// point slides or lifts off. `None` before the first step that carried load.
    pub anchor: Option<(Vec3, Vec3)>,
}

/// A persistent contact manifold between two colliders.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// Entity of shape A.
    pub entity_a: hecs::Entity,
    /// Entity of shape B.
    pub entity_b: hecs::Entity,
    /// The manifold (world normal from A to B).
    pub manifold: ContactManifold,
    /// Impulses per point, in the manifold's point order.
    pub impulses: [PointImpulse; MAX_MANIFOLD_POINTS],
    /// Where the points lie on each shape at the last full narrowphase of the pair.
    frame: PairFrame,
}

/// A manifold's points in its two shapes' frames, from the pair's last full narrowphase: a
/// polytope pair that has since moved less than [`REUSE_DISTANCE`] and [`REUSE_ANGLE`]
/// relative to itself rebuilds its points from these instead of running the narrowphase
/// again (the manifold's features cannot have changed more than that motion allows). The
/// reference is the full computation, never a reuse, so the error does not accumulate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct PairFrame {
    /// B's collider pose in A's collider frame; `None`: not reusable.
    relative: Option<Pose>,
    /// The normal in A's frame.
    normal_a: Vec3,
    /// Each point's surface point on A, in A's frame, and on B, in B's frame.
    local_a: [Vec3; MAX_MANIFOLD_POINTS],
    local_b: [Vec3; MAX_MANIFOLD_POINTS],
    /// The margin (speculative distance plus sweeps) the points were found within: a pair
    /// whose sweep has grown since (a body set moving) may have new features in reach.
    margin: f32,
    /// Which shapes the points were found on ([`shape_key`]): a collider whose shape was
    /// replaced since is collided afresh even if nothing moved.
    shapes: (u64, u64),
}

/// Tells shapes apart for the manifold reuse: a box by its half extents, a hull by its
/// shared data's address and size (hull data is immutable behind its `Arc`).
fn shape_key(shape: &crate::shape::Shape) -> u64 {
    use crate::shape::Shape;
    match shape {
        Shape::Cuboid { half_extents: e } => {
            let [x, y, z] = e.to_array().map(f32::to_bits);
            (u64::from(x) << 32 | u64::from(y)) ^ (u64::from(z) << 16) ^ 1
        }
        Shape::ConvexHull(h) => {
            (std::sync::Arc::as_ptr(h) as usize as u64) ^ ((h.vertices().len() as u64) << 48)
        }
        _ => 0,
    }
}

/// Largest relative translation (m) of a polytope pair over which its manifold is reused.
pub const REUSE_DISTANCE: f32 = 0.00025;

/// Largest relative rotation (rad, about 1 degree) over which a manifold is reused: at the
/// 0.15 m a humanoid's hull reaches from its centre, 2.6 mm of point motion at most.
pub const REUSE_ANGLE: f32 = 0.0175;

impl PairFrame {
    /// The frame of a manifold just computed at these collider poses.
    fn of(
        m: &ContactManifold,
        pose_a: &Pose,
        pose_b: &Pose,
        margin: f32,
        shapes: (u64, u64),
    ) -> PairFrame {
        let mut f = PairFrame {
            relative: Some(pose_a.inverse().mul_pose(pose_b)),
            normal_a: pose_a.inverse_transform_vector(m.normal),
            margin,
            shapes,
            ..PairFrame::default()
        };
        for (k, p) in m.points().iter().enumerate() {
            let half = 0.5 * p.separation * m.normal;
            f.local_a[k] = pose_a.inverse_transform_point(p.point - half);
            f.local_b[k] = pose_b.inverse_transform_point(p.point + half);
        }
        f
    }

    /// The manifold `prev` rebuilt at these poses, if the pair has moved little enough since
    /// its frame was taken, its margin has not grown, and every point is still within
    /// `margin`.
    fn reuse(
        &self,
        prev: &ContactManifold,
        (pose_a, pose_b): (&Pose, &Pose),
        margin: f32,
        shapes: (u64, u64),
    ) -> Option<ContactManifold> {
        let reference = self.relative?;
        if shapes != self.shapes {
            return None;
        }
        let now = pose_a.inverse().mul_pose(pose_b);
        let moved = (now.position - reference.position).length_squared();
        // |dot| = cos(angle / 2) between the two relative rotations.
        let turned = now.rotation.dot(reference.rotation).abs();
        if !(moved <= REUSE_DISTANCE * REUSE_DISTANCE
            && turned >= (0.5 * REUSE_ANGLE).cos()
            && margin <= self.margin + REUSE_DISTANCE)
        {
            return None;
        }
        let mut m = *prev;
        m.normal = pose_a.transform_vector(self.normal_a);
        for k in 0..prev.count as usize {
            let on_a = pose_a.transform_point(self.local_a[k]);
            let on_b = pose_b.transform_point(self.local_b[k]);
            let separation = m.normal.dot(on_b - on_a);
            if !(separation <= margin) {
                return None;
            }
            m.points[k].point = 0.5 * (on_a + on_b);
            m.points[k].separation = separation;
        }
        Some(m)
    }
}

/// A polytope pair the narrowphase last proved farther apart than its margin, with the axis
/// that proved it: while the pair's gap along that axis (two support scans) stays above the
/// margin it cannot touch, and its GJK and SAT are skipped. The skip gives the same result as
/// the full test (no manifold) whenever the full test's own proof holds, so it changes
/// nothing but the cost: a standing character's near-but-apart hull pairs (thigh - thigh,
/// shin - shin, hand - thigh) each ran a full GJK every step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ApartPair {
    entity_a: u64,
    entity_b: u64,
    /// The separating axis in A's collider frame (unit, from A towards B): it turns with A,
    /// so only the motion of B relative to A can close the gap.
    axis_a: Vec3,
    /// Which shapes it was found for ([`shape_key`]).
    shapes: (u64, u64),
}

/// How far above the margin an axis gap must be to skip the full test (m): well above GJK's
/// stop tolerance (a micrometre on a humanoid's hulls), so a pair the skip calls apart is
/// one the full test's GJK proves apart too.
const APART_SLACK: f32 = 1.0e-4;

/// How far a collider's grown box must clear a plane to skip their pair (m): far above the
/// rounding of the box and of the plane test, so a skipped pair is one the narrowphase
/// finds apart too.
const PLANE_CULL_SLACK: f32 = 1.0e-4;

/// Fewest tree proxies for which the pair search runs on the rayon pool (below, the
/// hand-off costs more than the search: a humanoid's 19 proxies take a few microseconds).
const PARALLEL_PAIRS_MIN_PROXIES: usize = 512;

/// Fewest solved manifolds (joints) for which the contact constraints (the joints'
/// effective masses) are prepared on the rayon pool.
const PARALLEL_PREPARE_MIN: usize = 256;

/// Sorted lists searched by [`seek`].
trait Keyed {
    fn key(&self) -> (u64, u64, u32);
}

impl Keyed for ApartPair {
    fn key(&self) -> (u64, u64, u32) {
        (self.entity_a, self.entity_b, 0)
    }
}

impl Keyed for Contact {
    fn key(&self) -> (u64, u64, u32) {
        Contact::key(self)
    }
}

impl Contact {
    fn key(&self) -> (u64, u64, u32) {
        (
            self.entity_a.to_bits().get(),
            self.entity_b.to_bits().get(),
            self.manifold.sub_id,
        )
    }
}

/// Solver scratch: flat arrays indexed by dense body id, rebuilt each step.
#[derive(Clone, Debug, Default)]
pub(crate) struct Scratch {
    /// Joint entities sorted by id: the order joints are prepared in.
    pub joint_order: Vec<hecs::Entity>,
    pub entities: Vec<hecs::Entity>,
    pub kinds: Vec<BodyKind>,
    pub sleeping: Vec<bool>,
    pub solver_bodies: Vec<SolverBody>,
    pub integration: Vec<BodyIntegration>,
    pub world_com: Vec<Vec3>,
    pub local_com: Vec<Vec3>,
    /// Entity index -> dense id (u32::MAX when absent).
    pub dense_of: Vec<u32>,
    /// Collider proxies: dense body id, world pose, world AABB (enlarged).
    pub proxy_body: Vec<u32>,
    pub proxy_pose: Vec<Pose>,
    pub proxy_aabb: Vec<Aabb>,
    pub proxy_sweep: Vec<f32>,
    /// Each proxy's collider, copied once per step (shapes are cheap: hulls and meshes are
    /// shared through `Arc`), so the narrowphase and prepare need no ECS lookups.
    pub proxy_collider: Vec<Collider>,
    /// Dense body id -> its collider proxy (u32::MAX when it has none).
    pub body_proxy: Vec<u32>,
    /// Proxies of unbounded shapes (planes), kept out of the BVH.
    pub plane_proxies: Vec<u32>,
    /// Boxes handed to the BVH and, per BVH id, the proxy it stands for.
    pub bvh_aabbs: Vec<Aabb>,
    pub bvh_proxy: Vec<u32>,
    pub pairs: Vec<(u32, u32)>,
    pub manifold_scratch: Vec<ContactManifold>,
    pub contact_constraints: Vec<ContactConstraint>,
    pub contact_of_constraint: Vec<u32>,
    pub joint_constraints: Vec<JointConstraint>,
    pub joint_entities: Vec<hecs::Entity>,
    /// Event thresholds of each prepared joint.
    pub joint_thresholds: Vec<JointThresholds>,
    /// Kinematic bodies with a target this step: dense id and the target pose.
    pub kinematic_targets: Vec<(u32, Pose)>,
    /// Whether each body was asleep when the step began (before anything woke it).
    pub was_sleeping: Vec<bool>,
    /// The touching pairs being built this step.
    pub touching_next: Vec<Touching>,
    /// Contacts that began this step, before sorting.
    pub began: Vec<PhysicsEvent>,
    /// Jointed body pairs (dense ids) that do not collide, and the same as partner lists:
    /// body `i`'s partners are `partners[partner_start[i]..partner_start[i + 1]]`.
    pub jointed_pairs: Vec<(u64, u64)>,
    pub partner_start: Vec<u32>,
    pub partner_fill: Vec<u32>,
    pub partners: Vec<u32>,
    pub contacts_back: Vec<Contact>,
    pub apart_back: Vec<ApartPair>,
    /// Validation's body list (entity bits by entity id, 0 where none).
    pub valid_bodies: Vec<u64>,
    pub joint_impulses_back: Vec<(u64, JointImpulses)>,
    /// The solve's island groups and the temporaries of their permutations.
    pub groups: SolverGroups,
    pub permute_buffers: PermuteBuffers,
    pub joint_entities_tmp: Vec<hecs::Entity>,
    pub joint_thresholds_tmp: Vec<JointThresholds>,
    pub contact_of_constraint_tmp: Vec<u32>,
    /// Per-chunk outputs of the parallel narrowphase.
    pub narrowphase_chunks: Vec<NarrowphaseChunk>,
}

/// Settings, caches and scratch of one physics world.
///
/// ```
/// use marionette_physics::{Collider, PhysicsContext, Pose, RigidBody, Settings, Shape, Velocity};
/// use glam::Vec3;
///
/// let mut world = hecs::World::new();
/// world.spawn((RigidBody::fixed(), Pose::IDENTITY, Velocity::default(), Collider::new(Shape::plane(Vec3::Y))));
/// let mp = Shape::sphere(0.1).mass_properties(1000.0).unwrap();
/// let ball = world.spawn((
///     RigidBody::dynamic().with_mass_properties(mp).unwrap(),
///     Pose::from_translation(Vec3::new(0.0, 1.0, 0.0)),
///     Velocity::default(),
///     Collider::new(Shape::sphere(0.1)),
/// ));
/// let mut physics = PhysicsContext::new(Settings::default());
/// for _ in 0..120 {
///     physics.step(&mut world, 1.0 / 60.0).unwrap();
/// }
/// let y = world.get::<&Pose>(ball).unwrap().position.y;
/// assert!((y - 0.1).abs() < 0.01, "the ball rests on the plane: y = {y}");
/// ```
#[derive(Clone, Debug)]
pub struct PhysicsContext {
    /// Settings, read at every step.
    pub settings: Settings,
    pub(crate) contacts: Vec<Contact>,
    /// Polytope pairs last proved apart, sorted by key (see [`ApartPair`]).
    pub(crate) apart: Vec<ApartPair>,
    pub(crate) joint_impulses: Vec<(u64, JointImpulses)>,
    pub(crate) excluded_pairs: BTreeSet<(u64, u64)>,
    pub(crate) broadphase: BroadPhase,
    pub(crate) islands: Islands,
    pub(crate) step_count: u64,
    pub(crate) matched_points: usize,
    pub(crate) reused_manifolds: usize,
    pub(crate) apart_pairs: usize,
    /// Pairs touching after the last step, sorted by key (for contact began / ended).
    pub(crate) touching: Vec<Touching>,
    /// Events not yet drained.
    pub(crate) events: Vec<PhysicsEvent>,
    pub(crate) scratch: Scratch,
    /// The contacts by body, rebuilt with the contact list.
    pub(crate) contact_index: crate::contact_index::ContactIndex,
}

/// How close (m) a new contact point must be to an old one of the same pair to inherit its
/// impulse when their feature ids differ.
const MATCH_DISTANCE: f32 = 0.01;

/// Boxes and hulls: the shapes whose pairs the narrowphase answers with one SAT manifold.
fn is_polytope(shape: &crate::shape::Shape) -> bool {
    matches!(
        shape,
        crate::shape::Shape::Cuboid { .. } | crate::shape::Shape::ConvexHull(_)
    )
}

fn pair_key(a: hecs::Entity, b: hecs::Entity) -> (u64, u64) {
    let (x, y) = (a.to_bits().get(), b.to_bits().get());
    if x < y { (x, y) } else { (y, x) }
}

impl PhysicsContext {
    /// A context with these settings.
    pub fn new(settings: Settings) -> Self {
        Self {
            settings,
            contacts: Vec::new(),
            apart: Vec::new(),
            joint_impulses: Vec::new(),
            excluded_pairs: BTreeSet::new(),
            broadphase: BroadPhase::default(),
            islands: Islands::default(),
            step_count: 0,
            matched_points: 0,
            reused_manifolds: 0,
            apart_pairs: 0,
            touching: Vec::new(),
            events: Vec::new(),
            scratch: Scratch::default(),
            contact_index: Default::default(),
        }
    }

    /// Steps taken so far.
    pub fn step_count(&self) -> u64 {
        self.step_count
    }

    /// Never let the colliders of `a` and `b` collide (for example bodies that share vertices).
    pub fn exclude_pair(&mut self, a: hecs::Entity, b: hecs::Entity) {
        self.excluded_pairs.insert(pair_key(a, b));
    }

    /// Let `a` and `b` collide again after [`exclude_pair`](Self::exclude_pair).
    pub fn include_pair(&mut self, a: hecs::Entity, b: hecs::Entity) {
        self.excluded_pairs.remove(&pair_key(a, b));
    }

    /// True when the pair was excluded.
    pub fn is_pair_excluded(&self, a: hecs::Entity, b: hecs::Entity) -> bool {
        self.excluded_pairs.contains(&pair_key(a, b))
    }

    /// The persistent contacts of the last step, in a deterministic order.
    pub fn contacts(&self) -> &[Contact] {
        &self.contacts
    }

    /// The contacts of the last step that name `body` (as A or B), in the order of
    /// [`contacts`](Self::contacts). A lookup in a table rebuilt with the contact list, so a
    /// character reads its own contacts without scanning the whole world's.
    ///
    /// ```
    /// use marionette_physics::{Collider, PhysicsContext, Pose, RigidBody, Settings, Shape, Velocity};
    /// use glam::Vec3;
    ///
    /// let mut world = hecs::World::new();
    /// let floor = world.spawn((RigidBody::fixed(), Pose::IDENTITY, Velocity::default(),
    ///     Collider::new(Shape::plane(Vec3::Y))));
    /// let mp = Shape::sphere(0.1).mass_properties(1000.0).unwrap();
    /// let ball = world.spawn((
    ///     RigidBody::dynamic().with_mass_properties(mp).unwrap(),
    ///     Pose::from_translation(Vec3::new(0.0, 0.1, 0.0)),
    ///     Velocity::default(),
    ///     Collider::new(Shape::sphere(0.1)),
    /// ));
    /// let mut physics = PhysicsContext::new(Settings::default());
    /// physics.step(&mut world, 1.0 / 60.0).unwrap();
    /// let touching: Vec<_> = physics.contacts_of(ball).collect();
    /// assert_eq!(touching.len(), 1);
    /// assert!(touching[0].entity_a == floor || touching[0].entity_b == floor);
    /// ```
    pub fn contacts_of(&self, body: hecs::Entity) -> impl Iterator<Item = &Contact> + '_ {
        self.contact_indices_of(body)
            .map(move |i| &self.contacts[i as usize])
    }

    /// Indices into [`contacts`](Self::contacts) of the contacts that name `body`, ascending:
    /// to merge several bodies' contacts in the list's order.
    pub fn contact_indices_of(&self, body: hecs::Entity) -> impl Iterator<Item = u32> + '_ {
        self.contact_index
            .of_slot(body.id())
            .iter()
            .copied()
            .filter(move |&i| {
                let c = &self.contacts[i as usize];
                c.entity_a == body || c.entity_b == body
            })
    }

    /// The warm-start impulses a joint carried out of the last step.
    pub fn joint_impulses(&self, joint: hecs::Entity) -> Option<JointImpulses> {
        let key = joint.to_bits().get();
        self.joint_impulses
            .binary_search_by_key(&key, |(k, _)| *k)
            .ok()
            .map(|i| self.joint_impulses[i].1)
    }

    /// Wakes a sleeping body (and, at the next step, its island).
    pub fn wake(world: &mut hecs::World, body: hecs::Entity) -> Result<(), PhysicsError> {
        let mut rb = world
            .get::<&mut RigidBody>(body)
            .map_err(|_| PhysicsError::NoSuchBody(body))?;
        rb.sleep.sleeping = false;
        rb.sleep.idle_time = 0.0;
        Ok(())
    }

    /// Advances `world` by `dt` seconds.
    ///
    /// Returns an error, and changes nothing, when `dt`, the settings or anything in the world
    /// is invalid (non-finite poses, velocities or forces, joints naming missing bodies, ...).
    /// With [`StepChecks`](crate::StepChecks) enabled (debug builds and tests), a step that
    /// ends in an insane state returns [`PhysicsError::StepCheck`] after it was taken.
    pub fn step(&mut self, world: &mut hecs::World, dt: f32) -> Result<StepStats, PhysicsError> {
        // 1. Validate: from here on nothing can fail.
        let mut clock = std::time::Instant::now();
        let mut lap = || {
            let now = std::time::Instant::now();
            let t = (now - clock).as_secs_f32();
            clock = now;
            t
        };
        validate::validate_world_with(world, &self.settings, dt, &mut self.scratch.valid_bodies)?;
        let mut stats = StepStats::default();
        let settings = self.settings;
        let substeps = settings.substeps.max(1);
        let h = dt / substeps as f32;

        // 2. Gather.
        self.gather(world, dt);
        stats.timings.gather = lap();
        // 3. Broadphase.
        self.find_candidate_pairs(world);
        stats.candidate_pairs = self.scratch.pairs.len();
        stats.timings.broadphase = lap();
        // 4. Narrowphase.
        self.matched_points = 0;
        self.reused_manifolds = 0;
        self.apart_pairs = 0;
        self.update_contacts();
        stats.matched_points = self.matched_points;
        stats.reused_manifolds = self.reused_manifolds;
        stats.apart_pairs = self.apart_pairs;
        stats.timings.narrowphase = lap();
        // 5. Islands: wake what touches awake bodies, decide what is solved.
        let islands =
            self.islands
                .build(&mut self.scratch, &self.contacts, settings.sleeping, world);
        stats.islands = islands;
        stats.timings.islands = lap();
        // 6. Prepare.
        self.prepare_constraints(world, h);
        stats.timings.prepare = lap();
        // 7-8. Substeps and restitution.
        let joint_params = self.joint_params(h);
        let scratch = &mut self.scratch;
        let contact_params = solver::ContactParams {
            h,
            inv_h: 1.0 / h,
            slop: settings.contact_slop,
            push_max: settings.contact_push_max_velocity,
        };
        // Group the constraints by island (permuting them and what runs parallel to them),
        // then solve the groups, in parallel when allowed: bit-identical either way.
        scratch.groups.build(
            ConstraintArrays {
                joints: &mut scratch.joint_constraints,
                joint_side: (
                    Buffered {
                        data: &mut scratch.joint_entities,
                        tmp: &mut scratch.joint_entities_tmp,
                    },
                    Buffered {
                        data: &mut scratch.joint_thresholds,
                        tmp: &mut scratch.joint_thresholds_tmp,
                    },
                ),
                contacts: &mut scratch.contact_constraints,
                contact_side: Buffered {
                    data: &mut scratch.contact_of_constraint,
                    tmp: &mut scratch.contact_of_constraint_tmp,
                },
            },
            &mut scratch.permute_buffers,
            &scratch.solver_bodies,
            &scratch.integration,
            &scratch.kinds,
            self.islands.roots(),
        );
        let zeroed = scratch.groups.solve(
            &mut scratch.solver_bodies,
            &mut scratch.joint_constraints,
            &mut scratch.contact_constraints,
            &SolveParams {
                settings: &settings,
                contact_params: &contact_params,
                joint_params: &joint_params,
                substeps,
                h,
            },
            settings.parallel,
        );
        stats.solver_groups = scratch.groups.len();
        stats.zeroed_velocity = zeroed.map(|id| scratch.entities[id as usize]);
        stats.timings.solve = lap();
        // 9. Store impulses.
        self.store_impulses(world);
        // 10. Write back.
        stats.awake_bodies = self.write_back(world);
        stats.manifolds = self
            .contacts
            .iter()
            .filter(|c| c.manifold.count > 0)
            .count();
        stats.contact_points = self
            .contacts
            .iter()
            .map(|c| c.manifold.count as usize)
            .sum();
        stats.joints = self.scratch.joint_constraints.len();
        // 11. Sleep.
        if settings.sleeping {
            self.islands
                .update_sleep(&mut self.scratch, world, dt, &settings);
        }
        // 12. Events.
        self.collect_events(world, h);
        let step = self.step_count;
        self.step_count += 1;
        stats.timings.finish = lap();
        // 13. Checks (debug builds and tests): they read only, so the world evolves the same.
        if settings.checks.enabled {
            validate::check_after_step(world, &settings.checks, step, stats.zeroed_velocity)?;
        }
        Ok(stats)
    }

    /// The events of the last step, in order (see [`crate::events`]), taking them out. Each
    /// step replaces the list, so read it after every step; nothing piles up in a world whose
    /// events nobody reads.
    ///
    /// ```
    /// use marionette_physics::{PhysicsEvent, scenes};
    ///
    /// let mut scene = scenes::box_stack(1, 0.5); // a box on the ground
    /// let mut began = 0;
    /// for _ in 0..60 {
    ///     scene.step(1.0 / 60.0).unwrap();
    ///     for e in scene.context.drain_events() {
    ///         if let PhysicsEvent::ContactBegan { impulse, .. } = e {
    ///             assert!(impulse > 0.0);
    ///             began += 1;
    ///         }
    ///     }
    /// }
    /// assert!(began >= 1);
    /// ```
    pub fn drain_events(&mut self) -> std::vec::Drain<'_, PhysicsEvent> {
        self.events.drain(..)
    }

    /// The events of the last step not yet drained.
    pub fn events(&self) -> &[PhysicsEvent] {
        &self.events
    }

    /// Contacts ended and began, joint reports and breaks, wake and sleep changes of this step.
    fn collect_events(&mut self, world: &mut hecs::World, h: f32) {
        self.events.clear();
        let s = &mut self.scratch;
        // Contacts: the pairs touching now, against those touching after the last step.
        let mut next = std::mem::take(&mut s.touching_next);
        next.clear();
        let mut began = std::mem::take(&mut s.began);
        began.clear();
        let dense = |e: hecs::Entity| {
            s.dense_of
                .get(e.id() as usize)
                .copied()
                .filter(|&d| (d as usize) < s.entities.len() && s.entities[d as usize] == e)
        };
        for c in &self.contacts {
            let key = pair_key(c.entity_a, c.entity_b);
            let (da, db) = (dense(c.entity_a), dense(c.entity_b));
            let solved = da.is_some_and(|d| s.solved(d as usize))
                || db.is_some_and(|d| s.solved(d as usize));
            let touching = if solved {
                c.impulses[..c.manifold.count as usize]
                    .iter()
                    .any(|p| p.step_normal > 0.0)
            } else {
                // Asleep or static: as it was.
                self.touching.binary_search_by_key(&key, |t| t.key).is_ok()
            };
            // A mesh pair has one contact per part: the first touching one stands for it.
            if !touching || next.last().is_some_and(|t: &Touching| t.key == key) {
                continue;
            }
            let (entity_a, entity_b) = if c.entity_a.to_bits().get() == key.0 {
                (c.entity_a, c.entity_b)
            } else {
                (c.entity_b, c.entity_a)
            };
            next.push(Touching {
                key,
                entity_a,
                entity_b,
            });
            if self.touching.binary_search_by_key(&key, |t| t.key).is_err() {
                let points = c.manifold.points();
                let (mut best, mut total) = (0usize, 0.0f32);
                for (k, p) in c.impulses[..points.len()].iter().enumerate() {
                    total += p.step_normal;
                    if p.step_normal > c.impulses[best].step_normal {
                        best = k;
                    }
                }
                // The manifold's normal points from its entity_a to its entity_b.
                let normal = if entity_a == c.entity_a {
                    c.manifold.normal
                } else {
                    -c.manifold.normal
                };
                began.push(PhysicsEvent::ContactBegan {
                    entity_a,
                    entity_b,
                    point: points.get(best).map_or(Vec3::ZERO, |p| p.point),
                    normal,
                    impulse: total,
                });
            }
        }
        next.sort_unstable_by_key(|t| t.key);
        for t in &self.touching {
            if next.binary_search_by_key(&t.key, |n| n.key).is_err() {
                self.events.push(PhysicsEvent::ContactEnded {
                    entity_a: t.entity_a,
                    entity_b: t.entity_b,
                });
            }
        }
        began.sort_by_key(|e| match e {
            PhysicsEvent::ContactBegan {
                entity_a, entity_b, ..
            } => (entity_a.to_bits().get(), entity_b.to_bits().get()),
            _ => (0, 0),
        });
        self.events.append(&mut began);
        s.began = began;
        s.touching_next = std::mem::replace(&mut self.touching, next);

        // Joints: force and torque from the last substep's impulses, in joint entity order
        // (the solve grouped the joints by island: sorted below).
        let inv_h = 1.0 / h.max(f32::MIN_POSITIVE);
        let first_joint_event = self.events.len();
        for ((jc, &joint), t) in s
            .joint_constraints
            .iter()
            .zip(&s.joint_entities)
            .zip(&s.joint_thresholds)
        {
            if !t.any() {
                continue;
            }
            let (force, torque) = jc.impulses.force_torque(inv_h);
            if force > t.break_force || torque > t.break_torque {
                if let Ok(mut j) = world.get::<&mut Joint>(joint) {
                    j.broken = true;
                }
                self.events.push(PhysicsEvent::JointBroke {
                    joint,
                    force,
                    torque,
                });
            } else if force > t.report_force {
                self.events.push(PhysicsEvent::JointForce {
                    joint,
                    force,
                    torque,
                });
            }
        }

        // One event per joint at most: an unstable sort keeps the order and allocates nothing.
        self.events[first_joint_event..].sort_unstable_by_key(|e| match e {
            PhysicsEvent::JointBroke { joint, .. } | PhysicsEvent::JointForce { joint, .. } => {
                joint.to_bits().get()
            }
            _ => u64::MAX,
        });

        // Sleep: woken first, then put to sleep, each in entity order.
        let first_wake_event = self.events.len();
        for (i, (&was, &now)) in s.was_sleeping.iter().zip(&s.sleeping).enumerate() {
            if s.kinds[i] == BodyKind::Dynamic && was && !now {
                self.events.push(PhysicsEvent::Woke {
                    body: s.entities[i],
                });
            }
        }
        for (i, (&was, &now)) in s.was_sleeping.iter().zip(&s.sleeping).enumerate() {
            if s.kinds[i] == BodyKind::Dynamic && !was && now {
                self.events.push(PhysicsEvent::Slept {
                    body: s.entities[i],
                });
            }
        }
        // Woke and Slept separately, by entity (dense ids follow query order).
        let body_of = |e: &PhysicsEvent| match e {
            PhysicsEvent::Woke { body } => (0, body.to_bits().get()),
            PhysicsEvent::Slept { body } => (1, body.to_bits().get()),
            _ => (2, 0),
        };
        self.events[first_wake_event..].sort_unstable_by_key(body_of);
    }

    /// Runs collision detection alone (validate, gather, broadphase, narrowphase) and
    /// refreshes [`contacts`](Self::contacts) without moving anything: for a controller that
    /// must see what touches what before the first step (a character spawned standing).
    /// Points matched to the cache keep their impulses; new points have none. Nothing moves and the
    /// step count is unchanged (a sleeping body that carries a force wakes, as in a step).
    ///
    /// Returns an error, and changes nothing, when the world is invalid.
    pub fn detect_contacts(&mut self, world: &mut hecs::World) -> Result<(), PhysicsError> {
        validate::validate_world_with(world, &self.settings, 1.0, &mut self.scratch.valid_bodies)?;
        self.gather(world, 0.0);
        self.find_candidate_pairs(world);
        self.matched_points = 0;
        self.update_contacts();
        Ok(())
    }

    fn gather(&mut self, world: &mut hecs::World, dt: f32) {
        let s = &mut self.scratch;
        let settings = &self.settings;
        s.entities.clear();
        s.kinds.clear();
        s.sleeping.clear();
        s.was_sleeping.clear();
        s.solver_bodies.clear();
        s.integration.clear();
        s.world_com.clear();
        s.local_com.clear();
        s.proxy_body.clear();
        s.proxy_pose.clear();
        s.proxy_aabb.clear();
        s.proxy_sweep.clear();
        s.plane_proxies.clear();
        s.proxy_collider.clear();
        s.body_proxy.clear();
        s.bvh_aabbs.clear();
        s.bvh_proxy.clear();
        // Bodies in query order: dense ids are only indices, nothing is summed or solved in
        // their order (contacts are sorted by entity pair, joints by entity below), so the
        // results do not depend on how hecs lays archetypes out.
        s.kinematic_targets.clear();
        for (entity, body, pose, vel, force, collider, target) in world
            .query_mut::<(
                hecs::Entity,
                &mut RigidBody,
                &Pose,
                &Velocity,
                Option<&ExternalForce>,
                Option<&Collider>,
                Option<&KinematicTarget>,
            )>()
            .into_iter()
        {
            let dense = s.entities.len() as u32;
            let index = entity.id() as usize;
            if s.dense_of.len() <= index {
                s.dense_of.resize(index + 1, u32::MAX);
            }
            s.dense_of[index] = dense;
            s.was_sleeping.push(body.sleep.sleeping);
            // A force or a velocity set by the user wakes a sleeping body.
            let pushed = force.is_some_and(|f| f.force != Vec3::ZERO || f.torque != Vec3::ZERO);
            if body.sleep.sleeping
                && (pushed || vel.linear != Vec3::ZERO || vel.angular != Vec3::ZERO)
            {
                body.sleep.sleeping = false;
                body.sleep.idle_time = 0.0;
            }
            let rotation = pose.rotation.normalize();
            let com = pose.position + rotation * body.local_com();
            let dynamic = body.kind == BodyKind::Dynamic;
            let inv_mass = body.inv_mass();
            let inv_inertia = body.world_inv_inertia(&Pose::new(pose.position, rotation));
            let (mut linear_acceleration, mut angular_acceleration) = (Vec3::ZERO, Vec3::ZERO);
            if dynamic {
                linear_acceleration = settings.gravity * body.gravity_scale;
                if let Some(f) = force {
                    linear_acceleration += f.force * inv_mass;
                    angular_acceleration = inv_inertia * f.torque;
                }
            }
            let (lin, ang) = match (body.kind, target) {
                (BodyKind::Static, _) => (Vec3::ZERO, Vec3::ZERO),
                // The velocity that takes the body to its target in this step (none while
                // only detecting contacts, dt = 0).
                (BodyKind::Kinematic, Some(t)) if dt > 0.0 => {
                    s.kinematic_targets.push((dense, t.pose));
                    let target_rotation = t.pose.rotation.normalize();
                    let target_com = t.pose.position + target_rotation * body.local_com();
                    (
                        (target_com - com) / dt,
                        rotation_vector(target_rotation * rotation.conjugate()) / dt,
                    )
                }
                _ => (vel.linear, vel.angular),
            };
            s.entities.push(entity);
            s.body_proxy.push(if collider.is_some() {
                s.proxy_body.len() as u32
            } else {
                u32::MAX
            });
            s.kinds.push(body.kind);
            s.sleeping.push(body.sleep.sleeping);
            s.solver_bodies.push(SolverBody {
                linear_velocity: lin.into(),
                angular_velocity: ang.into(),
                delta_position: glam::Vec3A::ZERO,
                rotation,
                inv_mass,
                inv_inertia: inv_inertia.into(),
            });
            s.integration.push(BodyIntegration {
                linear_acceleration: linear_acceleration.into(),
                angular_acceleration: angular_acceleration.into(),
                linear_damping: body.linear_damping,
                angular_damping: body.angular_damping,
                moves: body.kind != BodyKind::Static,
                dynamic,
            });
            s.world_com.push(com);
            s.local_com.push(body.local_com());
            if let Some(collider) = collider {
                let collider_pose = collider.world_pose(&Pose::new(pose.position, rotation));
                let aabb = collider.shape.world_aabb(&collider_pose);
                // How far any point of the collider can travel this step: the speculative
                // margin grows with it so fast bodies meet what is in their way.
                let reach = (aabb.half_extents().length()
                    + (com - collider_pose.position).length())
                    * ang.length();
                let sweep = if body.kind == BodyKind::Static {
                    0.0
                } else {
                    dt * (lin.length() + reach)
                };
                let proxy = s.proxy_body.len() as u32;
                let enlarged = aabb.expanded(settings.speculative_distance + sweep);
                s.proxy_body.push(dense);
                s.proxy_pose.push(collider_pose);
                s.proxy_aabb.push(enlarged);
                s.proxy_sweep.push(sweep);
                s.proxy_collider.push(collider.clone());
                if collider.shape.local_aabb().is_none() {
                    s.plane_proxies.push(proxy);
                } else {
                    s.bvh_aabbs.push(enlarged);
                    s.bvh_proxy.push(proxy);
                }
            }
        }
    }

    fn find_candidate_pairs(&mut self, world: &hecs::World) {
        let s = &mut self.scratch;
        // Jointed pairs that must not collide, as per-body partner lists (compressed rows by
        // dense id): a ragdoll body has at most a handful, so a scan beats any search.
        let n = s.entities.len();
        s.partner_start.clear();
        s.partner_start.resize(n + 1, 0);
        s.jointed_pairs.clear();
        for joint in world.query::<&Joint>().iter() {
            if !joint.collide_connected && !joint.broken {
                let a = s.dense_of[joint.body_a.id() as usize];
                let b = s.dense_of[joint.body_b.id() as usize];
                s.jointed_pairs.push((a as u64, b as u64));
                s.partner_start[a as usize + 1] += 1;
                s.partner_start[b as usize + 1] += 1;
            }
        }
        for i in 0..n {
            s.partner_start[i + 1] += s.partner_start[i];
        }
        s.partners.clear();
        s.partners.resize(s.partner_start[n] as usize, 0);
        s.partner_fill.clear();
        s.partner_fill.extend_from_slice(&s.partner_start[..n]);
        for &(a, b) in &s.jointed_pairs {
            let (a, b) = (a as usize, b as usize);
            s.partners[s.partner_fill[a] as usize] = b as u32;
            s.partner_fill[a] += 1;
            s.partners[s.partner_fill[b] as usize] = a as u32;
            s.partner_fill[b] += 1;
        }
        self.broadphase.update(&s.bvh_aabbs, UpdateStrategy::Refit);
        s.pairs.clear();
        if self.settings.parallel && s.bvh_aabbs.len() >= PARALLEL_PAIRS_MIN_PROXIES {
            self.broadphase.find_pairs_parallel(&mut s.pairs);
        } else {
            self.broadphase.find_pairs(&mut s.pairs);
        }
        for pair in s.pairs.iter_mut() {
            let (p, q) = (s.bvh_proxy[pair.0 as usize], s.bvh_proxy[pair.1 as usize]);
            *pair = (p.min(q), p.max(q));
        }
        // Planes are unbounded: pair them with every collider that can move, unless the
        // collider's box (already grown by the speculative distance and its sweep) lies
        // wholly above the plane's own reach: then no point of it is within the pair's
        // margin and the narrowphase would find nothing (a standing character's 19 bodies
        // each ran a plane test every step; its two feet are the ones near the ground).
        for &plane in &s.plane_proxies {
            let plane_side = match s.proxy_collider[plane as usize].shape {
                Shape::Plane { normal } => {
                    let pose = &s.proxy_pose[plane as usize];
                    let n = pose.transform_vector(normal);
                    Some((n, n.dot(pose.position) + s.proxy_sweep[plane as usize]))
                }
                _ => None,
            };
            for other in 0..s.proxy_body.len() as u32 {
                if other == plane
                    || s.kinds[s.proxy_body[other as usize] as usize] == BodyKind::Static
                {
                    continue;
                }
                if let Some((n, reach)) = plane_side {
                    let b = &s.proxy_aabb[other as usize];
                    let lowest = n.dot(b.center()) - n.abs().dot(b.half_extents());
                    if lowest - reach > PLANE_CULL_SLACK {
                        continue;
                    }
                }
                s.pairs.push((plane.min(other), plane.max(other)));
            }
        }
        s.pairs.sort_unstable();
        let excluded = &self.excluded_pairs;
        s.pairs.retain(|&(p, q)| {
            let (ba, bb) = (
                s.proxy_body[p as usize] as usize,
                s.proxy_body[q as usize] as usize,
            );
            let (ka, kb) = (s.kinds[ba], s.kinds[bb]);
            if ka != BodyKind::Dynamic && kb != BodyKind::Dynamic {
                return false;
            }
            // Two sleeping bodies, or a sleeping body and a static one: keep last step's manifold.
            let resting = |i: usize| s.kinds[i] != BodyKind::Dynamic || s.sleeping[i];
            if resting(ba) && resting(bb) && (s.sleeping[ba] || s.sleeping[bb]) {
                return true;
            }
            let partners =
                &s.partners[s.partner_start[ba] as usize..s.partner_start[ba + 1] as usize];
            if partners.contains(&(bb as u32)) {
                return false;
            }
            excluded.is_empty() || !excluded.contains(&pair_key(s.entities[ba], s.entities[bb]))
        });
    }

    fn update_contacts(&mut self) {
        use rayon::prelude::*;
        let s = &mut self.scratch;
        // Double-buffered: last step's list is read while this step's is filled, then they swap.
        let old = std::mem::take(&mut self.contacts);
        let mut new_contacts = std::mem::take(&mut s.contacts_back);
        new_contacts.clear();
        let old_apart = std::mem::take(&mut self.apart);
        let mut new_apart = std::mem::take(&mut s.apart_back);
        new_apart.clear();
        let inputs = PairInputs {
            proxy_body: &s.proxy_body,
            entities: &s.entities,
            sleeping: &s.sleeping,
            kinds: &s.kinds,
            proxy_collider: &s.proxy_collider,
            proxy_pose: &s.proxy_pose,
            proxy_sweep: &s.proxy_sweep,
            speculative_distance: self.settings.speculative_distance,
            old: &old,
            old_apart: &old_apart,
        };
        if self.settings.parallel && s.pairs.len() >= 4 * NARROWPHASE_CHUNK {
            // Fixed-size chunks, each into its own buffer, joined in chunk order: the sort
            // below gives the same list whatever ran where.
            let chunks = s.pairs.len().div_ceil(NARROWPHASE_CHUNK);
            if s.narrowphase_chunks.len() < chunks {
                s.narrowphase_chunks.resize_with(chunks, Default::default);
            }
            s.pairs
                .par_chunks(NARROWPHASE_CHUNK)
                .zip(s.narrowphase_chunks[..chunks].par_iter_mut())
                .for_each(|(pairs, out)| {
                    out.contacts.clear();
                    out.apart.clear();
                    out.counts = PairCounts::default();
                    let mut cursors = [0; 2];
                    for &(p, q) in pairs {
                        inputs.collide_pair(
                            p,
                            q,
                            (&mut out.contacts, &mut out.apart),
                            &mut out.manifolds,
                            &mut out.counts,
                            &mut cursors,
                        );
                    }
                });
            for out in &s.narrowphase_chunks[..chunks] {
                new_contacts.extend_from_slice(&out.contacts);
                new_apart.extend_from_slice(&out.apart);
                self.matched_points += out.counts.matched;
                self.reused_manifolds += out.counts.reused;
                self.apart_pairs += out.counts.apart;
            }
        } else {
            let mut counts = PairCounts::default();
            let mut cursors = [0; 2];
            for &(p, q) in &s.pairs {
                inputs.collide_pair(
                    p,
                    q,
                    (&mut new_contacts, &mut new_apart),
                    &mut s.manifold_scratch,
                    &mut counts,
                    &mut cursors,
                );
            }
            self.matched_points += counts.matched;
            self.reused_manifolds += counts.reused;
            self.apart_pairs += counts.apart;
        }
        new_contacts.sort_unstable_by_key(|c| c.key());
        self.contacts = new_contacts;
        s.contacts_back = old;
        new_apart.sort_unstable_by_key(|a| a.key());
        self.apart = new_apart;
        s.apart_back = old_apart;
        self.contact_index.rebuild(&self.contacts);
    }

    fn joint_params(&self, h: f32) -> solver::JointParams {
        solver::JointParams {
            h,
            inv_h: 1.0 / h,
            two_pass_drives: self.settings.relax_iterations > 0,
            max_drive_omega: std::f32::consts::TAU
                * self
                    .settings
                    .effective_joint_hertz(h * self.settings.substeps.max(1) as f32),
        }
    }

    fn prepare_constraints(&mut self, world: &hecs::World, h: f32) {
        let settings = self.settings;
        let joint_params = self.joint_params(h);
        let s = &mut self.scratch;
        let contact_hertz = settings.effective_contact_hertz(h * settings.substeps.max(1) as f32);
        let contact_soft =
            Softness::from_frequency(contact_hertz, settings.contact_damping_ratio, h);
        let static_soft =
            Softness::from_frequency(2.0 * contact_hertz, settings.contact_damping_ratio, h);
        let joint_hertz = settings.effective_joint_hertz(h * settings.substeps.max(1) as f32);
        let joint_soft = Softness::from_frequency(joint_hertz, settings.joint_damping_ratio, h);

        // Which contacts are solved (serial, cheap), then their constraints, each from its
        // own contact alone: on the rayon pool for a large world, in the same order either
        // way, so the result does not depend on the thread count.
        s.contact_of_constraint.clear();
        for (ci, c) in self.contacts.iter().enumerate() {
            let (ia, ib) = (
                s.dense_of[c.entity_a.id() as usize] as usize,
                s.dense_of[c.entity_b.id() as usize] as usize,
            );
            if !(s.solved(ia) || s.solved(ib)) || c.manifold.count == 0 {
                continue;
            }
            let (pa, pb) = (s.body_proxy[ia], s.body_proxy[ib]);
            if pa == u32::MAX || pb == u32::MAX {
                continue;
            }
            s.contact_of_constraint.push(ci as u32);
        }
        let contacts = &self.contacts;
        let prepare = |ci: u32| {
            let c = &contacts[ci as usize];
            let (ia, ib) = (
                s.dense_of[c.entity_a.id() as usize] as usize,
                s.dense_of[c.entity_b.id() as usize] as usize,
            );
            let (pa, pb) = (s.body_proxy[ia], s.body_proxy[ib]);
            let (ca, cb) = (
                &s.proxy_collider[pa as usize],
                &s.proxy_collider[pb as usize],
            );
            let mut inputs = [ContactInput::default(); MAX_MANIFOLD_POINTS];
            for (k, p) in c.manifold.points().iter().enumerate() {
                let imp = if settings.warm_starting {
                    c.impulses[k]
                } else {
                    PointImpulse::default()
                };
                inputs[k] = ContactInput {
                    world_point: p.point,
                    separation: p.separation,
                    normal_impulse: imp.normal,
                    friction_impulse: imp.friction,
                    anchor: c.impulses[k].anchor,
                };
            }
            let against_static =
                s.solver_bodies[ia].inv_mass == 0.0 || s.solver_bodies[ib].inv_mass == 0.0;
            ContactConstraint::prepare(
                ia as u32,
                ib as u32,
                &s.solver_bodies[ia],
                &s.solver_bodies[ib],
                s.world_com[ia],
                s.world_com[ib],
                c.manifold.normal,
                &inputs[..c.manifold.points().len()],
                (ca.friction * cb.friction).max(0.0).sqrt(),
                ca.restitution.max(cb.restitution),
                ca.rolling_resistance.max(cb.rolling_resistance)
                    * ca.shape.radius().max(cb.shape.radius()),
                if against_static {
                    static_soft
                } else {
                    contact_soft
                },
            )
        };
        if settings.parallel && s.contact_of_constraint.len() >= PARALLEL_PREPARE_MIN {
            use rayon::prelude::*;
            s.contact_of_constraint
                .par_iter()
                .map(|&ci| prepare(ci))
                .collect_into_vec(&mut s.contact_constraints);
        } else {
            s.contact_constraints.clear();
            s.contact_constraints
                .extend(s.contact_of_constraint.iter().map(|&ci| prepare(ci)));
        }

        s.joint_constraints.clear();
        s.joint_entities.clear();
        s.joint_thresholds.clear();
        // Joints in entity order: they are solved in this order, and hecs's query order
        // follows archetypes, which change with the history of added and removed components
        // (a snapshot restore, say). When the query order is already sorted (the usual
        // case) the joints are read from the query itself; otherwise one lookup each.
        let mut order = std::mem::take(&mut s.joint_order);
        order.clear();
        order.extend(
            world
                .query::<(hecs::Entity, &Joint)>()
                .iter()
                .map(|(e, _)| e),
        );
        let sorted = order.windows(2).all(|w| w[0].to_bits() < w[1].to_bits());
        // The joints' effective masses (most of their preparation, and from the bodies
        // alone) on the rayon pool for a large world; the rest reads the ECS, serially.
        let masses_in_parallel = settings.parallel && order.len() >= PARALLEL_PREPARE_MIN;
        let joint_impulses = &self.joint_impulses;
        let mut add = |entity: hecs::Entity, joint: &Joint| {
            if joint.broken {
                return;
            }
            let (ia, ib) = (
                s.dense_of[joint.body_a.id() as usize] as usize,
                s.dense_of[joint.body_b.id() as usize] as usize,
            );
            if !(s.solved(ia) || s.solved(ib)) {
                return;
            }
            let key = entity.to_bits().get();
            let impulses = match joint_impulses.binary_search_by_key(&key, |(k, _)| *k) {
                Ok(i) if settings.warm_starting => joint_impulses[i].1,
                _ => JointImpulses::default(),
            };
            let mut jc = JointConstraint::prepare(
                ia as u32,
                ib as u32,
                joint,
                s.local_com[ia],
                s.local_com[ib],
                s.world_com[ia],
                s.world_com[ib],
                joint_soft,
                impulses,
                &joint_params,
            );
            if !masses_in_parallel {
                jc.prepare_masses(&s.solver_bodies);
            }
            s.joint_constraints.push(jc);
            s.joint_entities.push(entity);
            s.joint_thresholds.push(JointThresholds::of(joint));
        };
        if sorted {
            for (entity, joint) in world.query::<(hecs::Entity, &Joint)>().iter() {
                add(entity, joint);
            }
        } else {
            order.sort_unstable_by_key(|e| e.to_bits());
            for &entity in &order {
                if let Ok(joint) = world.get::<&Joint>(entity) {
                    add(entity, &joint);
                }
            }
        }
        s.joint_order = order;
        if masses_in_parallel {
            use rayon::prelude::*;
            let bodies = &s.solver_bodies;
            s.joint_constraints
                .par_iter_mut()
                .for_each(|jc| jc.prepare_masses(bodies));
        }
    }

    fn store_impulses(&mut self, world: &hecs::World) {
        let s = &self.scratch;
        for (c, &ci) in s.contact_constraints.iter().zip(&s.contact_of_constraint) {
            let contact = &mut self.contacts[ci as usize];
            for k in 0..c.count as usize {
                let (normal, friction) = (c.points[k].normal_impulse, c.friction_impulse(k));
                // A blown-up step must not warm-start the next one with its infinities.
                contact.impulses[k] = if normal.is_finite() && friction.is_finite() {
                    PointImpulse {
                        normal,
                        friction,
                        step_normal: c.points[k].step_normal_impulse,
                        step_friction: c.points[k].step_friction_impulse,
                        anchor: c.next_anchor(k),
                    }
                } else {
                    PointImpulse::default()
                };
            }
        }
        // Joints that were not solved (asleep) keep their impulses.
        let mut next = std::mem::take(&mut self.scratch.joint_impulses_back);
        next.clear();
        let s = &self.scratch;
        for (j, e) in s.joint_constraints.iter().zip(&s.joint_entities) {
            let impulses = if j.impulses.is_finite() {
                j.impulses
            } else {
                JointImpulses::default()
            };
            next.push((e.to_bits().get(), impulses));
        }
        next.sort_unstable_by_key(|(k, _)| *k);
        // Joints not solved this step (asleep) keep their impulses; despawned or broken
        // ones are forgotten, so the cache does not grow with churn.
        let solved_count = next.len();
        for &(k, imp) in &self.joint_impulses {
            if next[..solved_count]
                .binary_search_by_key(&k, |(kk, _)| *kk)
                .is_ok()
            {
                continue;
            }
            let alive = hecs::Entity::from_bits(k)
                .and_then(|e| world.get::<&Joint>(e).ok().map(|j| !j.broken))
                .unwrap_or(false);
            if alive {
                next.push((k, imp));
            }
        }
        next.sort_unstable_by_key(|(k, _)| *k);
        self.scratch.joint_impulses_back = std::mem::replace(&mut self.joint_impulses, next);
    }

    fn write_back(&mut self, world: &mut hecs::World) -> usize {
        let s = &self.scratch;
        let mut solved = 0;
        for (i, &entity) in s.entities.iter().enumerate() {
            if !s.solved(i) {
                continue;
            }
            solved += 1;
            let Ok((body, pose, vel, force)) = world.query_one_mut::<(
                &mut RigidBody,
                &mut Pose,
                &mut Velocity,
                Option<&mut ExternalForce>,
            )>(entity) else {
                continue;
            };
            // Woken by its island this step.
            body.sleep.sleeping = false;
            let b = &s.solver_bodies[i];
            let com = s.world_com[i] + Vec3::from(b.delta_position);
            pose.rotation = b.rotation;
            pose.position = com - b.rotation * body.local_com();
            vel.linear = b.linear_velocity.into();
            vel.angular = b.angular_velocity.into();
            if let Some(f) = force {
                *f = ExternalForce::default();
            }
        }
        // Kinematic bodies end exactly on their targets (integration would leave rounding).
        for &(i, target) in &s.kinematic_targets {
            if let Ok(mut pose) = world.get::<&mut Pose>(s.entities[i as usize]) {
                *pose = Pose::new(target.position, target.rotation.normalize());
            }
        }
        solved
    }

    /// Makes `body` dynamic, kinematic or static between steps, and wakes it. Its velocity is
    /// kept: a kinematic body that followed an animation becomes a dynamic one moving as the
    /// animation did (a ragdoll from the hips down, say); a static body's velocity is zeroed.
    ///
    /// ```
    /// use marionette_physics::{BodyKind, PhysicsContext, Pose, RigidBody, Velocity};
    ///
    /// let mut world = hecs::World::new();
    /// let b = world.spawn((RigidBody::kinematic(), Pose::IDENTITY, Velocity::default()));
    /// PhysicsContext::set_body_kind(&mut world, b, BodyKind::Dynamic).unwrap();
    /// assert!(world.get::<&RigidBody>(b).unwrap().is_dynamic());
    /// ```
    ///
    /// Errors: no such body.
    pub fn set_body_kind(
        world: &mut hecs::World,
        body: hecs::Entity,
        kind: BodyKind,
    ) -> Result<(), PhysicsError> {
        let (rb, vel) = world
            .query_one_mut::<(&mut RigidBody, &mut Velocity)>(body)
            .map_err(|_| PhysicsError::NoSuchBody(body))?;
        rb.kind = kind;
        rb.sleep.sleeping = false;
        rb.sleep.idle_time = 0.0;
        if kind == BodyKind::Static {
            *vel = Velocity::default();
        }
        Ok(())
    }
}

/// Pairs per narrowphase work item when the narrowphase runs in parallel.
const NARROWPHASE_CHUNK: usize = 64;

/// One work item's output of the parallel narrowphase, kept for its capacity.
#[derive(Clone, Debug, Default)]
pub(crate) struct NarrowphaseChunk {
    contacts: Vec<Contact>,
    apart: Vec<ApartPair>,
    manifolds: Vec<ContactManifold>,
    counts: PairCounts,
}

/// What the narrowphase counts while it collides pairs.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct PairCounts {
    matched: usize,
    reused: usize,
    /// Polytope pairs kept apart by their cached axis (see [`ApartPair`]).
    apart: usize,
}

impl NarrowphaseChunk {
    fn buffer_bytes(&self) -> usize {
        crate::memory::capacity_bytes(&self.contacts)
            + crate::memory::capacity_bytes(&self.apart)
            + crate::memory::capacity_bytes(&self.manifolds)
    }
}

/// The index of the first contact of `old` (sorted by key) whose key is not below `key`:
/// `old.partition_point(|c| c.key() < key)`, searched outward from `cursor`, the last answer,
/// which it then holds. The broadphase's pairs come in nearly the order of the contact keys,
/// so a lookup touches a few neighbouring contacts rather than log2(n) scattered ones (a
/// 500-character crowd keeps ~10 MB of contacts: each probe of a bisection is a cache miss).
fn seek<T: Keyed>(old: &[T], key: (u64, u64, u32), cursor: &mut usize) -> usize {
    let n = old.len();
    let h = (*cursor).min(n);
    // Bracket the answer in [lo, hi], doubling the step away from the cursor.
    let (lo, hi) = if h < n && old[h].key() < key {
        let (mut lo, mut hi, mut step) = (h + 1, h + 1, 1);
        while hi < n && old[hi].key() < key {
            lo = hi + 1;
            hi = lo + step;
            step *= 2;
        }
        (lo, hi.min(n))
    } else {
        let (mut lo, mut hi, mut step) = (0, h, 1);
        while hi > 0 {
            let probe = hi.saturating_sub(step);
            if old[probe].key() < key {
                lo = probe + 1;
                break;
            }
            hi = probe;
            step *= 2;
        }
        (lo, hi)
    };
    let i = lo + old[lo..hi].partition_point(|c| c.key() < key);
    *cursor = i;
    i
}

/// The contact of `old` with exactly `key` (keys are unique), by [`seek`].
fn find<T: Keyed>(old: &[T], key: (u64, u64, u32), cursor: &mut usize) -> Option<usize> {
    let i = seek(old, key, cursor);
    (i < old.len() && old[i].key() == key).then_some(i)
}

/// What the narrowphase of one pair reads.
struct PairInputs<'a> {
    proxy_body: &'a [u32],
    entities: &'a [hecs::Entity],
    sleeping: &'a [bool],
    kinds: &'a [BodyKind],
    proxy_collider: &'a [Collider],
    proxy_pose: &'a [Pose],
    proxy_sweep: &'a [f32],
    speculative_distance: f32,
    /// Last step's contacts, sorted by key.
    old: &'a [Contact],
    /// Last step's pairs proved apart, sorted by key.
    old_apart: &'a [ApartPair],
}

impl PairInputs<'_> {
    /// The contacts of proxy pair (p, q), warm-started from last step's, appended to `out.0`;
    /// a polytope pair proved apart goes to `out.1` instead. `cursors` are where the last
    /// lookups in last step's contacts and apart pairs ended (see [`seek`]).
    fn collide_pair(
        &self,
        p: u32,
        q: u32,
        (out, apart_out): (&mut Vec<Contact>, &mut Vec<ApartPair>),
        manifolds: &mut Vec<ContactManifold>,
        counts: &mut PairCounts,
        cursors: &mut [usize; 2],
    ) {
        let s = self;
        let old = self.old;
        let [cursor, apart_cursor] = cursors;
        let (ba, bb) = (
            s.proxy_body[p as usize] as usize,
            s.proxy_body[q as usize] as usize,
        );
        // Order the pair by entity bits so keys and normals are stable.
        let (p, q, ba, bb) = if s.entities[ba].to_bits() <= s.entities[bb].to_bits() {
            (p, q, ba, bb)
        } else {
            (q, p, bb, ba)
        };
        let (ea, eb) = (s.entities[ba], s.entities[bb]);
        let sleeping_pair = (s.sleeping[ba] || s.kinds[ba] != BodyKind::Dynamic)
            && (s.sleeping[bb] || s.kinds[bb] != BodyKind::Dynamic);
        if sleeping_pair {
            // Keep the sleeping pair's manifolds as they were.
            let key = (ea.to_bits().get(), eb.to_bits().get(), 0);
            let lo = seek(old, key, cursor);
            for c in old[lo..]
                .iter()
                .take_while(|c| c.entity_a == ea && c.entity_b == eb)
            {
                out.push(*c);
            }
            if let Some(i) = find(s.old_apart, key, apart_cursor) {
                apart_out.push(s.old_apart[i]);
            }
            return;
        }
        let (ca, cb) = (&s.proxy_collider[p as usize], &s.proxy_collider[q as usize]);
        if !ca.filter.allows(&cb.filter) {
            return;
        }
        let margin =
            self.speculative_distance + s.proxy_sweep[p as usize] + s.proxy_sweep[q as usize];
        let (pose_a, pose_b) = (&s.proxy_pose[p as usize], &s.proxy_pose[q as usize]);
        // Two polytopes (one manifold, sub-shape 0) that have barely moved relative to each
        // other keep last step's points, moved with the shapes: the narrowphase's SAT over
        // two 64-vertex hulls is most of a standing character's collision cost.
        let polytopes = is_polytope(&ca.shape) && is_polytope(&cb.shape);
        let shapes = (shape_key(&ca.shape), shape_key(&cb.shape));
        if polytopes
            && let Some(i) = find(old, (ea.to_bits().get(), eb.to_bits().get(), 0), cursor)
            && let Some(manifold) =
                old[i]
                    .frame
                    .reuse(&old[i].manifold, (pose_a, pose_b), margin, shapes)
        {
            counts.matched += manifold.count as usize;
            counts.reused += 1;
            out.push(Contact { manifold, ..old[i] });
            return;
        }
        manifolds.clear();
        if polytopes {
            let key = (ea.to_bits().get(), eb.to_bits().get(), 0);
            if let Some(i) = find(s.old_apart, key, apart_cursor) {
                let prev = s.old_apart[i];
                if prev.shapes == shapes {
                    let axis = pose_a.transform_vector(prev.axis_a);
                    let gap = narrowphase::polytope::polytope_gap_along(
                        &ca.shape, pose_a, &cb.shape, pose_b, axis,
                    );
                    if gap > margin + APART_SLACK {
                        counts.apart += 1;
                        apart_out.push(prev);
                        return;
                    }
                }
            }
            let mut m = ContactManifold::default();
            let mut axis = None;
            let hit = narrowphase::polytope::polytope_polytope_apart(
                &ca.shape, pose_a, &cb.shape, pose_b, margin, &mut m, &mut axis,
            );
            if hit && m.count > 0 {
                manifolds.push(m);
            } else if let Some(axis) = axis.filter(|a| a.is_finite()) {
                apart_out.push(ApartPair {
                    entity_a: key.0,
                    entity_b: key.1,
                    axis_a: pose_a.inverse_transform_vector(axis),
                    shapes,
                });
            }
        } else {
            narrowphase::collide(&ca.shape, pose_a, &cb.shape, pose_b, margin, manifolds);
        }
        for m in manifolds.iter() {
            let mut contact = Contact {
                entity_a: ea,
                entity_b: eb,
                manifold: *m,
                impulses: Default::default(),
                frame: if polytopes {
                    PairFrame::of(m, pose_a, pose_b, margin, shapes)
                } else {
                    PairFrame::default()
                },
            };
            // Warm start from the same features of last step's manifold; a point whose
            // features changed (a reference face that flipped between two nearly parallel
            // faces) takes the impulse of the old point it sits on, if one is that close.
            if let Some(i) = find(old, contact.key(), cursor) {
                let prev = &old[i];
                let prev_points = prev.manifold.points();
                let mut used = [false; MAX_MANIFOLD_POINTS];
                let mut unmatched = [false; MAX_MANIFOLD_POINTS];
                for (k, point) in m.points().iter().enumerate() {
                    match prev_points.iter().position(|pp| pp.id == point.id) {
                        Some(j) if !used[j] => {
                            contact.impulses[k] = prev.impulses[j];
                            used[j] = true;
                            counts.matched += 1;
                        }
                        _ => unmatched[k] = true,
                    }
                }
                if prev.manifold.normal.dot(m.normal) > 0.99 {
                    for (k, point) in m.points().iter().enumerate() {
                        if !unmatched[k] {
                            continue;
                        }
                        let mut best = (MATCH_DISTANCE * MATCH_DISTANCE, usize::MAX);
                        for (j, pp) in prev_points.iter().enumerate() {
                            let d2 = (pp.point - point.point).length_squared();
                            if !used[j] && d2 < best.0 {
                                best = (d2, j);
                            }
                        }
                        if best.1 != usize::MAX {
                            contact.impulses[k] = prev.impulses[best.1];
                            used[best.1] = true;
                            counts.matched += 1;
                        }
                    }
                }
            }
            out.push(contact);
        }
    }
}

impl Scratch {
    /// Total capacity of the scratch buffers (bytes).
    pub(crate) fn buffer_bytes(&self) -> usize {
        use crate::memory::capacity_bytes as c;
        let mut total = 0;
        total += c(&self.joint_order);
        total += c(&self.entities);
        total += c(&self.kinds);
        total += c(&self.sleeping);
        total += c(&self.solver_bodies);
        total += c(&self.integration);
        total += c(&self.world_com);
        total += c(&self.local_com);
        total += c(&self.dense_of);
        total += c(&self.proxy_body);
        total += c(&self.proxy_pose);
        total += c(&self.proxy_aabb);
        total += c(&self.proxy_sweep);
        total += c(&self.proxy_collider);
        total += c(&self.body_proxy);
        total += c(&self.plane_proxies);
        total += c(&self.bvh_aabbs);
        total += c(&self.bvh_proxy);
        total += c(&self.pairs);
        total += c(&self.manifold_scratch);
        total += c(&self.contact_constraints);
        total += c(&self.contact_of_constraint);
        total += c(&self.joint_constraints);
        total += c(&self.joint_entities);
        total += c(&self.joint_thresholds);
        total += c(&self.kinematic_targets);
        total += c(&self.was_sleeping);
        total += c(&self.touching_next);
        total += c(&self.began);
        total += c(&self.jointed_pairs);
        total += c(&self.partner_start);
        total += c(&self.partner_fill);
        total += c(&self.partners);
        total += c(&self.contacts_back);
        total += c(&self.apart_back);
        total += c(&self.valid_bodies);
        total += c(&self.joint_impulses_back);
        total += c(&self.joint_entities_tmp);
        total += c(&self.joint_thresholds_tmp);
        total += c(&self.contact_of_constraint_tmp);
        total += self.groups.buffer_bytes();
        total += c(&self.permute_buffers.joints) + c(&self.permute_buffers.contacts);
        total += c(&self.narrowphase_chunks);
        for chunk in &self.narrowphase_chunks {
            total += chunk.buffer_bytes();
        }
        total
    }

    /// Whether body `i` is solved this step: awake dynamic or kinematic.
    #[inline]
    pub(crate) fn solved(&self, i: usize) -> bool {
        match self.kinds[i] {
            BodyKind::Dynamic => !self.sleeping[i],
            BodyKind::Kinematic => true,
            BodyKind::Static => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The apart cache changes the cost, never the motion: a heap of tumbling hulls, run
    /// once as it is and once with the cache emptied before every step (so every pair takes
    /// the full GJK and SAT), stays bit-identical step by step, while the cache answers
    /// hundreds of pair tests.
    #[test]
    fn the_apart_cache_does_not_change_the_motion() {
        use crate::{Collider, ConvexHull, RigidBody, Shape, Velocity, scenes};
        let build = || {
            let mut scene = scenes::Scene::new(Settings::default());
            scenes::spawn_ground(&mut scene.world);
            let mut seed = 0x9e37_79b9_u32;
            let mut unit = move || {
                seed ^= seed << 13;
                seed ^= seed >> 17;
                seed ^= seed << 5;
                seed as f32 / u32::MAX as f32
            };
            for k in 0..12 {
                let points: Vec<Vec3> = (0..24)
                    .map(|_| Vec3::new(unit() - 0.5, unit() - 0.5, unit() - 0.5) * 0.3)
                    .collect();
                let shape = Shape::ConvexHull(std::sync::Arc::new(
                    ConvexHull::from_points_reduced(&points, 64).unwrap(),
                ));
                let mp = shape.mass_properties(500.0).unwrap();
                let body = RigidBody::dynamic().with_mass_properties(mp).unwrap();
                let at = Vec3::new(0.3 * (k % 3) as f32, 0.3 + 0.35 * (k / 3) as f32, 0.0);
                let spin = Vec3::new(unit() - 0.5, unit() - 0.5, unit() - 0.5) * 4.0;
                scene.world.spawn((
                    body,
                    Pose::from_translation(at),
                    Velocity {
                        linear: Vec3::ZERO,
                        angular: spin,
                    },
                    Collider::new(shape).with_friction(0.6),
                ));
            }
            scene
        };
        let (mut cached, mut fresh) = (build(), build());
        let mut skipped = 0;
        for step in 0..240 {
            let stats = cached.context.step(&mut cached.world, 1.0 / 60.0).unwrap();
            skipped += stats.apart_pairs;
            fresh.context.apart.clear();
            let stats = fresh.context.step(&mut fresh.world, 1.0 / 60.0).unwrap();
            assert_eq!(stats.apart_pairs, 0);
            assert_eq!(
                crate::state_hash(&cached.world),
                crate::state_hash(&fresh.world),
                "step {step}"
            );
        }
        assert!(
            skipped >= 200,
            "the cache answered only {skipped} pair tests"
        );
    }

    /// `seek` and `find` answer what a bisection does from any cursor, for present and absent
    /// keys, on lists of 0 to 40 contacts.
    #[test]
    fn seek_matches_a_bisection_from_any_cursor() {
        let entity = |bits: u64| hecs::Entity::from_bits(bits).unwrap();
        for n in 0..40u64 {
            // Keys (a, b, sub): every third slot skipped, so some probes are absent.
            let old: Vec<Contact> = (0..n)
                .map(|k| Contact {
                    entity_a: entity((1 << 32) | (3 * k + 1)),
                    entity_b: entity((1 << 32) | (3 * k + 2)),
                    manifold: ContactManifold::default(),
                    impulses: Default::default(),
                    frame: PairFrame::default(),
                })
                .collect();
            for probe in 0..3 * n + 4 {
                let key = ((1 << 32) | probe, (1 << 32) | (probe + 1), 0);
                let expected = old.partition_point(|c| c.key() < key);
                let exact = old.binary_search_by(|c| c.key().cmp(&key)).ok();
                for start in 0..n as usize + 2 {
                    let mut cursor = start;
                    assert_eq!(seek(&old, key, &mut cursor), expected, "n {n} key {key:?}");
                    assert_eq!(cursor, expected);
                    let mut cursor = start;
                    assert_eq!(find(&old, key, &mut cursor), exact, "n {n} key {key:?}");
                }
            }
        }
    }
}
