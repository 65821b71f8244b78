//! The camera rig: rings of OpenCV pinhole cameras at several elevations, all aimed at the
//! subject, named `Cam001…` in ring order (ActorsHQ naming).
//!
//! Ring `r` (elevation `e_r`) holds `⌊K/R⌋` cameras, the first `K mod R` rings one more; camera
//! `i` of a ring of `n` sits at azimuth `2π (i + r/R)/n` (rings staggered), on the sphere of
//! radius `d` around the aim point `c`: `eye = c + d (cos e sin a, sin e, cos e cos a)`, looking
//! at `c` with world +Y up in the image; `c` is the centre of the box holding every body and
//! cloth vertex of both motions. With `distance = 0` the radius fits the sphere about `c` that
//! holds them all (radius `ρ`, scaled by the margin) into the narrower half field of view `α`:
//! `d = ρ / sin α`, `tan α = ½ · min(w, h) / f_pix`.

use super::config::CameraRigConfig;
use crate::capture::Camera;
use crate::{Error, Result};
use glam::{Mat3, Vec3};

/// The space the subject occupies over every frame: its axis-aligned box, and the sphere about
/// the box centre that holds every point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubjectBounds {
    pub min: Vec3,
    pub max: Vec3,
    /// Largest distance of a point from the box centre.
    pub radius: f32,
}

impl SubjectBounds {
    /// The bounds of `points` (`None` when there are none).
    pub fn of_points(points: &[Vec3]) -> Option<Self> {
        let first = *points.first()?;
        let (min, max) = points
            .iter()
            .fold((first, first), |(a, b), p| (a.min(*p), b.max(*p)));
        let c = 0.5 * (min + max);
        let radius = points.iter().map(|p| (*p - c).length()).fold(0.0, f32::max);
        Some(Self { min, max, radius })
    }

    pub fn centre(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }
}

/// Named cameras of the rig.
#[derive(Debug, Clone)]
pub struct CameraRig {
    pub names: Vec<String>,
    pub cameras: Vec<Camera>,
    /// Ring radius used, metres.
    pub distance: f32,
    pub aim: Vec3,
}

/// ActorsHQ camera name of 0-based index `i`.
pub fn camera_name(i: usize) -> String {
    format!("Cam{:03}", i + 1)
}

/// Builds the rig of `config` around `bounds` (module docs).
pub fn build_rig(config: &CameraRigConfig, bounds: &SubjectBounds) -> Result<CameraRig> {
    let (w, h) = (config.width, config.height);
    let f_pix = (config.focal * w as f64) as f32;
    let half = (0.5 * w.min(h) as f32 / f_pix).atan();
    let aim = bounds.centre();
    let distance = if config.distance > 0.0 {
        config.distance as f32
    } else {
        bounds.radius * config.margin as f32 / half.sin()
    };
    if !(distance.is_finite() && distance > 0.0) {
        return Err(Error::invalid(
            "camera rig",
            format!("the subject bounds give no usable camera distance ({distance})"),
        ));
    }
    let rings = config.elevations_deg.len();
    let k = config.count;
    let mut names = Vec::with_capacity(k);
    let mut cameras = Vec::with_capacity(k);
    for (r, elev) in config.elevations_deg.iter().enumerate() {
        let n = k / rings + usize::from(r < k % rings);
        let e = (*elev as f32).to_radians();
        for i in 0..n {
            let a = std::f32::consts::TAU * (i as f32 + r as f32 / rings as f32) / n as f32;
            let dir = Vec3::new(e.cos() * a.sin(), e.sin(), e.cos() * a.cos());
            let eye = aim + dir * distance;
            let cam = look_at(eye, aim, f_pix, w, h)?;
            names.push(camera_name(cameras.len()));
            cameras.push(cam);
        }
    }
    Ok(CameraRig {
        names,
        cameras,
        distance,
        aim,
    })
}

/// A camera at `eye` looking at `target`, image up = world +Y projected, focal `f` pixels.
fn look_at(eye: Vec3, target: Vec3, f: f32, w: u32, h: u32) -> Result<Camera> {
    let forward = (target - eye).normalize();
    let right = forward.cross(Vec3::Y).normalize_or_zero();
    if right == Vec3::ZERO {
        return Err(Error::invalid(
            "camera rig",
            "a camera looks straight up or down (elevation ±90°)",
        ));
    }
    let down = forward.cross(right);
    let rotation = Mat3::from_cols(right, down, forward).transpose();
    Camera::new(
        rotation,
        -(rotation * eye),
        f,
        f,
        0.5 * w as f32,
        0.5 * h as f32,
        w,
        h,
    )
}
