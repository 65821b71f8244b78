//! [`Camera`]: a pinhole camera in the OpenCV convention (x right, y down, z forward).

use crate::{Error, Result};
use glam::{Mat3, Vec2, Vec3};

/// A calibrated pinhole camera. Extrinsics are world-to-camera: `x_cam = R x_world + t`.
/// Intrinsics are in pixels; pixel centres sit at integer + 0.5 coordinates (as in gsplat).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// World-to-camera rotation R.
    pub rotation: Mat3,
    /// World-to-camera translation t.
    pub translation: Vec3,
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub width: u32,
    pub height: u32,
    /// Near and far clip distances along z (metres).
    pub near: f32,
    pub far: f32,
}

/// Default clip planes (metres).
pub const DEFAULT_NEAR: f32 = 0.01;
pub const DEFAULT_FAR: f32 = 1.0e4;

impl Camera {
    /// Builds a camera and checks that it is usable (orthonormal R, positive focal lengths and
    /// size, 0 < near < far).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        rotation: Mat3,
        translation: Vec3,
        fx: f32,
        fy: f32,
        cx: f32,
        cy: f32,
        width: u32,
        height: u32,
    ) -> Result<Self> {
        let cam = Camera {
            rotation,
            translation,
            fx,
            fy,
            cx,
            cy,
            width,
            height,
            near: DEFAULT_NEAR,
            far: DEFAULT_FAR,
        };
        cam.validate()?;
        Ok(cam)
    }

    /// Checks the invariants listed at [`Camera::new`].
    pub fn validate(&self) -> Result<()> {
        let r = self.rotation;
        let ortho = (r.transpose() * r - Mat3::IDENTITY)
            .to_cols_array()
            .iter()
            .all(|v| v.abs() < 1e-3);
        if !ortho || (r.determinant() - 1.0).abs() > 1e-3 {
            return Err(Error::invalid(
                "camera rotation",
                format!("a proper rotation matrix, got {r:?}"),
            ));
        }
        if !self.translation.is_finite() {
            return Err(Error::invalid("camera translation", "finite values"));
        }
        for (n, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(
                    format!("camera {n}"),
                    format!("a finite focal length > 0, got {v}"),
                ));
            }
        }
        if !(self.cx.is_finite() && self.cy.is_finite()) {
            return Err(Error::invalid("camera principal point", "finite values"));
        }
        if self.width == 0 || self.height == 0 {
            return Err(Error::invalid(
                "camera size",
                format!("width and height > 0, got {}x{}", self.width, self.height),
            ));
        }
        if !(self.near > 0.0 && self.near < self.far) {
            return Err(Error::invalid(
                "camera clip planes",
                format!("0 < near < far, got {} and {}", self.near, self.far),
            ));
        }
        Ok(())
    }

    /// A camera at `eye` looking at `target`, with `up` as the image's upward direction and a
    /// vertical field of view `fov_y` (radians); principal point at the image centre.
    pub fn look_at(
        eye: Vec3,
        target: Vec3,
        up: Vec3,
        fov_y: f32,
        width: u32,
        height: u32,
    ) -> Result<Self> {
        let forward = (target - eye).normalize_or_zero();
        if forward == Vec3::ZERO {
            return Err(Error::invalid(
                "look-at camera",
                "eye and target must differ",
            ));
        }
        let right = forward.cross(up).normalize_or_zero();
        if right == Vec3::ZERO {
            return Err(Error::invalid(
                "look-at camera",
                "up must not be parallel to the view direction",
            ));
        }
        let down = forward.cross(right);
        // Rows of R are the camera axes expressed in world coordinates.
        let rotation = Mat3::from_cols(right, down, forward).transpose();
        let translation = -(rotation * eye);
        if !(fov_y > 0.0 && fov_y < std::f32::consts::PI) {
            return Err(Error::invalid(
                "look-at camera",
                format!("fov in (0, π), got {fov_y}"),
            ));
        }
        let f = 0.5 * height as f32 / (0.5 * fov_y).tan();
        Camera::new(
            rotation,
            translation,
            f,
            f,
            0.5 * width as f32,
            0.5 * height as f32,
            width,
            height,
        )
    }

    /// Camera centre in world coordinates: −Rᵀ t.
    pub fn center(&self) -> Vec3 {
        -(self.rotation.transpose() * self.translation)
    }

    /// World point to camera coordinates.
    #[inline]
    pub fn to_camera(&self, p: Vec3) -> Vec3 {
        self.rotation * p + self.translation
    }

    /// Projects a world point to pixel coordinates; `None` if it is not in front of the near plane.
    #[inline]
    pub fn project(&self, p: Vec3) -> Option<Vec2> {
        let c = self.to_camera(p);
        if c.z <= self.near {
            return None;
        }
        Some(Vec2::new(
            self.fx * c.x / c.z + self.cx,
            self.fy * c.y / c.z + self.cy,
        ))
    }

    /// The same camera for an image scaled by `1/factor` (ActorsHQ 2x/4x folders).
    pub fn downscaled(&self, factor: u32) -> Self {
        let s = 1.0 / factor as f32;
        Camera {
            fx: self.fx * s,
            fy: self.fy * s,
            cx: self.cx * s,
            cy: self.cy * s,
            width: self.width / factor,
            height: self.height / factor,
            ..*self
        }
    }
}
