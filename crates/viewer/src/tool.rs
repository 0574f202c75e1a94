//! The push tool: press on a body to grab it, drag to aim, release to push. The grab point
//! stays fixed; the cursor's ray meets the plane through it that faces the camera, and the
//! impulse points from the grab point to that meeting point, growing with the drag's length
//! ([`PushDrag::NS_PER_METRE`]) up to a cap. Pure geometry: tested without a window.

use glam::Vec3;
use marionette_physics::query::Ray;

use crate::session::BodyRef;

/// A push being aimed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PushDrag {
    /// The grabbed body.
    pub body: BodyRef,
    /// Where it was grabbed (world, m).
    pub grab: Vec3,
    /// Normal of the drag plane (towards the camera).
    pub plane_normal: Vec3,
    /// The cursor's point on the drag plane (world, m).
    pub current: Vec3,
}

impl PushDrag {
    /// Impulse per metre of drag (N s/m).
    pub const NS_PER_METRE: f32 = 50.0;
    /// The largest impulse the tool gives (N s).
    pub const MAX_NS: f32 = 200.0;

    /// A drag starting at `grab` on `body`, seen along `view_dir` (camera to grab point).
    pub fn start(body: BodyRef, grab: Vec3, view_dir: Vec3) -> PushDrag {
        PushDrag {
            body,
            grab,
            plane_normal: -view_dir.normalize_or(Vec3::NEG_Z),
            current: grab,
        }
    }

    /// Follows the cursor's ray; a ray parallel to the plane or pointing away leaves the
    /// point where it was.
    pub fn update(&mut self, ray: &Ray) {
        let denom = ray.dir.dot(self.plane_normal);
        if denom.abs() < 1e-6 {
            return;
        }
        let t = (self.grab - ray.origin).dot(self.plane_normal) / denom;
        if t > 0.0 && t.is_finite() {
            self.current = ray.point_at(t);
        }
    }

    /// The impulse a release now gives (N s, world frame).
    pub fn impulse(&self) -> Vec3 {
        (self.current - self.grab).clamp_length_max(Self::MAX_NS / Self::NS_PER_METRE)
            * Self::NS_PER_METRE
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn impulse_follows_the_drag_in_the_view_plane() {
        let body = BodyRef {
            character: 0,
            part: 0,
        };
        let grab = Vec3::new(0.0, 1.0, 0.0);
        let eye = Vec3::new(0.0, 1.0, 3.0);
        let mut drag = PushDrag::start(body, grab, grab - eye);
        assert_eq!(drag.impulse(), Vec3::ZERO);
        // The cursor moved to 0.4 m right of the grab point.
        let aim = grab + Vec3::X * 0.4;
        drag.update(&Ray::new(eye, aim - eye));
        assert!((drag.impulse() - Vec3::X * 20.0).length() < 1e-3);
        // Far away: capped.
        let aim = grab + Vec3::X * 100.0;
        drag.update(&Ray::new(eye, aim - eye));
        assert!((drag.impulse().length() - PushDrag::MAX_NS).abs() < 1e-2);
        // A ray pointing away from the plane changes nothing.
        let before = drag.current;
        drag.update(&Ray::new(eye, Vec3::Z));
        assert_eq!(drag.current, before);
    }
}
