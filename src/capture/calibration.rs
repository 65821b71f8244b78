//! ActorsHQ `calibration.csv`: a named set of pinhole cameras.
//!
//! Layout (humanrf `actorshq/dataset/camera_data.py`, README):
//!
//! ```text
//! name,w,h,rx,ry,rz,tx,ty,tz,fx,fy,px,py
//! Cam001, 4112, 3008, 3.14159265359, 0.0, 0.0, 1.0, 0.0, 230.0, 1.773863, 1.773863, 0.5, 0.5
//! ```
//!
//! * `rx,ry,rz`: camera-to-world rotation `R_cw` as an axis-angle (rotation) vector, radians.
//! * `tx,ty,tz`: camera centre `c` in world coordinates: `X_world = R_cw · X_cam + c`.
//! * `fx,fy,px,py`: intrinsics normalised by the image size: `fx_pix = fx·w`, `fy_pix = fy·h`,
//!   `cx = px·w`, `cy = py·h`, so the same row is valid for the 1x, 2x and 4x folders.
//! * Camera axes are OpenCV's (x right, y down, z forward), so the world-to-camera [`Camera`] is
//!   `R = R_cwᵀ`, `t = −R_cwᵀ c`.
//!
//! Values are kept as read (f64) so that read → write → read is exact; [`Camera`]s are derived.

use crate::capture::Camera;
use crate::{Error, Result};
use glam::{DMat3, DQuat, DVec3, Mat3, Vec3};
use std::path::Path;

/// The header line, in this column order.
pub const CALIBRATION_HEADER: [&str; 13] = [
    "name", "w", "h", "rx", "ry", "rz", "tx", "ty", "tz", "fx", "fy", "px", "py",
];

/// One row of `calibration.csv`, in the file's own (normalised, camera-to-world) terms.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationRow {
    pub name: String,
    /// Image width and height in pixels.
    pub width: u32,
    pub height: u32,
    /// Camera-to-world rotation as an axis-angle vector (radians).
    pub rotation_c2w: DVec3,
    /// Camera centre in world coordinates (metres).
    pub center: DVec3,
    /// Focal lengths divided by width (`fx`) and height (`fy`).
    pub fx: f64,
    pub fy: f64,
    /// Principal point divided by width (`px`) and height (`py`).
    pub px: f64,
    pub py: f64,
}

impl CalibrationRow {
    /// The row that describes `camera` (inverse of [`CalibrationRow::camera`]).
    pub fn from_camera(name: impl Into<String>, camera: &Camera) -> Self {
        let r_wc = DMat3::from_cols_array(&camera.rotation.to_cols_array().map(f64::from));
        let t_wc = DVec3::from_array(camera.translation.to_array().map(f64::from));
        let r_cw = r_wc.transpose();
        let (w, h) = (f64::from(camera.width), f64::from(camera.height));
        CalibrationRow {
            name: name.into(),
            width: camera.width,
            height: camera.height,
            rotation_c2w: rotation_vector(r_cw),
            center: -(r_cw * t_wc),
            fx: f64::from(camera.fx) / w,
            fy: f64::from(camera.fy) / h,
            px: f64::from(camera.cx) / w,
            py: f64::from(camera.cy) / h,
        }
    }

    /// The world-to-camera [`Camera`] at full size (the row's `w`×`h`).
    pub fn camera(&self) -> Result<Camera> {
        self.camera_scaled(1)
    }

    /// The camera for images downscaled by `factor` (ActorsHQ `2x`/`4x`): `w // factor`,
    /// `h // factor`, with the normalised intrinsics applied to the new size (as humanrf's
    /// `get_downscaled_camera`).
    pub fn camera_scaled(&self, factor: u32) -> Result<Camera> {
        if factor == 0 {
            return Err(Error::invalid("image scale", "a factor ≥ 1, got 0"));
        }
        let (width, height) = (self.width / factor, self.height / factor);
        if width == 0 || height == 0 {
            return Err(Error::invalid(
                format!("camera {}", self.name),
                format!(
                    "{}x{} downscaled by {factor} leaves no pixels",
                    self.width, self.height
                ),
            ));
        }
        let r_cw = rotation_matrix(self.rotation_c2w);
        let r_wc = r_cw.transpose();
        let t_wc = -(r_wc * self.center);
        let (w, h) = (f64::from(width), f64::from(height));
        Camera::new(
            Mat3::from_cols_array(&r_wc.to_cols_array().map(|v| v as f32)),
            Vec3::from_array(t_wc.to_array().map(|v| v as f32)),
            (self.fx * w) as f32,
            (self.fy * h) as f32,
            (self.px * w) as f32,
            (self.py * h) as f32,
            width,
            height,
        )
        .map_err(|e| Error::invalid(format!("camera {}", self.name), e.to_string()))
    }
}

