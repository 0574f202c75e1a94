//! What controllers read about their character each frame: this module owns the centre of
//! mass (position, velocity and acceleration from the bodies' momenta), the support polygon
//! (the convex hull of the foot contacts that carry load, projected on the ground), the
//! centre-of-mass projection's distances to the polygon's centre and edge, the capture point,
//! and the joint state vector (angles and rates of every joint).
//!
//! Velocity is the momentum-weighted mean of the bodies' velocities (exact, not a finite
//! difference of positions); acceleration is the change of that velocity over the last step,
//! i.e. the total external force over the mass (gravity, contacts, pushes), and a low-passed
//! copy of it for the controllers' preconditions.

use glam::{Quat, Vec2, Vec3};
use marionette_physics::{Collider, Joint, PhysicsContext, Pose, RigidBody, Shape, Velocity};
use marionette_rig::animation::joint_angles;

use crate::character::Character;
use crate::error::ControllerError;

/// Time constant of the low-passed acceleration (s): long enough to average contact chatter
/// over a few steps, short against the ~0.3 s of a balance response.
pub const ACCELERATION_FILTER_S: f32 = 0.05;

/// A foot contact point supports the character when it carried load in the last step or is
/// closer than this to the ground (m): the contact slop (2 mm) plus a millimetre, so a foot
/// resting flat counts all its corners, not only those that happened to carry impulse.
pub const SUPPORT_CONTACT_DISTANCE: f32 = 0.003;

/// The angles and rates of one joint.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointState {
    /// Twist (about frame X), swing Y, swing Z of frame B in frame A (rad), the solver's
    /// decomposition.
    pub angles: Vec3,
    /// Relative angular velocity of B with respect to A, in frame A (rad/s).
    pub rates: Vec3,
    /// Relative rotation of frame B in frame A.
    pub relative: Quat,
    /// Distance between the two joint frames' origins (m): the joint's position error.
    pub separation: f32,
}

/// The support polygon on the ground, in world XZ (x, z).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SupportPolygon {
    /// Convex hull of the loaded foot contacts, counter-clockwise seen from above.
    pub vertices: Vec<Vec2>,
    /// Mean height of the contacts (m).
    pub ground_height: f32,
}

impl SupportPolygon {
    /// True when no foot touches the ground.
    pub fn is_empty(&self) -> bool {
        self.vertices.is_empty()
    }

    /// Area centroid (the mean of the vertices for fewer than 3).
    pub fn centre(&self) -> Option<Vec2> {
        let v = &self.vertices;
        match v.len() {
            0 => None,
            1 | 2 => Some(v.iter().copied().sum::<Vec2>() / v.len() as f32),
            _ => {
                let (mut area, mut c) = (0.0, Vec2::ZERO);
                for i in 0..v.len() {
                    let (p, q) = (v[i], v[(i + 1) % v.len()]);
                    let cross = p.perp_dot(q);
                    area += cross;
                    c += (p + q) * cross;
                }
                if area.abs() < 1e-12 {
                    Some(v.iter().copied().sum::<Vec2>() / v.len() as f32)
                } else {
                    Some(c / (3.0 * area))
                }
            }
        }
    }

    /// Signed distance from `p` to the polygon's boundary: positive inside (to the nearest
    /// edge), negative outside (to the polygon). `-inf` for an empty polygon.
    pub fn signed_distance(&self, p: Vec2) -> f32 {
        let v = &self.vertices;
        match v.len() {
            0 => f32::NEG_INFINITY,
            1 => -(p - v[0]).length(),
            2 => -segment_distance(p, v[0], v[1]),
            _ => {
                let mut inside = true;
                let mut nearest = f32::INFINITY;
                for i in 0..v.len() {
                    let (a, b) = (v[i], v[(i + 1) % v.len()]);
                    if (b - a).perp_dot(p - a) < 0.0 {
                        inside = false;
                    }
                    nearest = nearest.min(segment_distance(p, a, b));
                }
                if inside { nearest } else { -nearest }
            }
        }
    }

