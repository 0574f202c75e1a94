//! Building a ragdoll from a skinned model: this module owns the step from a [`SkinnedModel`]
//! to a serializable [`RagdollSettings`] (one convex body per bone, a joint per parent and
//! child body, the pairs that never collide), and the optional mass-ratio conditioning.
//!
//! The rules, in the order [`build_ragdoll`] applies them:
//!
//! 1. **Vertex to bone.** A vertex's influences are summed per bone (a file may name a bone
//!    twice), then the vertex goes to the bone with the largest weight; ties go to the lower
//!    bone index, so the result never depends on the order of the influences. A vertex whose
//!    weights are all zero goes to no bone. Two bones *share* a vertex when both carry more
//!    than [`BuildOptions::shared_weight_threshold`] of its total weight (0.1 by default).
//! 2. **Body frame.** At the bone's head (the bind transform's translation), orthonormal, with
//!    no scale or shear. X points along the bone, towards its *tail*, the first of: the mean of
//!    its children's heads (unless the children spread in opposing directions, so that the
//!    mean lies within a quarter of their mean distance from the head, as the hips of a
//!    pelvis do); the centroid of the bone's own vertices (a hand, a head, a foot: where the
//!    flesh is); the direction from the parent's head to this head; the bind transform's own
//!    Y axis; model +Y. Roll: Z is the first of the bind transform's Z axis, its Y axis, model
//!    +Z and model +Y whose part perpendicular to X is long enough (> 0.3 of unit length),
//!    projected and normalised; Y = Z x X.
//! 3. **Hull.** The bone's vertices in its body frame. Along each principal axis of that
//!    point set (the eigenvectors of its covariance) whose extent is under
//!    [`BuildOptions::min_thickness`], the points are inflated to that thickness: stretched
//!    about their mid-plane, or, when they are flat to rounding, duplicated onto the two
//!    planes at +-half the thickness. This is the answer to the kneecaps that flew off: no
//!    hull is thinner than the minimum. The hull is then
//!    [`ConvexHull::from_points_reduced`] to at most [`BuildOptions::max_hull_vertices`].
//!    Each inflation is recorded in the part's `repairs`.
//! 4. **Bones without a hull** (fewer than [`BuildOptions::min_vertices`] vertices, or a hull
//!    that failed even after inflation) get a *connector* when the chain needs them: when a
//!    body lies below them and either a body lies above them or bodies lie below them in two
//!    or more child branches (an empty root that joins them). A connector is a capsule along
//!    the body-frame X axis from the head to the tail, radius 20% of its length clamped to
//!    [`CONNECTOR_RADIUS_MIN`]..[`CONNECTOR_RADIUS_MAX`], that does not collide. Every other
//!    such bone (an end bone that moves nothing, an armature root outside the body with one
//!    chain below it) is listed in `skipped_bones` with the reason; it gets no body.
//! 5. **Mass.** Exact from the hull: volume, centroid and inertia tensor of the polyhedron,
//!    times the bone's density; a connector takes its capsule's mass properties at the same
//!    density. Then, when [`BuildOptions::mass_ratio`] is set, [`condition_mass_ratios`];
//!    then, when [`BuildOptions::target_mass`] is set, every mass and inertia is scaled by
//!    one factor so that the total is the target (ratios are kept).
//! 6. **Joints.** One per body whose bone has an ancestor with a body: between the nearest
//!    such ancestor's body (the parent) and this one (the child). The joint frame is the
//!    child's body frame (at the child's head, X along the child bone, so twist is about the
//!    child bone), expressed in both bodies' frames; limits are [`JointLimits::default`]
//!    (rotations free, translations locked) until a limits file is applied.
//! 7. **Excluded pairs.** Parent and child bodies of every joint; the bodies of bones that
//!    share vertices (a bone without a body counts as the body it follows, its nearest
//!    ancestor's); and each colliding body with its nearest colliding ancestor body when
//!    only non-colliding connectors lie between them (they meet at the joint otherwise).
//!
//! Names: [`BuildOptions::names`] first, then [`crate::names::canonical_name`], then the
//! bone's own name; a name already taken gets `_<bone index>` appended (recorded in repairs).
//! Per-bone overrides ([`BuildOptions::per_bone`]) are looked up by that name, then by the
//! bone's own name.

use std::collections::{BTreeMap, BTreeSet};

use glam::{Mat3, Quat, Vec3};
use marionette_physics::math::symmetric_eigen;
use marionette_physics::{ConvexHull, MAX_MASS, MIN_MASS, Pose, Shape};
use serde::{Deserialize, Serialize};

use crate::error::RigError;
use crate::model::{MAX_BONES, MAX_VERTICES, SkinnedModel};
use crate::settings::{
    Frame, JointLimits, JointSettings, PartSettings, PartShape, RagdollSettings,
};

/// Smallest radius of a connector capsule (m).
pub const CONNECTOR_RADIUS_MIN: f32 = 0.01;
/// Largest radius of a connector capsule (m).
pub const CONNECTOR_RADIUS_MAX: f32 = 0.03;
/// Connector radius as a fraction of its length.
pub const CONNECTOR_RADIUS_FRACTION: f32 = 0.2;

/// Physical properties of one bone that override the [`BuildOptions`] defaults (what a
/// properties file says about that bone). `None` keeps the default.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BoneProperties {
    /// Density (kg/m^3).
    pub density: Option<f32>,
    /// Friction coefficient.
    pub friction: Option<f32>,
    /// Restitution.
    pub restitution: Option<f32>,
    /// Whether the body collides (connectors default to false, hulls to true).
    pub collides: Option<bool>,
    /// Factor on the body's moments of inertia (not its mass), applied after the inertia
    /// floor: solver conditioning for a light body that carries a heavy one. The soft rows
    /// of a sequential-impulse solver are as stiff as the lighter body's effective mass
    /// allows, so a foot under the whole body sinks, rocks and creeps; 4 on the shipped
    /// humanoid's feet stops the creep of a quiet stance (see its properties file).
    pub inertia_scale: Option<f32>,
}

/// Options of the mass-ratio conditioning step (see [`condition_mass_ratios`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MassRatioOptions {
    /// Largest allowed mass ratio between a joint's two bodies, and largest ratio between a
    /// body's largest and smallest principal moments of inertia (>= 1).
    pub max_ratio: f32,
}

impl Default for MassRatioOptions {
    fn default() -> Self {
        MassRatioOptions { max_ratio: 10.0 }
    }
}

