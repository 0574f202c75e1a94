//! The orbit camera: yaw and pitch about a target point, a distance, pan in the view plane,
//! zoom, an optional follow of the character's centre of mass, and the ray under a pixel
//! (for picking a body with the push tool). Pure maths, no window: tested without a GPU.

use glam::{Mat4, Vec2, Vec3};
use marionette_physics::query::Ray;

use crate::render::Camera;

/// An orbiting camera.
///
/// ```
/// use marionette_viewer::camera::OrbitCamera;
/// use marionette_viewer::glam::{Vec2, Vec3};
///
/// let mut cam = OrbitCamera::looking_at(Vec3::new(0.0, 0.9, 0.0), Vec3::Z);
/// cam.orbit(Vec2::new(100.0, 0.0)); // drag 100 pixels right
/// cam.zoom(1.0); // one wheel notch in
/// let ray = cam.ray(Vec2::new(640.0, 360.0), Vec2::new(1280.0, 720.0));
/// // The ray through the middle of the picture goes through the target.
/// let to_target = (cam.target - ray.origin).normalize();
/// assert!(ray.dir.dot(to_target) > 0.9999);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitCamera {
    /// The point looked at and orbited about (m).
    pub target: Vec3,
    /// Rotation about +Y of the eye's offset from the target (rad); 0 puts the eye on +Z.
    pub yaw: f32,
    /// Elevation of the eye above the target's horizontal plane (rad).
    pub pitch: f32,
    /// Eye distance from the target (m).
    pub distance: f32,
    /// Vertical field of view (rad).
    pub fov_y: f32,
    /// Whether the target follows the character.
    pub follow: bool,
}

impl OrbitCamera {
    /// Radians per pixel dragged.
    pub const ORBIT_SPEED: f32 = 0.008;
    /// Closest and farthest distances (m).
    pub const DISTANCE_RANGE: (f32, f32) = (0.3, 80.0);
    /// How far the pitch may go from the horizon (rad), short of straight up or down.
    pub const PITCH_LIMIT: f32 = 1.5;

    /// A camera looking at `target` from in front of a character facing `facing`, a little
    /// to its left and above.
    pub fn looking_at(target: Vec3, facing: Vec3) -> OrbitCamera {
        let f = Vec3::new(facing.x, 0.0, facing.z).normalize_or(Vec3::Z);
        // 0.46 rad to the character's left of straight in front.
        let yaw = f.x.atan2(f.z) - 0.46;
        OrbitCamera {
            target,
            yaw,
            pitch: 0.1,
            distance: 3.6,
            fov_y: 40f32.to_radians(),
            follow: true,
        }
    }

    /// The eye position (m).
    pub fn eye(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        self.target + Vec3::new(sy * cp, sp, cy * cp) * self.distance
    }

    /// As a look-at [`Camera`].
    pub fn camera(&self) -> Camera {
        Camera {
            eye: self.eye(),
            target: self.target,
            fov_y: self.fov_y,
        }
    }

    /// Orbits by a drag of `pixels` (x right, y down).
    pub fn orbit(&mut self, pixels: Vec2) {
        self.yaw -= pixels.x * Self::ORBIT_SPEED;
        self.pitch = (self.pitch + pixels.y * Self::ORBIT_SPEED)
            .clamp(-Self::PITCH_LIMIT, Self::PITCH_LIMIT);
    }

    /// Pans by a drag of `pixels` in a view `viewport_height` pixels tall: the point under
    /// the cursor at the target's depth stays under it. Stops following.
    pub fn pan(&mut self, pixels: Vec2, viewport_height: f32) {
        let metres_per_pixel =
            2.0 * self.distance * (0.5 * self.fov_y).tan() / viewport_height.max(1.0);
        let forward = (self.target - self.eye()).normalize_or(Vec3::NEG_Z);
        let right = forward.cross(Vec3::Y).normalize_or(Vec3::X);
        let up = right.cross(forward);
        self.target += (-right * pixels.x + up * pixels.y) * metres_per_pixel;
        self.follow = false;
    }

