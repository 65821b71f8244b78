//! The visual hull of one frame from calibrated foreground masks (Laurentini 1994), as a smooth
//! occupancy so the extracted surface lands on the silhouette cones with sub-voxel accuracy.
//!
//! Occupancy of a point `x` seen by the views `V(x)` (those where `x` projects inside the image,
//! in front of the near plane):
//!
//! `o(x) = the (m+1)-th smallest of { M_c(π_c(x)) : c ∈ V(x) }`  (`m` = `max_misses`),
//!
//! with `M_c` the bilinearly sampled mask of view `c` (anti-aliased masks give a continuous
//! field) — for `m = 0` the minimum over views, i.e. the intersection of the silhouette cones;
//! `o(x) = 0` when fewer than `min_views` views see `x`. The surface is `{o = ½}`: along a grid
//! edge crossing a silhouette boundary `o` is the mask's ramp across that boundary, so the linear
//! interpolation of marching tetrahedra puts the vertex on the cone to a fraction of a pixel.
//!
//! Pipeline ([`visual_hull`]): `o` on a grid of `voxel_size` over the given bounds (one extra
//! layer forced to 0 so the surface closes) → [`extract_isosurface`] (marching tetrahedra,
//! watertight and manifold) → [`largest_component`] → [`taubin_smooth`] (removes the voxel
//! staircase without shrinking) → quadric decimation to `target_faces`.
//!
//! Limits of the method: a visual hull is the largest shape consistent with the silhouettes, so
//! it over-estimates every concavity no view sees into — the gap between the legs under a skirt
//! (the hull closes the skirt's underside), the armpits, the space between touching limbs (which
//! fuse; hence the contact warning of [`super::limb_contacts`]). With few views it is also
//! faceted (polyhedral between the cones). Loose garments are convex enough that the hull is a
//! good template; the cut ([`super`]) keeps only the faces the cloth masks vote for.

use crate::avatar::clothing_cut::sample_mask;
use crate::capture::Camera;
use crate::geometry::{
    Mesh, ScalarGrid, decimate::decimate, extract_isosurface, largest_component, taubin_smooth,
};
use crate::{Error, Result};
use glam::Vec3;
use indicatif::ProgressBar;
use ndarray::Array2;
use rayon::prelude::*;

/// The iso-level of the occupancy (the mask's half-coverage).
pub const HULL_LEVEL: f32 = 0.5;

/// One calibrated view: its camera and foreground mask (`height × width`, values in [0, 1]).
#[derive(Debug, Clone)]
pub struct SilhouetteView {
    pub camera: Camera,
    pub mask: Array2<f32>,
}

/// How the hull is carved and meshed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HullSettings {
    /// Grid spacing (metres).
    pub voxel_size: f32,
    /// Views that may disagree (see the module doc's `m`).
    pub max_misses: usize,
    /// A point seen by fewer views is outside.
    pub min_views: usize,
    /// Taubin λ|μ iteration pairs.
    pub smooth_iterations: usize,
    /// Face count after decimation (0 = no decimation).
    pub target_faces: usize,
}

/// What [`visual_hull`] returns.
#[derive(Debug, Clone)]
pub struct VisualHull {
    /// The hull surface (world space), closed and manifold, outward normals.
    pub mesh: Mesh,
    /// Grid points per axis (with the padding layer).
    pub grid_dims: [usize; 3],
    /// Faces straight out of marching tetrahedra (all components).
    pub raw_faces: usize,
    /// Faces of the largest component, before decimation.
    pub component_faces: usize,
    /// True when the occupancy reached the bounds' faces (the hull was clipped there).
    pub touches_bounds: bool,
}

/// Occupancy `o(x)` of the module doc for one point.
pub fn occupancy(views: &[SilhouetteView], x: Vec3, max_misses: usize, min_views: usize) -> f32 {
    let k = max_misses + 1;
    // The k smallest samples so far, ascending.
    let mut smallest = [f32::INFINITY; 16];
    let mut seen = 0usize;
    for view in views {
        let Some(s) = view.camera.project(x) else {
            continue;
        };
        if !(s.x >= 0.0
            && s.y >= 0.0
            && s.x <= view.camera.width as f32
            && s.y <= view.camera.height as f32)
        {
            continue;
        }
        seen += 1;
        let v = sample_mask(&view.mask, s);
        if v < smallest[k - 1] {
            let mut i = k - 1;
            while i > 0 && smallest[i - 1] > v {
                smallest[i] = smallest[i - 1];
                i -= 1;
            }
            smallest[i] = v;
        }
    }
    if seen < min_views.max(k) {
        return 0.0;
    }
    smallest[k - 1]
}