/// How [`build_ragdoll`] turns a model into bodies. The defaults suit a human in metres.
#[derive(Clone, Debug, PartialEq)]
pub struct BuildOptions {
    /// Density of every body (kg/m^3); 1000, about that of the human body.
    pub density: f32,
    /// Friction coefficient of every body; 0.8.
    pub friction: f32,
    /// Restitution of every body; 0.
    pub restitution: f32,
    /// When set, scale every mass (and inertia) so that the total is this (kg), e.g. 70.
    pub target_mass: Option<f32>,
    /// Largest number of vertices of a hull; 64 (32 loses the shipped humanoid's hull fidelity
    /// test and narrows its feet).
    pub max_hull_vertices: usize,
    /// Smallest thickness of a hull along any principal axis (m); 0.01.
    pub min_thickness: f32,
    /// Fewest vertices a bone must move to get a hull of its own; 4.
    pub min_vertices: usize,
    /// Fraction of a vertex's total weight above which a bone counts as sharing it; 0.1.
    pub shared_weight_threshold: f32,
    /// Explicit part names, by the bone's own name (wins over the built-in mappings).
    pub names: BTreeMap<String, String>,
    /// Per-bone overrides, keyed by part name (or by the bone's own name).
    pub per_bone: BTreeMap<String, BoneProperties>,
    /// When set, run [`condition_mass_ratios`] with these options before the mass scaling.
    pub mass_ratio: Option<MassRatioOptions>,
}

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions {
            density: 1000.0,
            friction: 0.8,
            restitution: 0.0,
            target_mass: None,
            max_hull_vertices: 64,
            min_thickness: 0.01,
            min_vertices: 4,
            shared_weight_threshold: 0.1,
            names: BTreeMap::new(),
            per_bone: BTreeMap::new(),
            mass_ratio: None,
        }
    }
}