/// The cameras of one `calibration.csv`, in file order, addressed by name.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Calibration {
    rows: Vec<CalibrationRow>,
}

impl Calibration {
    /// A calibration from rows; names must be unique and non-empty.
    pub fn new(rows: Vec<CalibrationRow>) -> Result<Self> {
        let mut seen = std::collections::HashSet::new();
        for row in &rows {
            if row.name.is_empty() || row.name.contains([',', '\n', '\r']) {
                return Err(Error::invalid(
                    "camera name",
                    format!(
                        "a non-empty name without commas or newlines, got {:?}",
                        row.name
                    ),
                ));
            }
            if !seen.insert(row.name.as_str()) {
                return Err(Error::invalid(
                    "calibration",
                    format!("camera names must be unique; {} appears twice", row.name),
                ));
            }
        }
        Ok(Self { rows })
    }

    /// A calibration of named cameras (for writing a capture in the ActorsHQ layout).
    pub fn from_cameras<'a>(
        cameras: impl IntoIterator<Item = (&'a str, &'a Camera)>,
    ) -> Result<Self> {
        Self::new(
            cameras
                .into_iter()
                .map(|(name, cam)| CalibrationRow::from_camera(name, cam))
                .collect(),
        )
    }

    /// The rows in file order.
    pub fn rows(&self) -> &[CalibrationRow] {
        &self.rows
    }

    pub fn len(&self) -> usize {
        self.rows.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Camera names in file order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.rows.iter().map(|r| r.name.as_str())
    }

    /// The row named `name`.
    pub fn row(&self, name: &str) -> Option<&CalibrationRow> {
        self.rows.iter().find(|r| r.name == name)
    }

    /// The camera named `name` for images downscaled by `factor` (1 = the file's own size); an
    /// unknown name is an error that lists the known ones.
    pub fn camera(&self, name: &str, factor: u32) -> Result<Camera> {
        let row = self.row(name).ok_or_else(|| {
            let known: Vec<&str> = self.names().collect();
            let list = if known.len() > 8 {
                format!(
                    "{} … {} ({} cameras)",
                    known[0],
                    known[known.len() - 1],
                    known.len()
                )
            } else {
                known.join(", ")
            };
            Error::invalid(
                "camera name",
                format!("{name} is not in the calibration ({list})"),
            )
        })?;
        row.camera_scaled(factor)
    }

    /// Every camera, in file order, for images downscaled by `factor`.
    pub fn cameras(&self, factor: u32) -> Result<Vec<(&str, Camera)>> {
        self.rows
            .iter()
            .map(|r| Ok((r.name.as_str(), r.camera_scaled(factor)?)))
            .collect()
    }

    /// Reads `path`. Errors name the file, the line and the column.
    pub fn read(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(path, &text)
    }

    /// Parses the text of a calibration file; `path` is used in error messages only.
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        // A UTF-8 byte-order mark (spreadsheet exports) is not part of the header.
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty());
        let (header_line, header) = lines.next().ok_or_else(|| {
            Error::format(
                path,
                "header",
                format!(
                    "a first line `{}`, got an empty file",
                    CALIBRATION_HEADER.join(",")
                ),
            )
        })?;
        let columns: Vec<&str> = header.split(',').map(str::trim).collect();
        if columns != CALIBRATION_HEADER {
            return Err(Error::format(
                path,
                format!("line {header_line} (header)"),
                format!("`{}`, got `{header}`", CALIBRATION_HEADER.join(",")),
            ));
        }
        let mut rows = Vec::new();
        for (line_no, line) in lines {
            rows.push(parse_row(path, line_no, line)?);
        }
        if rows.is_empty() {
            return Err(Error::format(
                path,
                "rows",
                "at least one camera row after the header",
            ));
        }
        Self::new(rows).map_err(|e| Error::format(path, "cameras", e.to_string()))
    }

    /// The file's text: the header and one row per camera, numbers in shortest round-trip form.
    pub fn to_csv(&self) -> String {
        let mut out = CALIBRATION_HEADER.join(",");
        out.push('\n');
        for r in &self.rows {
            let nums = [
                r.rotation_c2w.x,
                r.rotation_c2w.y,
                r.rotation_c2w.z,
                r.center.x,
                r.center.y,
                r.center.z,
                r.fx,
                r.fy,
                r.px,
                r.py,
            ];
            out.push_str(&format!("{},{},{}", r.name, r.width, r.height));
            for v in nums {
                out.push_str(&format!(",{v:?}"));
            }
            out.push('\n');
        }
        out
    }

    /// Writes the file atomically.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<()> {
        crate::io::write_atomic(path.as_ref(), self.to_csv().as_bytes())
    }
}