/// Checks the settings and the views against each other.
fn check(views: &[SilhouetteView], settings: &HullSettings) -> Result<()> {
    if settings.max_misses >= 16 || settings.max_misses >= settings.min_views {
        return Err(Error::invalid(
            "visual hull",
            format!(
                "max_misses ({}) below min_views ({}) and below 16",
                settings.max_misses, settings.min_views
            ),
        ));
    }
    if views.len() < settings.min_views {
        return Err(Error::invalid(
            "visual hull",
            format!(
                "{} views for a hull that needs at least {} (min_views)",
                views.len(),
                settings.min_views
            ),
        ));
    }
    for (i, v) in views.iter().enumerate() {
        if v.mask.dim() != (v.camera.height as usize, v.camera.width as usize) {
            return Err(Error::invalid(
                "visual hull",
                format!(
                    "view {i}: a {}x{} mask for a {}x{} camera",
                    v.mask.dim().1,
                    v.mask.dim().0,
                    v.camera.width,
                    v.camera.height
                ),
            ));
        }
    }
    if !(settings.voxel_size > 0.0 && settings.voxel_size.is_finite()) {
        return Err(Error::invalid(
            "visual hull",
            format!("a positive voxel size, got {}", settings.voxel_size),
        ));
    }
    Ok(())
}

/// The occupancy grid over `[lo, hi]` (padded by one zero layer), advancing `progress` by one per
/// z-slice.
pub fn occupancy_grid(
    views: &[SilhouetteView],
    lo: Vec3,
    hi: Vec3,
    settings: &HullSettings,
    progress: &ProgressBar,
) -> Result<(ScalarGrid, bool)> {
    check(views, settings)?;
    let h = settings.voxel_size;
    let extent = (hi - lo).max(Vec3::splat(h));
    let cells = (extent / h).ceil();
    let dims = [
        cells.x as usize + 3,
        cells.y as usize + 3,
        cells.z as usize + 3,
    ];
    let count = dims[0] as u64 * dims[1] as u64 * dims[2] as u64;
    if count > 200_000_000 {
        return Err(Error::invalid(
            "visual hull",
            format!("{dims:?} grid points at voxel size {h} m; raise the voxel size"),
        ));
    }
    let origin = lo - Vec3::splat(h);
    let [nx, ny, nz] = dims;
    progress.set_length(nz as u64);
    let slices: Vec<Vec<f32>> = (0..nz)
        .into_par_iter()
        .map(|k| {
            let mut slice = vec![0.0f32; nx * ny];
            if k > 0 && k < nz - 1 {
                for j in 1..ny - 1 {
                    for i in 1..nx - 1 {
                        let x = origin + h * Vec3::new(i as f32, j as f32, k as f32);
                        slice[i + nx * j] =
                            occupancy(views, x, settings.max_misses, settings.min_views);
                    }
                }
            }
            progress.inc(1);
            slice
        })
        .collect();
    let values: Vec<f32> = slices.into_iter().flatten().collect();
    let grid = ScalarGrid::new(origin, h, dims, values)?;
    // Inside points next to the padding layer: the hull was cut by the bounds.
    let mut touches = false;
    for k in 1..nz - 1 {
        for j in 1..ny - 1 {
            for i in 1..nx - 1 {
                let edge = i == 1 || j == 1 || k == 1 || i == nx - 2 || j == ny - 2 || k == nz - 2;
                if edge && grid.values[grid.index(i, j, k)] > HULL_LEVEL {
                    touches = true;
                }
            }
        }
    }
    Ok((grid, touches))
}

/// The visual hull of `views` inside the box `[lo, hi]` (module doc). Errors when there are fewer
/// views than `min_views`, a mask does not match its camera, or the hull is empty (the masks do
/// not agree on any point of the box: wrong calibration, or masks of another frame).
pub fn visual_hull(
    views: &[SilhouetteView],
    lo: Vec3,
    hi: Vec3,
    settings: &HullSettings,
    progress: &ProgressBar,
) -> Result<VisualHull> {
    let (grid, touches_bounds) = occupancy_grid(views, lo, hi, settings, progress)?;
    if !grid.values.iter().any(|&v| v > HULL_LEVEL) {
        return Err(Error::invalid(
            "visual hull",
            format!(
                "empty: no point of the box {lo}..{hi} projects inside the masks of all but {} \
                 of the {} views that see it (do the masks match calibration.csv and the \
                 frame?)",
                settings.max_misses,
                views.len()
            ),
        ));
    }
    let raw = extract_isosurface(&grid, HULL_LEVEL)?;
    let raw_faces = raw.face_count();
    let component = largest_component(&raw)?;
    let component_faces = component.face_count();
    let smooth = if settings.smooth_iterations > 0 {
        taubin_smooth(&component, settings.smooth_iterations, 0.5, -0.53)?
    } else {
        component
    };
    let mesh = if settings.target_faces > 0 && smooth.face_count() > settings.target_faces {
        // A closed surface of genus g has F = 2V − 4 + 4g faces.
        let target_vertices = (settings.target_faces / 2 + 2).max(4);
        decimate(&smooth, target_vertices, |_| {})?.mesh
    } else {
        smooth
    };
    Ok(VisualHull {
        mesh,
        grid_dims: grid.dims,
        raw_faces,
        component_faces,
        touches_bounds,
    })
}