/// Builds the ragdoll settings of `model`: one body per bone that moves enough vertices, a
/// connector where the chain needs one, a joint per parent and child body (see the module
/// documentation for every rule).
///
/// Errors ([`RigError::InvalidModel`] naming the model's source, or
/// [`RigError::InvalidSettings`] for bad options): an empty mesh, a skeleton with no bones,
/// a parent that does not come before its child, a bone index out of range in the
/// influences, a negative weight, NaN or infinite positions, weights or bind transforms, a
/// singular bind transform, or no bone with a body at all.
///
/// ```
/// use glam::{Mat4, Vec3};
/// use marionette_rig::build::{BuildOptions, build_ragdoll};
/// use marionette_rig::model::MAX_INFLUENCES;
/// use marionette_rig::{Bone, Skeleton, SkinnedMesh, SkinnedModel};
///
/// // One bone moving a 0.4 x 0.1 x 0.1 m box of 8 vertices.
/// let mut mesh = SkinnedMesh::default();
/// for i in 0..8 {
///     let x = if i & 1 != 0 { 0.4 } else { 0.0 };
///     let y = if i & 2 != 0 { 0.05 } else { -0.05 };
///     let z = if i & 4 != 0 { 0.05 } else { -0.05 };
///     mesh.positions.push(Vec3::new(x, y, z));
///     let mut influences = [(0, 0.0); MAX_INFLUENCES];
///     influences[0] = (0, 1.0);
///     mesh.influences.push(influences);
/// }
/// let bone = Bone {
///     name: "bar".into(),
///     parent: None,
///     bind_transform: Mat4::IDENTITY,
///     rest_local: Mat4::IDENTITY,
/// };
/// let model = SkinnedModel {
///     source: "bar".into(),
///     skeleton: Skeleton { bones: vec![bone] },
///     mesh,
///     animations: vec![],
/// };
/// let settings = build_ragdoll(&model, &BuildOptions::default()).unwrap();
/// assert_eq!(settings.parts.len(), 1);
/// // 0.004 m^3 at 1000 kg/m^3.
/// assert!((settings.parts[0].mass - 4.0).abs() < 1e-3);
/// ```
pub fn build_ragdoll(
    model: &SkinnedModel,
    options: &BuildOptions,
) -> Result<RagdollSettings, RigError> {
    validate_options(options)?;
    validate_model(model)?;
    let bones = &model.skeleton.bones;
    let n = bones.len();
    let source = model.source.as_str();

    let assignment = assign_vertices(model, options.shared_weight_threshold);
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (i, b) in bones.iter().enumerate() {
        if let Some(p) = b.parent {
            children[p].push(i);
        }
    }
    let (names, mut name_repairs) = part_names(model, options);
    let size_eps = 1e-5 * model_size(model).max(1e-3);

    let frames: Vec<BodyFrame> = (0..n)
        .map(|b| body_frame(model, b, &children[b], &assignment.vertices[b], size_eps))
        .collect();

    // Hulls of the bones that move enough vertices.
    let mut hulls: Vec<Option<HullBuild>> = Vec::with_capacity(n);
    let mut hull_failures: Vec<Option<String>> = vec![None; n];
    for b in 0..n {
        let verts = &assignment.vertices[b];
        if verts.len() < options.min_vertices {
            hulls.push(None);
            continue;
        }
        let pose = frames[b].frame.to_pose();
        let local: Vec<Vec3> = verts
            .iter()
            .map(|&v| pose.inverse_transform_point(model.mesh.positions[v]))
            .collect();
        match hull_for_points(&local, options) {
            Ok(h) => hulls.push(Some(h)),
            Err(why) => {
                hull_failures[b] = Some(why);
                hulls.push(None);
            }
        }
    }

    // Which bones below each bone (itself included) have a hull: parents come before
    // children, so a reverse sweep sees every child before its parent.
    let mut subtree_has_hull: Vec<bool> = hulls.iter().map(Option::is_some).collect();
    for b in (0..n).rev() {
        if subtree_has_hull[b]
            && let Some(p) = bones[b].parent
        {
            subtree_has_hull[p] = true;
        }
    }

    let mut settings = RagdollSettings {
        source: model.source.clone(),
        skeleton: model.skeleton.clone(),
        ..RagdollSettings::default()
    };
    let mut part_of_bone: Vec<Option<usize>> = vec![None; n];
    for b in 0..n {
        let bone = &bones[b];
        let ancestor_part = bone
            .parent
            .and_then(|p| nearest_part(bones, &part_of_bone, p));
        let props = properties_for(options, &names[b], &bone.name);
        let density = props.density.unwrap_or(options.density);
        let count = assignment.vertices[b].len();
        let mut repairs = std::mem::take(&mut name_repairs[b]);
        let (shape, mass_props, collides) = if let Some(h) = hulls[b].take() {
            repairs.extend(h.repairs);
            let mp = MassProps {
                mass: density * h.hull.volume(),
                local_com: h.hull.centroid(),
                inertia: h.hull.unit_inertia() * density,
            };
            let shape = PartShape::Hull {
                points: h.hull.vertices().to_vec(),
            };
            (shape, mp, props.collides.unwrap_or(true))
        } else {
            let branches = children[b].iter().filter(|&&c| subtree_has_hull[c]).count();
            let why_no_hull = match &hull_failures[b] {
                Some(why) => format!("its {count} vertices make no hull ({why})"),
                None => format!(
                    "it moves {count} vertices (fewer than {})",
                    options.min_vertices
                ),
            };
            let needed = branches >= 1 && (ancestor_part.is_some() || branches >= 2);
            if !needed {
                let reason = if children[b].is_empty() {
                    format!("end bone: {why_no_hull} and has no children")
                } else if branches == 0 {
                    format!("{why_no_hull} and no bone below it has a body")
                } else {
                    format!(
                        "root outside the body: {why_no_hull} and only one chain of bodies \
                         hangs below it, which starts a body of its own"
                    )
                };
                settings.skipped_bones.push((bone.name.clone(), reason));
                continue;
            }
            let length = frames[b].tail_distance;
            let radius = (CONNECTOR_RADIUS_FRACTION * length)
                .clamp(CONNECTOR_RADIUS_MIN, CONNECTOR_RADIUS_MAX);
            let half_height = 0.5 * length;
            let center = Vec3::new(half_height, 0.0, 0.0);
            let mp = capsule_mass_x(half_height, radius, density, center, source, bone)?;
            repairs.push(format!(
                "{why_no_hull} but bodies hang below it: a non-colliding capsule connector \
                 {length:.3} m long, radius {radius:.3} m"
            ));
            let shape = PartShape::Capsule {
                half_height,
                radius,
                center,
            };
            (shape, mp, props.collides.unwrap_or(false))
        };
        part_of_bone[b] = Some(settings.parts.len());
        settings.parts.push(PartSettings {
            bone: b,
            name: names[b].clone(),
            body_frame: frames[b].frame,
            shape,
            mass: mass_props.mass,
            local_com: mass_props.local_com,
            inertia: mass_props.inertia,
            friction: props.friction.unwrap_or(options.friction),
            restitution: props.restitution.unwrap_or(options.restitution),
            collides,
            vertex_count: count,
            repairs,
        });
    }
    if settings.parts.is_empty() {
        return Err(RigError::model(
            source,
            format!(
                "no bone moves {} or more vertices: nothing to build a body from",
                options.min_vertices
            ),
        ));
    }

    // Joints: each part to the part of its nearest ancestor with one.
    let mut excluded: BTreeSet<(usize, usize)> = BTreeSet::new();
    for child in 0..settings.parts.len() {
        let bone = settings.parts[child].bone;
        let Some(parent) = bones[bone]
            .parent
            .and_then(|p| nearest_part(bones, &part_of_bone, p))
        else {
            continue;
        };
        let parent_pose = settings.parts[parent].body_frame.to_pose();
        let child_pose = settings.parts[child].body_frame.to_pose();
        settings.joints.push(JointSettings {
            parent,
            child,
            frame_in_parent: Frame::from_pose(&parent_pose.inverse().mul_pose(&child_pose)),
            frame_in_child: Frame::IDENTITY,
            limits: JointLimits::default(),
        });
        excluded.insert(ordered(parent, child));
        // Through non-colliding connectors, the nearest colliding ancestor touches this body.
        if settings.parts[child].collides && !settings.parts[parent].collides {
            let mut up = Some(parent);
            while let Some(p) = up {
                if settings.parts[p].collides {
                    excluded.insert(ordered(p, child));
                    break;
                }
                up = bones[settings.parts[p].bone]
                    .parent
                    .and_then(|q| nearest_part(bones, &part_of_bone, q));
            }
        }
    }
    for &(a, b) in &assignment.shared {
        let (Some(pa), Some(pb)) = (
            nearest_part(bones, &part_of_bone, a),
            nearest_part(bones, &part_of_bone, b),
        ) else {
            continue;
        };
        if pa != pb {
            excluded.insert(ordered(pa, pb));
        }
    }
    exclude_overlapping(&mut settings, &mut excluded);
    settings.excluded_pairs = excluded.into_iter().collect();
    floor_inertia_by_lever(&mut settings);
    for (b, part) in settings.parts.iter_mut().enumerate() {
        let own = &bones[part.bone].name;
        let _ = b;
        if let Some(scale) = properties_for(options, &part.name, own).inertia_scale
            && scale != 1.0
        {
            part.inertia *= scale;
            part.repairs.push(format!(
                "moments of inertia scaled by {scale} (solver conditioning, from the properties)"
            ));
        }
    }

    if let Some(ratio) = options.mass_ratio {
        condition_mass_ratios(&mut settings, ratio.max_ratio)?;
    }
    if let Some(target) = options.target_mass {
        let scale = target / settings.total_mass();
        for part in &mut settings.parts {
            part.mass *= scale;
            part.inertia *= scale;
        }
    }
    for part in &settings.parts {
        let inertia_ok = [
            part.inertia.x_axis,
            part.inertia.y_axis,
            part.inertia.z_axis,
        ]
        .iter()
        .all(|c| c.is_finite());
        let finite = part.mass.is_finite() && part.local_com.is_finite() && inertia_ok;
        if !(finite && part.mass > 0.0) {
            return Err(RigError::model(
                source,
                format!(
                    "bone '{}': mass properties are not finite and positive (mass {} kg)",
                    bones[part.bone].name, part.mass
                ),
            ));
        }
        // Caught here, with the bone named, rather than when the body is spawned.
        if !(MIN_MASS..=MAX_MASS).contains(&part.mass) {
            return Err(RigError::model(
                source,
                format!(
                    "bone '{}' would weigh {} kg, outside the physics' {MIN_MASS}..={MAX_MASS} kg \
                     (check the density, target mass and the model's units)",
                    bones[part.bone].name, part.mass
                ),
            ));
        }
    }
    Ok(settings)
}