fn parse_row(path: &Path, line_no: usize, line: &str) -> Result<CalibrationRow> {
    let fields: Vec<&str> = line.split(',').map(str::trim).collect();
    if fields.len() != CALIBRATION_HEADER.len() {
        return Err(Error::format(
            path,
            format!("line {line_no}"),
            format!(
                "{} comma-separated columns ({}), got {}",
                CALIBRATION_HEADER.len(),
                CALIBRATION_HEADER.join(","),
                fields.len()
            ),
        ));
    }
    let column = |i: usize| {
        format!(
            "line {line_no}, column {} ({})",
            i + 1,
            CALIBRATION_HEADER[i]
        )
    };
    let size = |i: usize| -> Result<u32> {
        let s = fields[i];
        match s.parse::<u32>() {
            Ok(v) if v > 0 => Ok(v),
            _ => Err(Error::format(
                path,
                column(i),
                format!("a positive whole number of pixels, got `{s}`"),
            )),
        }
    };
    let number = |i: usize| -> Result<f64> {
        let s = fields[i];
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(Error::format(
                path,
                column(i),
                format!("a finite number, got `{s}`"),
            )),
        }
    };
    if fields[0].is_empty() {
        return Err(Error::format(
            path,
            column(0),
            "a camera name, got an empty field",
        ));
    }
    let row = CalibrationRow {
        name: fields[0].to_string(),
        width: size(1)?,
        height: size(2)?,
        rotation_c2w: DVec3::new(number(3)?, number(4)?, number(5)?),
        center: DVec3::new(number(6)?, number(7)?, number(8)?),
        fx: number(9)?,
        fy: number(10)?,
        px: number(11)?,
        py: number(12)?,
    };
    for (i, v) in [(9, row.fx), (10, row.fy)] {
        if v <= 0.0 {
            return Err(Error::format(
                path,
                column(i),
                format!("a focal length > 0 (normalised by the image size), got {v}"),
            ));
        }
    }
    Ok(row)
}

/// Rodrigues: the rotation matrix of the axis-angle vector `v` (angle `|v|`, axis `v/|v|`).
pub fn rotation_matrix(v: DVec3) -> DMat3 {
    let angle = v.length();
    if angle < 1e-12 {
        // First order: I + [v]×, exact to O(|v|²) which is below f64 resolution here.
        return DMat3::from_cols(
            DVec3::new(1.0, v.z, -v.y),
            DVec3::new(-v.z, 1.0, v.x),
            DVec3::new(v.y, -v.x, 1.0),
        );
    }
    DMat3::from_quat(DQuat::from_axis_angle(v / angle, angle))
}

/// The axis-angle vector of a rotation matrix, angle in `[0, π]` (inverse of
/// [`rotation_matrix`]). Uses `θ = 2·atan2(|q_xyz|, q_w)` on the unit quaternion, which stays
/// accurate at small angles and at π.
pub fn rotation_vector(r: DMat3) -> DVec3 {
    let mut q = DQuat::from_mat3(&r).normalize();
    if q.w < 0.0 {
        q = -q;
    }
    let xyz = DVec3::new(q.x, q.y, q.z);
    let s = xyz.length();
    if s < 1e-15 {
        return 2.0 * xyz;
    }
    let angle = 2.0 * s.atan2(q.w);
    xyz * (angle / s)
}