    /// Distance from `p` (inside) along the unit direction `dir` to the boundary; 0 when `p`
    /// is outside or the polygon has fewer than 3 vertices.
    pub fn distance_along(&self, p: Vec2, dir: Vec2) -> f32 {
        let v = &self.vertices;
        if v.len() < 3 || self.signed_distance(p) < 0.0 {
            return 0.0;
        }
        let mut best = f32::INFINITY;
        for i in 0..v.len() {
            let (a, b) = (v[i], v[(i + 1) % v.len()]);
            let e = b - a;
            let denom = dir.perp_dot(e);
            if denom.abs() < 1e-12 {
                continue;
            }
            // p + t dir = a + s e
            let t = (a - p).perp_dot(e) / denom;
            let s = (a - p).perp_dot(dir) / denom;
            if t >= 0.0 && (-1e-6..=1.0 + 1e-6).contains(&s) {
                best = best.min(t);
            }
        }
        if best.is_finite() { best } else { 0.0 }
    }

    /// The point at least `margin` inside the polygon nearest to `p`: `p` itself when it is
    /// that far inside; otherwise its projection on the boundary, moved towards the centre
    /// until it is `margin` inside. Unlike a radial clamp, this keeps the component of `p`
    /// along the edge it crosses (a COP pushed back and sideways stays as far back as it may).
    pub fn clamp_inside(&self, p: Vec2, margin: f32) -> Vec2 {
        let v = &self.vertices;
        if v.len() < 3 || self.signed_distance(p) >= margin {
            return self.clamp_radial(p, margin);
        }
        // Nearest boundary point.
        let mut best = (f32::INFINITY, p);
        for i in 0..v.len() {
            let (a, b) = (v[i], v[(i + 1) % v.len()]);
            let e = b - a;
            let t = if e.length_squared() > 0.0 {
                ((p - a).dot(e) / e.length_squared()).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let q = a + e * t;
            let d = (p - q).length_squared();
            if d < best.0 {
                best = (d, q);
            }
        }
        self.clamp_radial(best.1, margin)
    }

    /// The point at least `margin` inside on the segment from the centre to `p` (`p` itself
    /// when it is that far inside).
    fn clamp_radial(&self, p: Vec2, margin: f32) -> Vec2 {
        let Some(c) = self.centre() else {
            return p;
        };
        if self.vertices.len() < 3 {
            return c;
        }
        if self.signed_distance(p) >= margin {
            return p;
        }
        // Bisect on the segment from the centre to p for the point at `margin` from the edge.
        if self.signed_distance(c) <= margin {
            return c;
        }
        let (mut lo, mut hi) = (0.0f32, 1.0f32);
        for _ in 0..24 {
            let mid = 0.5 * (lo + hi);
            if self.signed_distance(c + (p - c) * mid) >= margin {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        c + (p - c) * lo
    }
}

/// The vertices of a polytope collider (hull or box) in its body's frame; empty for round
/// shapes, whose manifold points already are their contact patch.
pub(crate) fn collider_vertices(collider: &Collider) -> Vec<Vec3> {
    let local: Vec<Vec3> = match &collider.shape {
        Shape::ConvexHull(hull) => hull.vertices().to_vec(),
        Shape::Cuboid { half_extents } => (0..8)
            .map(|i| {
                let sign = Vec3::new(
                    if i & 1 == 0 { -1.0 } else { 1.0 },
                    if i & 2 == 0 { -1.0 } else { 1.0 },
                    if i & 4 == 0 { -1.0 } else { 1.0 },
                );
                *half_extents * sign
            })
            .collect(),
        _ => Vec::new(),
    };
    local
        .into_iter()
        .map(|v| collider.local_pose.transform_point(v))
        .collect()
}

/// World vertices of a body's polytope collider.
fn foot_vertices(world: &hecs::World, body: hecs::Entity) -> Vec<Vec3> {
    let (Ok(collider), Ok(pose)) = (world.get::<&Collider>(body), world.get::<&Pose>(body)) else {
        return Vec::new();
    };
    collider_vertices(&collider)
        .into_iter()
        .map(|v| pose.transform_point(v))
        .collect()
}

fn segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let e = b - a;
    let t = if e.length_squared() > 0.0 {
        ((p - a).dot(e) / e.length_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + e * t)).length()
}

/// Convex hull of 2-D points (Andrew's monotone chain), counter-clockwise, no collinear
/// vertices; deterministic for the same input order.
pub fn convex_hull_2d(points: &[Vec2]) -> Vec<Vec2> {
    let mut p: Vec<Vec2> = points.iter().copied().filter(|q| q.is_finite()).collect();
    // Unstable is enough: points that compare equal have the same bits (total order), so
    // their order cannot show in the output.
    p.sort_unstable_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup_by(|a, b| (*a - *b).length_squared() < 1e-12);
    if p.len() < 3 {
        return p;
    }
    let mut hull: Vec<Vec2> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vec2>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2 {
                let (a, b) = (hull[hull.len() - 2], hull[hull.len() - 1]);
                if (b - a).perp_dot(q - a) <= 1e-12 {
                    hull.pop();
                } else {
                    break;
                }
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// Everything a controller reads about its character, updated once per frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CharacterState {
    /// Simulated time of the character (s): world time times its time scale.
    pub time: f32,
    /// Total mass (kg).
    pub mass: f32,
    /// World centre of mass (m).
    pub com: Vec3,
    /// Velocity of the centre of mass (m/s): total momentum over mass.
    pub com_velocity: Vec3,
    /// Mean acceleration of the centre of mass over the last step (m/s^2).
    pub com_acceleration: Vec3,
    /// `com_acceleration` low-passed with [`ACCELERATION_FILTER_S`].
    pub com_acceleration_filtered: Vec3,
    /// Mean contact force from the scenery on the character over the last step (N): the
    /// impulses it transmitted in all substeps over the step.
    pub ground_reaction_force: Vec3,
    /// The support polygon (foot contacts carrying load).
    pub support: SupportPolygon,
    /// Centre of pressure of the last step (world XZ): the foot contact points weighted by
    /// the normal impulses they transmitted; `None` when the feet carried nothing.
    pub centre_of_pressure: Option<Vec2>,
    /// Parts other than the feet touching something outside the character.
    pub non_foot_contacts: Vec<usize>,
    /// Whether each foot has a loaded contact.
    pub feet_on_ground: Vec<bool>,
    /// Each foot's own support polygon (in the order of [`Character::feet`]).
    pub foot_supports: Vec<SupportPolygon>,
    /// Distance of the COM's ground projection from the polygon's centre (m); infinite when
    /// nothing supports the character.
    pub com_to_support_centre: f32,
    /// Signed distance of the COM's ground projection from the polygon's edge (m), positive
    /// inside.
    pub com_to_support_edge: f32,
    /// Height of the COM above the ground (m).
    pub com_height: f32,
    /// `sqrt(g / h)` of the linear inverted pendulum (1/s).
    pub omega: f32,
    /// Capture point on the ground, world XZ: COM + velocity / omega.
    pub capture_point: Vec2,
    /// Signed distance of the capture point from the polygon's edge (m), positive inside.
    pub capture_point_to_support_edge: f32,
    /// Angle between the pelvis's bind-pose up and the world up (rad).
    pub trunk_tilt: f32,
    /// One entry per joint.
    pub joints: Vec<JointState>,
    /// Largest joint position error (m).
    pub max_joint_separation: f32,
    /// Each body's pose, in part order.
    pub body_poses: Vec<Pose>,
    /// Each body's velocity, in part order.
    pub body_velocities: Vec<Velocity>,
    /// Each body's world centre of mass, in part order.
    pub body_coms: Vec<Vec3>,
    /// Whether `com_acceleration` has a previous velocity to differ from.
    pub has_history: bool,
    /// The character's time scale (`None`: 1). Velocities, accelerations and the ground
    /// reaction force are reported in the character's time.
    time_scale: Option<f32>,
    /// Pelvis up axis at the bind pose in the pelvis's body frame.
    pelvis_up_local: Option<Vec3>,
}

impl CharacterState {
    /// The pelvis's up axis in the world: its bind-pose up (world +Y when the character
    /// first stood) turned with it; `None` before the first update. `trunk_tilt` is its
    /// angle from +Y.
    pub fn pelvis_up(&self, pelvis: usize) -> Option<Vec3> {
        let up_local = self.pelvis_up_local?;
        Some(self.body_poses.get(pelvis)?.transform_vector(up_local))
    }

    /// Total mass (kg) and world centre of mass of the parts `parts` (their body COMs this
    /// frame); the COM is the origin for a massless set.
    pub fn mass_and_com(&self, character: &Character, parts: &[usize]) -> (f32, Vec3) {
        let m: f32 = parts.iter().map(|&k| character.part_masses[k]).sum();
        let weighted: Vec3 = parts
            .iter()
            .map(|&k| self.body_coms[k] * character.part_masses[k])
            .sum();
        (m, weighted / m.max(1e-6))
    }

    /// The joint state vector: every joint's three angles, then every joint's three rates.
    pub fn state_vector(&self) -> Vec<f32> {
        let mut v = Vec::with_capacity(self.joints.len() * 6);
        v.extend(self.joints.iter().flat_map(|j| j.angles.to_array()));
        v.extend(self.joints.iter().flat_map(|j| j.rates.to_array()));
        v
    }

    /// How fast the character's time runs against the world's (1 unless set).
    pub fn time_scale(&self) -> f32 {
        self.time_scale.unwrap_or(1.0)
    }

    /// Sets the character's time scale (the supervisor does, see
    /// [`Supervisor::set_time_scale`](crate::Supervisor::set_time_scale)).
    pub fn set_time_scale(&mut self, s: f32) {
        self.time_scale = Some(s);
    }

    /// Recomputes the state from the world and the physics context's last contacts. `dt` is
    /// the time since the last update (the last step) in the character's time, used for the
    /// acceleration.
    pub fn update(
        &mut self,
        character: &Character,
        world: &hecs::World,
        physics: &PhysicsContext,
        gravity: Vec3,
        dt: f32,
    ) -> Result<(), ControllerError> {
        let n = character.bodies.len();
        // World velocities to the character's time.
        let inv_s = 1.0 / self.time_scale();
        self.body_poses.clear();
        self.body_velocities.clear();
        self.body_coms.clear();
        let (mut mass, mut moment, mut momentum) = (0.0f32, Vec3::ZERO, Vec3::ZERO);
        for (i, &e) in character.bodies.iter().enumerate() {
            let missing = || ControllerError::MissingEntity(character.part_names[i].clone());
            let mut query = world.query_one::<(&RigidBody, &Pose, &Velocity)>(e);
            let (body, &pose, &world_vel) = query.get().map_err(|_| missing())?;
            let vel = Velocity {
                linear: world_vel.linear * inv_s,
                angular: world_vel.angular * inv_s,
            };
            let com = body.world_com(&pose);
            let m = body.mass();
            mass += m;
            moment += com * m;
            momentum += vel.linear * m;
            self.body_poses.push(pose);
            self.body_velocities.push(vel);
            self.body_coms.push(com);
        }
        let previous_velocity = self.com_velocity;
        self.mass = mass;
        self.com = if mass > 0.0 {
            moment / mass
        } else {
            Vec3::ZERO
        };
        self.com_velocity = if mass > 0.0 {
            momentum / mass
        } else {
            Vec3::ZERO
        };
        if self.has_history && dt > 0.0 {
            self.com_acceleration = (self.com_velocity - previous_velocity) / dt;
            let alpha = dt / (ACCELERATION_FILTER_S + dt);
            self.com_acceleration_filtered +=
                (self.com_acceleration - self.com_acceleration_filtered) * alpha;
        } else {
            self.com_acceleration = Vec3::ZERO;
            self.com_acceleration_filtered = Vec3::ZERO;
        }
        self.has_history = true;
        self.time += dt.max(0.0);

        self.update_contacts(character, world, physics, dt);
        self.update_support_measures(gravity);
        self.update_joints(character, world)?;

        let pelvis = character.part("pelvis").unwrap_or(0);
        if n > 0 {
            let up_local = *self
                .pelvis_up_local
                .get_or_insert_with(|| self.body_poses[pelvis].inverse_transform_vector(Vec3::Y));
            let up = self.body_poses[pelvis].transform_vector(up_local);
            self.trunk_tilt = up.angle_between(Vec3::Y);
        }
        Ok(())
    }

    fn update_contacts(
        &mut self,
        character: &Character,
        world: &hecs::World,
        physics: &PhysicsContext,
        dt: f32,
    ) {
        let mut points = Vec::new();
        let mut foot_points = vec![Vec::new(); character.feet.len()];
        // Per foot: sum of ground normals (up) and ground surface points of its contacts.
        let mut foot_ground = vec![(Vec3::ZERO, Vec3::ZERO, 0u32); character.feet.len()];
        let mut heights = 0.0;
        let mut impulse = Vec3::ZERO;
        let (mut cop_sum, mut cop_weight) = (Vec2::ZERO, 0.0f32);
        self.feet_on_ground = vec![false; character.feet.len()];
        self.non_foot_contacts.clear();
        // The character's contacts, merged from its bodies' lists in the contact list's own
        // order (so the sums below add in the same order as a scan of every contact would).
        let mut ids: Vec<u32> = character
            .bodies
            .iter()
            .flat_map(|&e| physics.contact_indices_of(e))
            .collect();
        ids.sort_unstable();
        ids.dedup();
        let all = physics.contacts();
        for contact in ids.iter().map(|&i| &all[i as usize]) {
            let a = character.bodies.iter().position(|&e| e == contact.entity_a);
            let b = character.bodies.iter().position(|&e| e == contact.entity_b);
            // Only contacts between the character and something else.
            let (part, sign) = match (a, b) {
                (Some(i), None) => (i, -1.0),
                (None, Some(i)) => (i, 1.0),
                _ => continue,
            };
            let m = &contact.manifold;
            let mut loaded = false;
            for (k, p) in m.points().iter().enumerate() {
                let imp = contact.impulses[k];
                impulse += (m.normal * imp.step_normal + imp.step_friction) * sign;
                if imp.normal > 0.0 || p.separation < SUPPORT_CONTACT_DISTANCE {
                    loaded = true;
                    if let Some(f) = character.feet.iter().position(|&f| f == part) {
                        self.feet_on_ground[f] = true;
                        points.push(Vec2::new(p.point.x, p.point.z));
                        foot_points[f].push((Vec2::new(p.point.x, p.point.z), p.point.y));
                        // The normal runs from A to B: up from the ground when the foot is B.
                        let up = m.normal * sign;
                        let g = &mut foot_ground[f];
                        g.0 += up;
                        g.1 += p.point - up * (0.5 * p.separation);
                        g.2 += 1;
                        cop_sum += Vec2::new(p.point.x, p.point.z) * imp.step_normal.max(0.0);
                        cop_weight += imp.step_normal.max(0.0);
                        heights += p.point.y;
                    }
                }
            }
            if loaded && !character.feet.contains(&part) && !self.non_foot_contacts.contains(&part)
            {
                self.non_foot_contacts.push(part);
            }
        }
        self.non_foot_contacts.sort_unstable();
        self.centre_of_pressure = (cop_weight > 0.0).then(|| cop_sum / cop_weight);
        // The impulses transmitted over the whole last step, over its length.
        // dt is the character's; a world force is s^2 the character's.
        let s = self.time_scale();
        self.ground_reaction_force = if dt > 0.0 {
            impulse / (dt * s)
        } else {
            Vec3::ZERO
        };
        // The contact patch of a foot is every vertex of its shape within
        // SUPPORT_CONTACT_DISTANCE of the ground under it: the manifold keeps at most four
        // points, which may miss the heel or the toe the foot stands on.
        for (f, &part) in character.feet.iter().enumerate() {
            let (up_sum, ground_sum, count) = foot_ground[f];
            if count == 0 {
                continue;
            }
            let up = up_sum.normalize_or(Vec3::Y);
            let ground = ground_sum / count as f32;
            let extra = foot_vertices(world, character.bodies[part]);
            for v in extra {
                let height = (v - ground).dot(up);
                if height < SUPPORT_CONTACT_DISTANCE {
                    let q = v - up * height;
                    foot_points[f].push((Vec2::new(q.x, q.z), q.y));
                    points.push(Vec2::new(q.x, q.z));
                    heights += q.y;
                }
            }
        }
        self.foot_supports = foot_points
            .iter()
            .map(|pts| SupportPolygon {
                vertices: convex_hull_2d(&pts.iter().map(|p| p.0).collect::<Vec<_>>()),
                ground_height: if pts.is_empty() {
                    0.0
                } else {
                    pts.iter().map(|p| p.1).sum::<f32>() / pts.len() as f32
                },
            })
            .collect();
        self.support = SupportPolygon {
            ground_height: if points.is_empty() {
                0.0
            } else {
                heights / points.len() as f32
            },
            vertices: convex_hull_2d(&points),
        };
    }

    fn update_support_measures(&mut self, gravity: Vec3) {
        let com_xz = Vec2::new(self.com.x, self.com.z);
        let v_xz = Vec2::new(self.com_velocity.x, self.com_velocity.z);
        self.com_height = (self.com.y - self.support.ground_height).max(1e-3);
        let g = gravity.length().max(1e-6);
        self.omega = (g / self.com_height).sqrt();
        self.capture_point = com_xz + v_xz / self.omega;
        match self.support.centre() {
            Some(c) => {
                self.com_to_support_centre = (com_xz - c).length();
                self.com_to_support_edge = self.support.signed_distance(com_xz);
                self.capture_point_to_support_edge =
                    self.support.signed_distance(self.capture_point);
            }
            None => {
                self.com_to_support_centre = f32::INFINITY;
                self.com_to_support_edge = f32::NEG_INFINITY;
                self.capture_point_to_support_edge = f32::NEG_INFINITY;
            }
        }
    }

    fn update_joints(
        &mut self,
        character: &Character,
        world: &hecs::World,
    ) -> Result<(), ControllerError> {
        self.joints.clear();
        self.max_joint_separation = 0.0;
        for (j, &e) in character.joints.iter().enumerate() {
            let joint = world
                .get::<&Joint>(e)
                .map_err(|_| ControllerError::MissingEntity(format!("joint {j}")))?;
            let (pa, pb) = character.joint_parts[j];
            let frame_a = self.body_poses[pa].mul_pose(&joint.local_frame_a);
            let frame_b = self.body_poses[pb].mul_pose(&joint.local_frame_b);
            let relative = (frame_a.rotation.inverse() * frame_b.rotation).normalize();
            let w_rel = self.body_velocities[pb].angular - self.body_velocities[pa].angular;
            let separation = (frame_b.position - frame_a.position).length();
            self.max_joint_separation = self.max_joint_separation.max(separation);
            self.joints.push(JointState {
                angles: joint_angles(relative),
                rates: frame_a.rotation.inverse() * w_rel,
                relative,
                separation,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_and_distances_of_a_square() {
        let pts = [
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(0.5, 0.5),
            Vec2::new(1.0, 1.0),
            Vec2::new(0.0, 1.0),
        ];
        let poly = SupportPolygon {
            vertices: convex_hull_2d(&pts),
            ground_height: 0.0,
        };
        assert_eq!(poly.vertices.len(), 4);
        let c = poly.centre().unwrap();
        assert!((c - Vec2::splat(0.5)).length() < 1e-6);
        assert!((poly.signed_distance(Vec2::new(0.5, 0.2)) - 0.2).abs() < 1e-6);
        assert!((poly.signed_distance(Vec2::new(1.5, 0.5)) + 0.5).abs() < 1e-6);
        assert!((poly.distance_along(c, Vec2::X) - 0.5).abs() < 1e-6);
        let clamped = poly.clamp_inside(Vec2::new(3.0, 0.5), 0.1);
        assert!((clamped.x - 0.9).abs() < 1e-4, "{clamped}");
    }
}