/// Mass-ratio conditioning, an explicit and optional step: tiny hands and feet against a
/// heavy torso are what makes ragdolls jitter.
///
/// 1. For every joint whose two bodies' masses differ by more than `max_ratio`, the lighter
///    body is made heavier, to exactly `heavier / max_ratio`; its inertia is scaled by the
///    same factor (as if it were denser). Repeated until no joint exceeds the ratio (raising
///    one body may make its other neighbours too light; masses only ever go up, and never
///    above the heaviest body, so this ends).
/// 2. For every body whose smallest principal moment of inertia is under its largest over
///    `max_ratio`, the small moments are raised to that, about the same principal axes
///    (a thin rod spinning about its own axis is as stiff a problem as a light hand).
///
/// Every change is recorded in the part's `repairs`. Nothing else is changed; the total
/// mass goes up (apply a target mass afterwards, as [`build_ragdoll`] does).
///
/// Errors: `max_ratio` not finite or below 1 ([`RigError::InvalidSettings`]).
pub fn condition_mass_ratios(
    settings: &mut RagdollSettings,
    max_ratio: f32,
) -> Result<(), RigError> {
    if !(max_ratio.is_finite() && max_ratio >= 1.0) {
        return Err(RigError::settings(
            "mass ratio options",
            format!("max_ratio must be finite and at least 1, got {max_ratio}"),
        ));
    }
    let n = settings.parts.len();
    for joint in &settings.joints {
        if joint.parent >= n || joint.child >= n {
            return Err(RigError::settings(
                settings.source.as_str(),
                format!(
                    "joint between parts {} and {} names a part out of range (of {n})",
                    joint.parent, joint.child
                ),
            ));
        }
    }
    let original: Vec<f32> = settings.parts.iter().map(|p| p.mass).collect();
    let mut limiter: Vec<Option<usize>> = vec![None; n];
    // Each pass fixes every joint once; in a tree a raise travels at most one joint per
    // pass, so n + 1 passes always reach the fixed point.
    for _pass in 0..=n {
        let mut changed = false;
        for joint in &settings.joints {
            let (a, b) = (joint.parent, joint.child);
            let (ma, mb) = (settings.parts[a].mass, settings.parts[b].mass);
            let (heavy, light) = if ma >= mb { (a, b) } else { (b, a) };
            let (mh, ml) = (settings.parts[heavy].mass, settings.parts[light].mass);
            // A little slack so that a mass set to exactly heavy / ratio is not raised again
            // by rounding.
            if mh > ml * max_ratio * (1.0 + 1e-5) {
                let target = mh / max_ratio;
                let scale = target / ml;
                settings.parts[light].mass = target;
                settings.parts[light].inertia *= scale;
                limiter[light] = Some(heavy);
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    for i in 0..n {
        if let Some(by) = limiter[i] {
            let by_name = settings.parts[by].name.clone();
            let part = &mut settings.parts[i];
            part.repairs.push(format!(
                "mass raised from {:.4} kg to {:.4} kg so that its mass ratio to '{by_name}' \
                 is at most {max_ratio}",
                original[i], part.mass
            ));
        }
    }
    for part in &mut settings.parts {
        let (moments, rotation) = symmetric_eigen(part.inertia);
        let floor = moments.max_element() / max_ratio;
        if moments.min_element() < floor * (1.0 - 1e-5) {
            let raised = moments.max(Vec3::splat(floor));
            let r = Mat3::from_quat(rotation);
            part.inertia = r * Mat3::from_diagonal(raised) * r.transpose();
            part.repairs.push(format!(
                "principal moments of inertia raised from {:?} to {:?} kg m^2 (largest to \
                 smallest at most {max_ratio})",
                moments.to_array(),
                raised.to_array()
            ));
        }
    }
    Ok(())
}

/// The result of assigning vertices to bones.
struct Assignment {
    /// Per bone, the indices of the vertices it moves most.
    vertices: Vec<Vec<usize>>,
    /// Pairs of bones `(lower, higher)` that share at least one vertex.
    shared: BTreeSet<(usize, usize)>,
}

fn assign_vertices(model: &SkinnedModel, share_threshold: f32) -> Assignment {
    let n = model.skeleton.bones.len();
    let mut vertices = vec![Vec::new(); n];
    let mut shared = BTreeSet::new();
    for (v, influences) in model.mesh.influences.iter().enumerate() {
        // Sum per bone: a file may list a bone twice.
        let mut per_bone: Vec<(usize, f32)> = Vec::with_capacity(influences.len());
        for &(bone, weight) in influences {
            if weight > 0.0 {
                let bone = bone as usize;
                match per_bone.iter_mut().find(|(b, _)| *b == bone) {
                    Some(entry) => entry.1 += weight,
                    None => per_bone.push((bone, weight)),
                }
            }
        }
        let total: f32 = per_bone.iter().map(|(_, w)| w).sum();
        if !(total > 0.0) {
            continue;
        }
        let mut best: Option<(usize, f32)> = None;
        for &(bone, weight) in &per_bone {
            best = match best {
                Some((b, w)) if w > weight || (w == weight && b < bone) => Some((b, w)),
                _ => Some((bone, weight)),
            };
        }
        if let Some((bone, _)) = best {
            vertices[bone].push(v);
        }
        let sharing: Vec<usize> = per_bone
            .iter()
            .filter(|(_, w)| *w > share_threshold * total)
            .map(|(b, _)| *b)
            .collect();
        for (i, &a) in sharing.iter().enumerate() {
            for &b in &sharing[i + 1..] {
                shared.insert(ordered(a, b));
            }
        }
    }
    Assignment { vertices, shared }
}

fn ordered(a: usize, b: usize) -> (usize, usize) {
    if a < b { (a, b) } else { (b, a) }
}

/// The part that bone `b` follows: its own, or its nearest ancestor's.
fn nearest_part(
    bones: &[crate::model::Bone],
    part_of_bone: &[Option<usize>],
    b: usize,
) -> Option<usize> {
    let mut cur = Some(b);
    // Parents come before children (checked), so this walk ends within bones.len() steps.
    while let Some(i) = cur {
        if let Some(p) = part_of_bone[i] {
            return Some(p);
        }
        cur = bones[i].parent;
    }
    None
}

fn properties_for(options: &BuildOptions, name: &str, own_name: &str) -> BoneProperties {
    options
        .per_bone
        .get(name)
        .or_else(|| options.per_bone.get(own_name))
        .copied()
        .unwrap_or_default()
}

/// Part names per bone, unique, and a repair note per renamed bone.
/// Raises a body's principal moments of inertia to at least `m d^2 / 6`, `d` the distance of
/// its farthest joint anchor from the axis through its centre of mass (half the moment of a
/// uniform rod whose ends are its joints). A sliver hull (a bone that moves a line of
/// vertices) can have a moment thousands of times smaller than its lever arms call for; the
/// joints' effective masses are then dominated by that rotation and the chain cannot converge
/// (it jitters, then explodes). Always applied, and recorded in the repairs when it changes
/// anything.
fn floor_inertia_by_lever(settings: &mut RagdollSettings) {
    let mut anchors: Vec<Vec<Vec3>> = vec![Vec::new(); settings.parts.len()];
    for j in &settings.joints {
        anchors[j.parent].push(j.frame_in_parent.position);
        anchors[j.child].push(j.frame_in_child.position);
    }
    for (part, anchors) in settings.parts.iter_mut().zip(&anchors) {
        if anchors.is_empty() || !(part.mass > 0.0) {
            continue;
        }
        let (moments, rotation) = symmetric_eigen(part.inertia);
        let r = Mat3::from_quat(rotation);
        let mut raised = moments;
        for k in 0..3 {
            let axis = r.col(k);
            let d2 = anchors
                .iter()
                .map(|&a| {
                    let v = a - part.local_com;
                    (v - axis * v.dot(axis)).length_squared()
                })
                .fold(0.0f32, f32::max);
            raised[k] = raised[k].max(part.mass * d2 / 6.0);
        }
        if (raised - moments).max_element() > 0.01 * moments.max_element().max(f32::MIN_POSITIVE) {
            part.inertia = r * Mat3::from_diagonal(raised) * r.transpose();
            part.repairs.push(format!(
                "principal moments of inertia raised from {:?} to {:?} kg m^2 so the joints' lever arms do not dominate",
                moments.to_array(),
                raised.to_array()
            ));
        }
    }
}

/// Penetration at the bind pose above which two colliding parts that are not yet excluded
/// stop colliding with each other (m): bodies that start inside each other would otherwise
/// be pushed apart at the first step and fling the ragdoll.
pub const BIND_OVERLAP_TOLERANCE: f32 = 0.002;

/// Excludes every pair of colliding parts whose shapes overlap by more than
/// [`BIND_OVERLAP_TOLERANCE`] at the bind pose, and records it in both parts' repairs.
fn exclude_overlapping(settings: &mut RagdollSettings, excluded: &mut BTreeSet<(usize, usize)>) {
    use marionette_physics::{Shape, narrowphase};
    let shapes: Vec<Option<(Shape, marionette_physics::Pose)>> = settings
        .parts
        .iter()
        .map(|p| {
            if !p.collides {
                return None;
            }
            let pose = p.body_frame.to_pose();
            match &p.shape {
                PartShape::Hull { points } => marionette_physics::ConvexHull::from_points(points)
                    .ok()
                    .map(|h| (Shape::ConvexHull(std::sync::Arc::new(h)), pose)),
                PartShape::Capsule {
                    half_height,
                    radius,
                    center,
                } => {
                    // Capsules lie along the body X axis; the shape's axis is its local Y.
                    let local = marionette_physics::Pose::new(
                        *center,
                        glam::Quat::from_rotation_arc(glam::Vec3::Y, glam::Vec3::X),
                    );
                    Some((Shape::capsule(*half_height, *radius), pose.mul_pose(&local)))
                }
            }
        })
        .collect();
    let mut manifolds = Vec::new();
    for a in 0..shapes.len() {
        for b in a + 1..shapes.len() {
            let (Some((sa, pa)), Some((sb, pb))) = (&shapes[a], &shapes[b]) else {
                continue;
            };
            if excluded.contains(&(a, b)) {
                continue;
            }
            manifolds.clear();
            narrowphase::collide(sa, pa, sb, pb, 0.0, &mut manifolds);
            let depth = manifolds
                .iter()
                .flat_map(|m| m.points().iter().map(|p| -p.separation))
                .fold(0.0f32, f32::max);
            if depth > BIND_OVERLAP_TOLERANCE {
                excluded.insert((a, b));
                let (na, nb) = (
                    settings.parts[a].name.clone(),
                    settings.parts[b].name.clone(),
                );
                let note = |other: &str| {
                    format!(
                        "overlaps {other} by {:.1} mm at the bind pose: the two do not collide",
                        depth * 1000.0
                    )
                };
                settings.parts[a].repairs.push(note(&nb));
                settings.parts[b].repairs.push(note(&na));
            }
        }
    }
}

fn part_names(model: &SkinnedModel, options: &BuildOptions) -> (Vec<String>, Vec<Vec<String>>) {
    let bones = &model.skeleton.bones;
    let mut taken = BTreeSet::new();
    let mut names = Vec::with_capacity(bones.len());
    let mut notes = vec![Vec::new(); bones.len()];
    // The built-in mappings, resolved over the whole hierarchy (chains whose names alone do
    // not say which bone is which), one unique name per bone.
    let automatic = crate::names::canonical_names(&model.skeleton, None);
    for (i, bone) in bones.iter().enumerate() {
        let wanted = options
            .names
            .get(&bone.name)
            .cloned()
            .unwrap_or_else(|| automatic[i].clone());
        let name = if taken.contains(&wanted) {
            let renamed = format!("{wanted}_{i}");
            notes[i].push(format!(
                "bone '{}' maps to '{wanted}', already used by another bone: named '{renamed}'",
                bone.name
            ));
            renamed
        } else {
            wanted
        };
        taken.insert(name.clone());
        names.push(name);
    }
    (names, notes)
}

fn model_size(model: &SkinnedModel) -> f32 {
    let mut min = Vec3::splat(f32::INFINITY);
    let mut max = Vec3::splat(f32::NEG_INFINITY);
    for &p in &model.mesh.positions {
        min = min.min(p);
        max = max.max(p);
    }
    for b in &model.skeleton.bones {
        min = min.min(b.head());
        max = max.max(b.head());
    }
    (max - min).length()
}

/// A bone's body frame and the distance from its head to its tail along X (m).
struct BodyFrame {
    frame: Frame,
    tail_distance: f32,
}

fn body_frame(
    model: &SkinnedModel,
    b: usize,
    children: &[usize],
    vertices: &[usize],
    eps: f32,
) -> BodyFrame {
    let bones = &model.skeleton.bones;
    let bone = &bones[b];
    let head = bone.head();
    let mut x_axis = None;
    let mut tail_distance = 0.0;
    if !children.is_empty() {
        let heads: Vec<Vec3> = children.iter().map(|&c| bones[c].head()).collect();
        let mean = heads.iter().copied().sum::<Vec3>() / heads.len() as f32;
        let spread = heads.iter().map(|h| (*h - head).length()).sum::<f32>() / heads.len() as f32;
        let d = mean - head;
        if d.length() > eps && d.length() >= 0.25 * spread {
            x_axis = Some(d / d.length());
            tail_distance = d.length();
        }
    }
    if x_axis.is_none() && !vertices.is_empty() {
        let centroid = vertices
            .iter()
            .map(|&v| model.mesh.positions[v])
            .sum::<Vec3>()
            / vertices.len() as f32;
        let d = centroid - head;
        if d.length() > eps {
            x_axis = Some(d / d.length());
        }
    }
    if x_axis.is_none()
        && let Some(p) = bone.parent
    {
        let d = head - bones[p].head();
        if d.length() > eps {
            x_axis = Some(d / d.length());
        }
    }
    let bind_y = bone.bind_transform.y_axis.truncate();
    let x = x_axis.or_else(|| bind_y.try_normalize()).unwrap_or(Vec3::Y);
    let candidates = [
        bone.bind_transform.z_axis.truncate(),
        bind_y,
        Vec3::Z,
        Vec3::Y,
    ];
    let z = candidates
        .iter()
        .filter_map(|c| c.try_normalize())
        .map(|c| c - x * x.dot(c))
        .find(|c| c.length() > 0.3)
        .map(|c| c.normalize())
        // Model Z and Y cannot both be within 0.3 of a unit X: this is never reached.
        .unwrap_or(Vec3::Z);
    let y = z.cross(x);
    let rotation = Quat::from_mat3(&Mat3::from_cols(x, y, z)).normalize();
    BodyFrame {
        frame: Frame {
            position: head,
            rotation,
        },
        tail_distance,
    }
}

/// A hull and the repairs made to get it.
struct HullBuild {
    hull: ConvexHull,
    repairs: Vec<String>,
}

/// The hull of a bone's body-frame points, inflated along thin principal axes.
fn hull_for_points(points: &[Vec3], options: &BuildOptions) -> Result<HullBuild, String> {
    let t = options.min_thickness;
    let centroid = points.iter().copied().sum::<Vec3>() / points.len() as f32;
    let mut cov = Mat3::ZERO;
    for &p in points {
        let d = p - centroid;
        cov += Mat3::from_cols(d * d.x, d * d.y, d * d.z);
    }
    let (_, rotation) = symmetric_eigen(cov * (1.0 / points.len() as f32));
    let axes = Mat3::from_quat(rotation);
    let mut pts = points.to_vec();
    let mut repairs = Vec::new();
    for k in 0..3 {
        let axis = axes.col(k).normalize_or(Vec3::X);
        let (lo, hi) = pts
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
                let s = p.dot(axis);
                (lo.min(s), hi.max(s))
            });
        let extent = hi - lo;
        if extent >= t {
            continue;
        }
        let mid = 0.5 * (lo + hi);
        if extent > 1e-3 * t {
            // Stretch about the mid-plane: keeps the shape, only thicker.
            let stretch = t / extent;
            for p in &mut pts {
                let s = p.dot(axis) - mid;
                *p += axis * (s * (stretch - 1.0));
            }
        } else {
            // Flat to rounding: two copies, on the planes at +-t/2.
            let mut out = Vec::with_capacity(2 * pts.len());
            for &p in &pts {
                let s = p.dot(axis) - mid;
                out.push(p + axis * (0.5 * t - s));
                out.push(p + axis * (-0.5 * t - s));
            }
            pts = out;
        }
        repairs.push(format!(
            "hull {:.4} m thick along body axis ({:.3}, {:.3}, {:.3}): inflated to {t} m",
            extent, axis.x, axis.y, axis.z
        ));
    }
    let hull = ConvexHull::from_points_reduced(&pts, options.max_hull_vertices)
        .map_err(|e| e.to_string())?;
    if !(hull.volume() > 0.0) {
        return Err("zero volume".into());
    }
    Ok(HullBuild { hull, repairs })
}

/// Mass, centre of mass and inertia in a body frame.
struct MassProps {
    mass: f32,
    local_com: Vec3,
    inertia: Mat3,
}

/// Mass properties of a capsule along body X centred at `center`.
fn capsule_mass_x(
    half_height: f32,
    radius: f32,
    density: f32,
    center: Vec3,
    source: &str,
    bone: &crate::model::Bone,
) -> Result<MassProps, RigError> {
    let mp = Shape::capsule(half_height, radius)
        .mass_properties(density)
        .ok_or_else(|| {
            RigError::model(
                source,
                format!("bone '{}': connector capsule has no mass", bone.name),
            )
        })?;
    // The physics capsule lies along Y: turn it onto X.
    let turned = mp.transformed(&Pose::new(
        center,
        Quat::from_rotation_arc(Vec3::Y, Vec3::X),
    ));
    Ok(MassProps {
        mass: turned.mass,
        local_com: turned.local_com,
        inertia: turned.inertia,
    })
}

fn validate_options(o: &BuildOptions) -> Result<(), RigError> {
    let bad = |msg: String| Err(RigError::settings("build options", msg));
    let positive = |x: f32| x.is_finite() && x > 0.0;
    if !positive(o.density) {
        return bad(format!(
            "density must be finite and positive, got {}",
            o.density
        ));
    }
    if !(o.friction.is_finite() && o.friction >= 0.0) {
        return bad(format!(
            "friction must be finite and >= 0, got {}",
            o.friction
        ));
    }
    if !(o.restitution.is_finite() && o.restitution >= 0.0) {
        return bad(format!(
            "restitution must be finite and >= 0, got {}",
            o.restitution
        ));
    }
    if let Some(m) = o.target_mass
        && !(positive(m) && m <= MAX_MASS)
    {
        return bad(format!(
            "target mass must be finite, positive and at most {MAX_MASS} kg, got {m}"
        ));
    }
    if o.max_hull_vertices < 4 {
        return bad(format!(
            "max_hull_vertices must be at least 4, got {}",
            o.max_hull_vertices
        ));
    }
    if !positive(o.min_thickness) {
        return bad(format!(
            "min_thickness must be finite and positive, got {}",
            o.min_thickness
        ));
    }
    if !(o.shared_weight_threshold.is_finite() && o.shared_weight_threshold >= 0.0) {
        return bad(format!(
            "shared_weight_threshold must be finite and >= 0, got {}",
            o.shared_weight_threshold
        ));
    }
    if let Some(r) = o.mass_ratio
        && !(r.max_ratio.is_finite() && r.max_ratio >= 1.0)
    {
        return bad(format!(
            "max_ratio must be finite and at least 1, got {}",
            r.max_ratio
        ));
    }
    for (name, p) in &o.per_bone {
        if let Some(d) = p.density
            && !positive(d)
        {
            return bad(format!(
                "bone '{name}': density must be finite and positive, got {d}"
            ));
        }
        if let Some(f) = p.friction
            && !(f.is_finite() && f >= 0.0)
        {
            return bad(format!(
                "bone '{name}': friction must be finite and >= 0, got {f}"
            ));
        }
        if let Some(r) = p.restitution
            && !(r.is_finite() && r >= 0.0)
        {
            return bad(format!(
                "bone '{name}': restitution must be finite and >= 0, got {r}"
            ));
        }
    }
    Ok(())
}

fn validate_model(model: &SkinnedModel) -> Result<(), RigError> {
    let source = model.source.as_str();
    let bad = |msg: String| Err(RigError::model(source, msg));
    let bones = &model.skeleton.bones;
    let mesh = &model.mesh;
    if bones.is_empty() {
        return bad("the skeleton has no bones".into());
    }
    RigError::check_size(source, "bones", bones.len(), MAX_BONES)?;
    RigError::check_size(source, "vertices", mesh.positions.len(), MAX_VERTICES)?;
    if mesh.positions.is_empty() {
        return bad("the skinned mesh has no vertices".into());
    }
    if mesh.influences.len() != mesh.positions.len() {
        return bad(format!(
            "the mesh has {} vertices but {} sets of bone influences",
            mesh.positions.len(),
            mesh.influences.len()
        ));
    }
    for (i, b) in bones.iter().enumerate() {
        if let Some(p) = b.parent
            && p >= i
        {
            return bad(format!(
                "bone {i} '{}': parent {p} does not come before it (a cycle, or bones out of \
                 order)",
                b.name
            ));
        }
        let cols = b.bind_transform.to_cols_array();
        if !cols.iter().all(|c| c.is_finite()) {
            return bad(format!(
                "bone {i} '{}': bind transform is not finite",
                b.name
            ));
        }
        let det = b.bind_transform.determinant();
        if !(det.abs() > 1e-12) {
            return bad(format!(
                "bone {i} '{}': bind transform is singular (determinant {det})",
                b.name
            ));
        }
    }
    for (v, p) in mesh.positions.iter().enumerate() {
        if !p.is_finite() {
            return bad(format!("vertex {v}: position {p:?} is not finite"));
        }
    }
    for (v, influences) in mesh.influences.iter().enumerate() {
        for (k, &(bone, weight)) in influences.iter().enumerate() {
            if !weight.is_finite() || weight < 0.0 {
                return bad(format!(
                    "vertex {v}: influence {k} has weight {weight} (must be finite and >= 0)"
                ));
            }
            if weight > 0.0 && bone as usize >= bones.len() {
                return bad(format!(
                    "vertex {v}: influence {k} names bone {bone}, but the skeleton has {} bones",
                    bones.len()
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Bone, MAX_INFLUENCES, Skeleton, SkinnedMesh};
    use glam::Mat4;

    fn bone(name: &str, parent: Option<usize>, head: Vec3) -> Bone {
        Bone {
            name: name.into(),
            parent,
            bind_transform: Mat4::from_translation(head),
            rest_local: Mat4::IDENTITY,
        }
    }

    fn influences(pairs: &[(u32, f32)]) -> [(u32, f32); MAX_INFLUENCES] {
        let mut out = [(0, 0.0); MAX_INFLUENCES];
        out[..pairs.len()].copy_from_slice(pairs);
        out
    }

    /// A box cloud `[min, max]`: a 3 x 3 x 3 grid, every vertex moved by `bone`.
    fn box_cloud(mesh: &mut SkinnedMesh, min: Vec3, max: Vec3, bone: u32) {
        for i in 0..3 {
            for j in 0..3 {
                for k in 0..3 {
                    let f = Vec3::new(i as f32, j as f32, k as f32) / 2.0;
                    mesh.positions.push(min + (max - min) * f);
                    mesh.influences.push(influences(&[(bone, 1.0)]));
                }
            }
        }
    }

    fn model(bones: Vec<Bone>, mesh: SkinnedMesh) -> SkinnedModel {
        SkinnedModel {
            source: "test".into(),
            skeleton: Skeleton { bones },
            mesh,
            animations: vec![],
        }
    }

    #[test]
    fn ties_go_to_the_lower_bone_and_duplicates_are_summed() {
        let mesh = SkinnedMesh {
            positions: vec![Vec3::ZERO; 3],
            influences: vec![
                influences(&[(1, 0.5), (0, 0.5)]),
                influences(&[(0, 0.4), (1, 0.3), (1, 0.3)]),
                influences(&[(2, 0.95), (0, 0.05)]),
            ],
            ..SkinnedMesh::default()
        };
        let m = model(
            vec![
                bone("a", None, Vec3::ZERO),
                bone("b", Some(0), Vec3::X),
                bone("c", Some(1), Vec3::X * 2.0),
            ],
            mesh,
        );
        let a = assign_vertices(&m, 0.1);
        assert_eq!(a.vertices[0], vec![0]);
        assert_eq!(a.vertices[1], vec![1]);
        assert_eq!(a.vertices[2], vec![2]);
        // 0.05 of the weight is under the threshold: bones 0 and 2 share nothing.
        assert_eq!(a.shared.iter().copied().collect::<Vec<_>>(), vec![(0, 1)]);
    }

    #[test]
    fn body_frame_points_along_the_bone_and_keeps_the_roll() {
        let mut mesh = SkinnedMesh::default();
        box_cloud(
            &mut mesh,
            Vec3::new(0.0, -0.1, -0.1),
            Vec3::new(1.0, 0.1, 0.1),
            0,
        );
        // A bind transform with scale 2 and a rotation about Y of 0.3 rad: the frame keeps
        // the direction of its Z axis (projected) and drops the scale.
        let rot = Quat::from_rotation_y(0.3);
        let mut root = bone("a", None, Vec3::ZERO);
        root.bind_transform =
            Mat4::from_scale_rotation_translation(Vec3::splat(2.0), rot, Vec3::ZERO);
        let child = bone("b", Some(0), Vec3::new(0.0, 1.0, 0.0));
        let m = model(vec![root, child], mesh);
        let f = body_frame(&m, 0, &[1], &[], 1e-6);
        let r = Mat3::from_quat(f.frame.rotation);
        assert!((r.x_axis - Vec3::Y).length() < 1e-5, "{r:?}");
        let z = rot * Vec3::Z;
        let expect_z = (z - Vec3::Y * z.dot(Vec3::Y)).normalize();
        assert!((r.z_axis - expect_z).length() < 1e-5);
        assert!((r.determinant() - 1.0).abs() < 1e-5);
        assert!((f.tail_distance - 1.0).abs() < 1e-6);
    }

    #[test]
    fn tiny_hull_is_inflated_on_every_axis() {
        let options = BuildOptions::default();
        let points = vec![Vec3::ZERO; 5];
        let h = hull_for_points(&points, &options).unwrap();
        let e = h.hull.local_aabb().half_extents() * 2.0;
        for k in 0..3 {
            assert!((e[k] - options.min_thickness).abs() < 1e-5, "{e:?}");
        }
        assert_eq!(h.repairs.len(), 3);
    }

    #[test]
    fn mass_ratio_conditioning_raises_the_light_part() {
        let mut mesh = SkinnedMesh::default();
        // A 1 m x 0.2 x 0.2 box (40 kg) and a 0.1 x 0.1 x 0.1 box (1 kg) below it.
        box_cloud(
            &mut mesh,
            Vec3::new(0.0, -0.1, -0.1),
            Vec3::new(1.0, 0.1, 0.1),
            0,
        );
        box_cloud(
            &mut mesh,
            Vec3::new(1.0, -0.05, -0.05),
            Vec3::new(1.1, 0.05, 0.05),
            1,
        );
        let m = model(
            vec![bone("a", None, Vec3::ZERO), bone("b", Some(0), Vec3::X)],
            mesh,
        );
        let mut s = build_ragdoll(&m, &BuildOptions::default()).unwrap();
        assert!((s.parts[0].mass - 40.0).abs() < 1e-3 && (s.parts[1].mass - 1.0).abs() < 1e-4);
        let inertia_before = s.parts[1].inertia;
        condition_mass_ratios(&mut s, 10.0).unwrap();
        assert!((s.parts[1].mass - 4.0).abs() < 1e-4, "{}", s.parts[1].mass);
        assert!((s.parts[0].mass - 40.0).abs() < 1e-3);
        // The cube's inertia is isotropic: scaled by 4 and not raised further.
        assert!((s.parts[1].inertia.x_axis.x - 4.0 * inertia_before.x_axis.x).abs() < 1e-6);
        assert!(s.parts[1].repairs.iter().any(|r| r.contains("mass raised")));
        // The 1 x 0.2 x 0.2 bar has moments m/12 (0.08, 1.04, 1.04): ratio 13 > 10.
        let (moments, _) = symmetric_eigen(s.parts[0].inertia);
        assert!((moments.min_element() - moments.max_element() / 10.0).abs() < 1e-4);
        // Idempotent.
        let again = s.clone();
        condition_mass_ratios(&mut s, 10.0).unwrap();
        assert_eq!(s.parts[0].mass, again.parts[0].mass);
        assert_eq!(s.parts[1].repairs.len(), again.parts[1].repairs.len());
        assert!(condition_mass_ratios(&mut s, 0.5).is_err());
        assert!(condition_mass_ratios(&mut s, f32::NAN).is_err());
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        let mut mesh = SkinnedMesh::default();
        box_cloud(&mut mesh, Vec3::ZERO, Vec3::ONE, 0);
        let good = model(vec![bone("a", None, Vec3::ZERO)], mesh);
        assert!(build_ragdoll(&good, &BuildOptions::default()).is_ok());

        let mut m = good.clone();
        m.skeleton.bones.clear();
        assert!(matches!(
            build_ragdoll(&m, &BuildOptions::default()),
            Err(RigError::InvalidModel { .. })
        ));
        let mut m = good.clone();
        m.mesh = SkinnedMesh::default();
        assert!(build_ragdoll(&m, &BuildOptions::default()).is_err());
        let mut m = good.clone();
        m.mesh.influences[3][0] = (7, 1.0);
        let e = build_ragdoll(&m, &BuildOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("vertex 3") && e.contains("bone 7"), "{e}");
        let mut m = good.clone();
        m.mesh.positions[2].y = f32::NAN;
        assert!(build_ragdoll(&m, &BuildOptions::default()).is_err());
        let mut m = good.clone();
        m.mesh.influences[2][0].1 = f32::NAN;
        assert!(build_ragdoll(&m, &BuildOptions::default()).is_err());
        let mut m = good.clone();
        m.skeleton.bones[0].bind_transform.x_axis.x = f32::NAN;
        assert!(build_ragdoll(&m, &BuildOptions::default()).is_err());
        let mut m = good.clone();
        m.skeleton.bones[0].parent = Some(0);
        assert!(build_ragdoll(&m, &BuildOptions::default()).is_err());
        let mut m = good.clone();
        m.mesh.influences.pop();
        assert!(build_ragdoll(&m, &BuildOptions::default()).is_err());
        // All weights zero: no bone has a body.
        let mut m = good.clone();
        for inf in &mut m.mesh.influences {
            *inf = [(0, 0.0); MAX_INFLUENCES];
        }
        assert!(build_ragdoll(&m, &BuildOptions::default()).is_err());
        // Bad options.
        for o in [
            BuildOptions {
                density: 0.0,
                ..BuildOptions::default()
            },
            BuildOptions {
                target_mass: Some(f32::NAN),
                ..BuildOptions::default()
            },
            BuildOptions {
                max_hull_vertices: 3,
                ..BuildOptions::default()
            },
            BuildOptions {
                min_thickness: -1.0,
                ..BuildOptions::default()
            },
            BuildOptions {
                target_mass: Some(1.0e30),
                ..BuildOptions::default()
            },
        ] {
            assert!(matches!(
                build_ragdoll(&good, &o),
                Err(RigError::InvalidSettings { .. })
            ));
        }
        // A density that makes a part heavier (or lighter) than the physics takes: refused
        // with the bone named, not at spawn.
        for density in [1.0e30, 1.0e-12] {
            let o = BuildOptions {
                density,
                ..BuildOptions::default()
            };
            match build_ragdoll(&good, &o) {
                Err(RigError::InvalidModel { message, .. }) => {
                    assert!(message.contains("would weigh"), "{message}")
                }
                other => panic!("density {density}: {other:?}"),
            }
        }
    }

    #[test]
    fn names_map_override_and_duplicates() {
        let mut mesh = SkinnedMesh::default();
        box_cloud(
            &mut mesh,
            Vec3::new(0.0, -0.1, -0.1),
            Vec3::new(1.0, 0.1, 0.1),
            0,
        );
        box_cloud(
            &mut mesh,
            Vec3::new(1.0, -0.1, -0.1),
            Vec3::new(2.0, 0.1, 0.1),
            1,
        );
        let m = model(
            vec![
                bone("Hips", None, Vec3::ZERO),
                bone("Spine1", Some(0), Vec3::X),
            ],
            mesh,
        );
        let mut options = BuildOptions::default();
        options.names.insert("Hips".into(), "pelvis".into());
        options.names.insert("Spine1".into(), "pelvis".into());
        options.per_bone.insert(
            "pelvis".into(),
            BoneProperties {
                density: Some(500.0),
                friction: Some(0.3),
                ..Default::default()
            },
        );
        options.per_bone.insert(
            "Spine1".into(),
            BoneProperties {
                restitution: Some(0.2),
                ..Default::default()
            },
        );
        let s = build_ragdoll(&m, &options).unwrap();
        assert_eq!(s.parts[0].name, "pelvis");
        assert_eq!(s.parts[1].name, "pelvis_1");
        assert!(
            s.parts[1]
                .repairs
                .iter()
                .any(|r| r.contains("already used"))
        );
        // 0.04 m^3 at 500 and at 1000 kg/m^3.
        assert!((s.parts[0].mass - 20.0).abs() < 1e-3);
        assert_eq!(s.parts[0].friction, 0.3);
        assert!((s.parts[1].mass - 40.0).abs() < 1e-3);
        assert_eq!(s.parts[1].friction, 0.8);
        assert_eq!(s.parts[1].restitution, 0.2);
    }
}
