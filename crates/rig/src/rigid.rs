//! Rigid transforms (rotation and translation) and the nearest rotation to a linear map:
//! the scale- and shear-free frames that the glTF loader reads and the exporter writes, so
//! both strip scale the same way.

use glam::{Mat3, Mat4, Quat, Vec3};

/// Nearest rotation to a linear map (Gram-Schmidt of its columns, right-handed); `None` when
/// the map is degenerate or not finite.
pub(crate) fn nearest_rotation(m: Mat3) -> Option<Quat> {
    let x = m.x_axis.try_normalize()?;
    let y = (m.y_axis - x * x.dot(m.y_axis)).try_normalize()?;
    let z = x.cross(y);
    let q = Quat::from_mat3(&Mat3::from_cols(x, y, z)).normalize();
    q.is_finite().then_some(q)
}

/// A rigid transform (rotation and translation).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Rigid {
    pub(crate) rotation: Quat,
    pub(crate) translation: Vec3,
}

impl Rigid {
    pub(crate) const IDENTITY: Rigid = Rigid {
        rotation: Quat::IDENTITY,
        translation: Vec3::ZERO,
    };

    /// The translation of `m` and the nearest rotation to its linear part (scale and shear
    /// dropped); `None` when `m` is degenerate or not finite.
    pub(crate) fn from_mat4(m: &Mat4) -> Option<Rigid> {
        let translation = m.w_axis.truncate();
        if !translation.is_finite() {
            return None;
        }
        Some(Rigid {
            rotation: nearest_rotation(Mat3::from_mat4(*m))?,
            translation,
        })
    }

    pub(crate) fn to_mat4(self) -> Mat4 {
        Mat4::from_rotation_translation(self.rotation, self.translation)
    }

    pub(crate) fn inverse(self) -> Rigid {
        let rotation = self.rotation.conjugate();
        Rigid {
            rotation,
            translation: -(rotation * self.translation),
        }
    }

    pub(crate) fn mul(self, other: Rigid) -> Rigid {
        Rigid {
            rotation: (self.rotation * other.rotation).normalize(),
            translation: self.translation + self.rotation * other.translation,
        }
    }

    pub(crate) fn transform_point(self, p: Vec3) -> Vec3 {
        self.translation + self.rotation * p
    }
}
