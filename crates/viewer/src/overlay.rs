//! The physics layer drawn over the character: the viewer's implementation of the physics
//! crate's [`DebugDraw`] (a line list), and what goes into it — hull wireframes, skeleton,
//! joint frames with their limit cones, contacts, the centre of mass, the support polygon
//! and the capture point — by the toggles in [`Overlays`].
//!
//! Lines that must read through the body (COM, support polygon, capture point, the push
//! tool's arrow) go into the overlay list, drawn on top of everything; the rest are
//! depth-tested.

use glam::{Quat, Vec2, Vec3};
use marionette_controllers::{CharacterState, Supervisor};
use marionette_physics::debug_draw::{Color, DebugDraw, DebugDrawOptions, draw_world};
use marionette_physics::{AxisMotion, Joint, PhysicsContext, Pose, RigidBody, SwingLimit};

use crate::render::LineVertex;

/// Which parts of the physics layer are drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Overlays {
    /// The skinned mesh itself.
    pub mesh: bool,
    /// Collider outlines.
    pub hull_wireframes: bool,
    /// Translucent hulls.
    pub hull_solids: bool,
    /// Bones: lines from each body's centre of mass through its joints (drawn on top).
    pub skeleton: bool,
    /// Joint frames and their angular limits (swing cone, twist arc).
    pub joints: bool,
    /// Contact points and normals.
    pub contacts: bool,
    /// The character's centre of mass and its drop line to the floor.
    pub com: bool,
    /// The support polygon of the feet.
    pub support_polygon: bool,
    /// The capture point (green inside the support polygon, red outside).
    pub capture_point: bool,
}

impl Default for Overlays {
    fn default() -> Self {
        Overlays {
            mesh: true,
            hull_wireframes: false,
            hull_solids: false,
            skeleton: false,
            joints: false,
            contacts: false,
            com: true,
            support_polygon: true,
            capture_point: true,
        }
    }
}

/// Colours of the character overlays.
pub mod colors {
    use marionette_physics::debug_draw::Color;
    /// Skeleton bones.
    pub const SKELETON: Color = [0.95, 0.95, 0.3, 1.0];
    /// Joint limits.
    pub const LIMIT: Color = [0.3, 0.9, 0.9, 0.8];
    /// The centre of mass.
    pub const COM: Color = [1.0, 1.0, 1.0, 1.0];
    /// The support polygon.
    pub const SUPPORT: Color = [0.2, 0.5, 1.0, 1.0];
    /// The capture point inside the support polygon.
    pub const CAPTURE_IN: Color = [0.2, 0.95, 0.3, 1.0];
    /// The capture point outside the support polygon.
    pub const CAPTURE_OUT: Color = [1.0, 0.2, 0.2, 1.0];
    /// The selected body and the push arrow.
    pub const SELECTED: Color = [1.0, 0.55, 0.0, 1.0];
}

/// A list of line vertices, two per segment: the viewer's [`DebugDraw`].
#[derive(Clone, Debug, Default)]
pub struct LineList(pub Vec<LineVertex>);

impl DebugDraw for LineList {
    fn line(&mut self, a: Vec3, b: Vec3, color: Color) {
        // A NaN from a broken world must not reach the GPU as a line across the screen.
        if a.is_finite() && b.is_finite() {
            self.0.push(LineVertex {
                position: a.to_array(),
                color,
            });
            self.0.push(LineVertex {
                position: b.to_array(),
                color,
            });
        }
    }
}

impl LineList {
    /// Removes every line.
    pub fn clear(&mut self) {
        self.0.clear();
    }

    /// The number of segments.
    pub fn segments(&self) -> usize {
        self.0.len() / 2
    }

    /// An arrow from `from` to `to` with a head a fifth of its length.
    pub fn arrow(&mut self, from: Vec3, to: Vec3, color: Color) {
        self.line(from, to, color);
        let d = to - from;
        let len = d.length();
        if len < 1e-6 {
            return;
        }
        let side = d.cross(Vec3::Y).try_normalize().unwrap_or(Vec3::X) * (0.1 * len);
        let back = to - d * 0.2;
        self.line(to, back + side, color);
        self.line(to, back - side, color);
    }
}

/// Draws what `overlays` asks for, for every character: physics layers from the world into
/// `lines` (depth-tested), the character's balance cues into `on_top`.
pub fn draw_overlays(
    world: &hecs::World,
    physics: &PhysicsContext,
    characters: &[hecs::Entity],
    overlays: &Overlays,
    lines: &mut LineList,
    on_top: &mut LineList,
) {
    let physics_options = DebugDrawOptions {
        colliders: overlays.hull_wireframes,
        joints: overlays.joints,
        contacts: overlays.contacts,
        centers_of_mass: false,
        scale: 0.08,
        circle_segments: 16,
    };
    if physics_options.colliders || physics_options.joints || physics_options.contacts {
        draw_world(world, physics, lines, &physics_options);
    }
    for &e in characters {
        let Ok(sup) = world.get::<&Supervisor>(e) else {
            continue;
        };
        let character = sup.character();
        if overlays.joints {
            for &j in &character.joints {
                if let Ok(joint) = world.get::<&Joint>(j) {
                    draw_joint_limits(world, &joint, 0.12, lines);
                }
            }
        }
        if overlays.skeleton {
            for (k, &(parent, child)) in character.joint_parts.iter().enumerate() {
                let Some(anchor) = joint_anchor(world, character.joints[k]) else {
                    continue;
                };
                // On top: the bones are inside the skin.
                for part in [parent, child] {
                    if let Some(com) = body_com(world, character.bodies[part]) {
                        on_top.line(com, anchor, colors::SKELETON);
                    }
                }
                on_top.point(anchor, 0.012, colors::SKELETON);
            }
        }
        draw_state(sup.state(), overlays, on_top);
    }
}