    /// Zooms by `notches` of the mouse wheel (positive: closer), 15 % per notch.
    pub fn zoom(&mut self, notches: f32) {
        let (near, far) = Self::DISTANCE_RANGE;
        self.distance = (self.distance * 0.85f32.powf(notches)).clamp(near, far);
    }

    /// Moves the target toward `point` when following, with a time constant of 0.15 s for a
    /// frame of `dt` seconds (so the view does not shake with the body's sway).
    pub fn follow_point(&mut self, point: Vec3, dt: f32) {
        if self.follow && point.is_finite() {
            let k = 1.0 - (-dt.max(0.0) / 0.15).exp();
            self.target += (point - self.target) * k;
        }
    }

    /// World to clip space for a view of `size` pixels.
    pub fn view_proj(&self, size: Vec2) -> Mat4 {
        self.camera().view_proj(size.x / size.y.max(1.0))
    }

    /// The ray under `pixel` (from the top-left corner) in a view of `size` pixels.
    pub fn ray(&self, pixel: Vec2, size: Vec2) -> Ray {
        let ndc = Vec2::new(
            2.0 * pixel.x / size.x.max(1.0) - 1.0,
            1.0 - 2.0 * pixel.y / size.y.max(1.0),
        );
        Ray::from_screen(self.view_proj(size).inverse(), ndc)
    }

    /// Where `point` appears in a view of `size` pixels (from the top-left corner), or
    /// `None` behind the camera.
    pub fn project(&self, point: Vec3, size: Vec2) -> Option<Vec2> {
        let clip = self.view_proj(size) * point.extend(1.0);
        if clip.w <= 1e-6 {
            return None;
        }
        let ndc = clip.truncate() / clip.w;
        Some(Vec2::new(
            (ndc.x + 1.0) * 0.5 * size.x,
            (1.0 - ndc.y) * 0.5 * size.y,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_and_ray_agree() {
        let cam = OrbitCamera::looking_at(Vec3::new(0.3, 1.0, -0.2), Vec3::X);
        let size = Vec2::new(800.0, 600.0);
        let p = Vec3::new(0.5, 1.4, 0.1);
        let pixel = cam.project(p, size).unwrap();
        let ray = cam.ray(pixel, size);
        // The ray through p's pixel passes within 0.1 mm of p.
        let t = (p - ray.origin).dot(ray.dir);
        assert!((ray.point_at(t) - p).length() < 1e-4);
    }

    #[test]
    fn pan_keeps_the_point_under_the_cursor() {
        let mut cam = OrbitCamera::looking_at(Vec3::new(0.0, 1.0, 0.0), Vec3::Z);
        let size = Vec2::new(800.0, 600.0);
        let before = cam.project(cam.target, size).unwrap();
        let old_target = cam.target;
        cam.pan(Vec2::new(40.0, -25.0), size.y);
        // The old target moved with the cursor by the drag.
        let after = cam.project(old_target, size).unwrap();
        assert!((after - before - Vec2::new(40.0, -25.0)).length() < 0.5);
        assert!(!cam.follow);
    }

    #[test]
    fn zoom_and_pitch_stay_in_range() {
        let mut cam = OrbitCamera::looking_at(Vec3::ZERO, Vec3::Z);
        cam.zoom(1000.0);
        assert_eq!(cam.distance, OrbitCamera::DISTANCE_RANGE.0);
        cam.zoom(-1000.0);
        assert_eq!(cam.distance, OrbitCamera::DISTANCE_RANGE.1);
        cam.orbit(Vec2::new(0.0, 1e6));
        assert_eq!(cam.pitch, OrbitCamera::PITCH_LIMIT);
        assert!(cam.eye().is_finite());
    }
}