/// The COM, support polygon and capture point of one character.
pub fn draw_state(state: &CharacterState, overlays: &Overlays, out: &mut LineList) {
    let ground = state.support.ground_height;
    let floor = |p: Vec2| Vec3::new(p.x, ground + 0.003, p.y);
    if overlays.com && state.com.is_finite() {
        out.point(state.com, 0.05, colors::COM);
        out.circle(state.com, Vec3::Y, 0.04, 16, colors::COM);
        let below = Vec3::new(state.com.x, ground + 0.003, state.com.z);
        out.line(state.com, below, colors::COM);
        out.circle(below, Vec3::Y, 0.02, 12, colors::COM);
    }
    if overlays.support_polygon {
        let v = &state.support.vertices;
        for i in 0..v.len() {
            out.line(floor(v[i]), floor(v[(i + 1) % v.len()]), colors::SUPPORT);
        }
    }
    if overlays.capture_point && state.capture_point.is_finite() {
        let inside =
            !state.support.is_empty() && state.support.signed_distance(state.capture_point) >= 0.0;
        let color = if inside {
            colors::CAPTURE_IN
        } else {
            colors::CAPTURE_OUT
        };
        let p = floor(state.capture_point);
        out.circle(p, Vec3::Y, 0.03, 12, color);
        out.line(p - Vec3::X * 0.04, p + Vec3::X * 0.04, color);
        out.line(p - Vec3::Z * 0.04, p + Vec3::Z * 0.04, color);
    }
}

fn body_com(world: &hecs::World, body: hecs::Entity) -> Option<Vec3> {
    let b = world.get::<&RigidBody>(body).ok()?;
    let p = world.get::<&Pose>(body).ok()?;
    Some(b.world_com(&p))
}

/// The world position of a joint's frame on its parent body.
fn joint_anchor(world: &hecs::World, joint: hecs::Entity) -> Option<Vec3> {
    let j = world.get::<&Joint>(joint).ok()?;
    let p = world.get::<&Pose>(j.body_a).ok()?;
    Some(p.mul_pose(&j.local_frame_a).position)
}

/// The angular limits of a joint at its parent's frame: where the child's X axis (the twist
/// axis, along the child bone) may point — the swing boundary as a cone of `length` — and
/// the twist range as an arc about it.
pub fn draw_joint_limits(world: &hecs::World, joint: &Joint, length: f32, out: &mut LineList) {
    let Ok(pa) = world.get::<&Pose>(joint.body_a) else {
        return;
    };
    let frame = pa.mul_pose(&joint.local_frame_a);
    let range = |m: AxisMotion| match m {
        AxisMotion::Limited { min, max } => Some((min, max)),
        AxisMotion::Locked => Some((0.0, 0.0)),
        AxisMotion::Free => None,
    };
    let (sy, sz) = (
        range(joint.angular[1].motion),
        range(joint.angular[2].motion),
    );
    if let (Some(y), Some(z)) = (sy, sz) {
        let n = 32;
        // A point of the swing boundary, as a rotation vector (0, y, z) in the frame.
        let boundary = |k: u32| -> Vec2 {
            let t = std::f32::consts::TAU * k as f32 / n as f32;
            let (c, s) = (t.cos(), t.sin());
            match joint.swing_limit {
                SwingLimit::Cone => {
                    let (ry, rz) = (y.0.abs().max(y.1.abs()), z.0.abs().max(z.1.abs()));
                    Vec2::new(ry * c, rz * s)
                }
                // The rectangle's boundary, walked by angle from its centre.
                SwingLimit::Pyramid => {
                    let (cy, cz) = (0.5 * (y.0 + y.1), 0.5 * (z.0 + z.1));
                    let (hy, hz) = (0.5 * (y.1 - y.0), 0.5 * (z.1 - z.0));
                    let scale = 1.0 / (c.abs() / hy.max(1e-6)).max(s.abs() / hz.max(1e-6));
                    Vec2::new(cy + c * scale, cz + s * scale)
                }
            }
        };
        let dir = |r: Vec2| {
            frame.rotation * (Quat::from_scaled_axis(Vec3::new(0.0, r.x, r.y)) * Vec3::X) * length
        };
        for k in 0..n {
            let (a, b) = (dir(boundary(k)), dir(boundary(k + 1)));
            out.line(frame.position + a, frame.position + b, colors::LIMIT);
            if k % 8 == 0 {
                out.line(frame.position, frame.position + a, colors::LIMIT);
            }
        }
    }
    if let Some((lo, hi)) = range(joint.angular[0].motion) {
        let n = 12;
        let r = 0.35 * length;
        let at = |t: f32| {
            frame.position
                + frame.rotation * (Quat::from_rotation_x(t) * Vec3::Y * r)
                + frame.rotation * Vec3::X * (0.5 * length)
        };
        for k in 0..n {
            let t0 = lo + (hi - lo) * k as f32 / n as f32;
            let t1 = lo + (hi - lo) * (k + 1) as f32 / n as f32;
            out.line(at(t0), at(t1), colors::LIMIT);
        }
    }
}

/// Outlines one body's collider, for the selected body.
pub fn draw_body(world: &hecs::World, body: hecs::Entity, color: Color, out: &mut LineList) {
    let (Ok(pose), Ok(c)) = (
        world.get::<&Pose>(body),
        world.get::<&marionette_physics::Collider>(body),
    ) else {
        return;
    };
    marionette_physics::debug_draw::draw_shape(out, &c.shape, &c.world_pose(&pose), 16, color);
}
