//! [`GaussianCloud`]: a set of 3D Gaussians on the host, stored in the parametrisation of the
//! standard 3DGS `.ply` (graphdeco-inria `GaussianModel`): log-scales, opacity logits,
//! unnormalised `(w, x, y, z)` quaternions and SH coefficients.

use crate::splat::sh::{ShDegree, rgb_to_dc, sh_to_rgb};
use crate::{Error, Result};
use glam::{Quat, Vec3};

/// 3D Gaussians as a 3DGS file stores them (structure of arrays, one entry per Gaussian).
///
/// Activations (3DGS): scale = `exp(log_scale)`, opacity = `sigmoid(logit)`, rotation =
/// `q / |q|` with `q = (w, x, y, z)`; colour along a view direction `d` from SH of
/// [`GaussianCloud::sh_degree`] (see [`crate::splat::sh`]).
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianCloud {
    means: Vec<[f32; 3]>,
    log_scales: Vec<[f32; 3]>,
    /// `(w, x, y, z)`, as stored (not necessarily unit length).
    rotations: Vec<[f32; 4]>,
    opacity_logits: Vec<f32>,
    sh_degree: ShDegree,
    /// `[N, K, 3]` row-major: coefficient `k` of channel `c` of Gaussian `i` is
    /// `sh[(i·K + k)·3 + c]`, `K = sh_degree.num_coeffs()`; `k = 0` is the DC term (`f_dc`).
    sh: Vec<f32>,
}

/// `log(p / (1 − p))`, the inverse of the sigmoid.
pub fn logit(p: f32) -> f32 {
    (p / (1.0 - p)).ln()
}

/// `1 / (1 + e^{−x})`.
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

impl GaussianCloud {
    /// A cloud from raw (pre-activation) parameters. `sh` is `[N, K, 3]` as documented on the
    /// field; every array must describe the same number of Gaussians.
    pub fn new(
        means: Vec<[f32; 3]>,
        log_scales: Vec<[f32; 3]>,
        rotations: Vec<[f32; 4]>,
        opacity_logits: Vec<f32>,
        sh_degree: ShDegree,
        sh: Vec<f32>,
    ) -> Result<Self> {
        let n = means.len();
        let k = sh_degree.num_coeffs();
        for (what, len, want) in [
            ("log-scales", log_scales.len(), n),
            ("rotations", rotations.len(), n),
            ("opacity logits", opacity_logits.len(), n),
            ("SH coefficients", sh.len(), n * k * 3),
        ] {
            if len != want {
                return Err(Error::invalid(
                    format!("Gaussian {what}"),
                    format!(
                        "{want} values for {n} Gaussians (SH degree {}), got {len}",
                        sh_degree.value()
                    ),
                ));
            }
        }
        Ok(Self {
            means,
            log_scales,
            rotations,
            opacity_logits,
            sh_degree,
            sh,
        })
    }

    /// A cloud from activated values with a view-independent colour baked into the DC term and
    /// all higher SH coefficients zero, at SH degree 3 (so 3DGS viewers, which expect 45
    /// `f_rest` values, load it). This is how avatars export a posed frame: world-space means,
    /// scales (> 0), rotations, opacities in (0, 1) and RGB in [0, 1].
    pub fn from_baked_colors(
        means: &[Vec3],
        scales: &[Vec3],
        rotations: &[Quat],
        opacities: &[f32],
        colors: &[[f32; 3]],
    ) -> Result<Self> {
        let n = means.len();
        for (what, len) in [
            ("scales", scales.len()),
            ("rotations", rotations.len()),
            ("opacities", opacities.len()),
            ("colours", colors.len()),
        ] {
            if len != n {
                return Err(Error::invalid(
                    format!("Gaussian {what}"),
                    format!("one per Gaussian ({n}), got {len}"),
                ));
            }
        }
        let mut log_scales = Vec::with_capacity(n);
        for (i, s) in scales.iter().enumerate() {
            if !(s.min_element() > 0.0 && s.is_finite()) {
                return Err(Error::invalid(
                    "Gaussian scales",
                    format!("finite values > 0, got {s} at Gaussian {i}"),
                ));
            }
            log_scales.push([s.x.ln(), s.y.ln(), s.z.ln()]);
        }
        let mut logits = Vec::with_capacity(n);
        for (i, &o) in opacities.iter().enumerate() {
            if !(o > 0.0 && o < 1.0) {
                return Err(Error::invalid(
                    "Gaussian opacities",
                    format!("values in (0, 1), got {o} at Gaussian {i}"),
                ));
            }
            logits.push(logit(o));
        }
        let degree = ShDegree::D3;
        let k = degree.num_coeffs();
        let mut sh = vec![0.0f32; n * k * 3];
        for (i, rgb) in colors.iter().enumerate() {
            sh[i * k * 3..i * k * 3 + 3].copy_from_slice(&rgb_to_dc(*rgb));
        }
        let rotations = rotations.iter().map(|q| [q.w, q.x, q.y, q.z]).collect();
        Self::new(
            means.iter().map(|m| m.to_array()).collect(),
            log_scales,
            rotations,
            logits,
            degree,
            sh,
        )
    }

    /// [`GaussianCloud::from_baked_colors`] from Burn tensors (detached and read to the host):
    /// `means [N,3]`, activated `scales [N,3]`, quaternions `(w, x, y, z) [N,4]` (normalised
    /// here), `opacities [N]` in (0, 1), `colors [N,3]` in [0, 1] — the layout the splat op takes.
    pub fn from_baked_tensors(
        means: burn::tensor::Tensor<2>,
        scales: burn::tensor::Tensor<2>,
        quats_wxyz: burn::tensor::Tensor<2>,
        opacities: burn::tensor::Tensor<1>,
        colors: burn::tensor::Tensor<2>,
    ) -> Result<Self> {
        fn host<const D: usize>(
            what: &str,
            t: burn::tensor::Tensor<D>,
            width: usize,
        ) -> Result<Vec<f32>> {
            let dims = t.dims();
            if dims.len() != if width == 0 { 1 } else { 2 } || (width > 0 && dims[1] != width) {
                return Err(Error::invalid(
                    format!("Gaussian {what}"),
                    format!(
                        "a tensor of shape [N{}], got {dims:?}",
                        if width > 0 {
                            format!(", {width}")
                        } else {
                            String::new()
                        }
                    ),
                ));
            }
            t.detach()
                .into_data()
                .try_into_vec_as::<f32>()
                .map_err(|e| {
                    Error::invalid(
                        format!("Gaussian {what}"),
                        format!("readable f32 data: {e:?}"),
                    )
                })
        }
        let m = host("means", means, 3)?;
        let s = host("scales", scales, 3)?;
        let q = host("rotations", quats_wxyz, 4)?;
        let o = host("opacities", opacities, 0)?;
        let c = host("colours", colors, 3)?;
        let v3 = |v: &[f32]| v.chunks_exact(3).map(Vec3::from_slice).collect::<Vec<_>>();
        let quats: Vec<Quat> = q
            .chunks_exact(4)
            .map(|q| Quat::from_xyzw(q[1], q[2], q[3], q[0]).normalize())
            .collect();
        let rgb: Vec<[f32; 3]> = c.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        Self::from_baked_colors(&v3(&m), &v3(&s), &quats, &o, &rgb)
    }

    /// Number of Gaussians.
    pub fn len(&self) -> usize {
        self.means.len()
    }

    pub fn is_empty(&self) -> bool {
        self.means.is_empty()
    }

    pub fn sh_degree(&self) -> ShDegree {
        self.sh_degree
    }

    pub fn means(&self) -> &[[f32; 3]] {
        &self.means
    }

    pub fn log_scales(&self) -> &[[f32; 3]] {
        &self.log_scales
    }

    /// Raw `(w, x, y, z)` quaternions, as stored.
    pub fn rotations(&self) -> &[[f32; 4]] {
        &self.rotations
    }

    pub fn opacity_logits(&self) -> &[f32] {
        &self.opacity_logits
    }

    /// All SH coefficients, `[N, K, 3]` row-major.
    pub fn sh(&self) -> &[f32] {
        &self.sh
    }

    /// The `K` RGB coefficients of Gaussian `i` (`[0]` = DC).
    pub fn sh_of(&self, i: usize) -> &[[f32; 3]] {
        let k = self.sh_degree.num_coeffs();
        let flat = &self.sh[i * k * 3..(i + 1) * k * 3];
        // [f32; 3] has the alignment of f32, so the flat slice reinterprets exactly.
        let (chunks, rest) = flat.as_chunks::<3>();
        debug_assert!(rest.is_empty());
        chunks
    }

    /// `exp(log_scale)` per Gaussian.
    pub fn scales(&self) -> Vec<[f32; 3]> {
        self.log_scales.iter().map(|s| s.map(f32::exp)).collect()
    }

    /// `sigmoid(logit)` per Gaussian.
    pub fn opacities(&self) -> Vec<f32> {
        self.opacity_logits.iter().map(|&x| sigmoid(x)).collect()
    }

    /// Unit `(w, x, y, z)` quaternions; a zero or non-finite quaternion stays as it is (zero) so
    /// that the rasterizer culls it instead of inventing an orientation.
    pub fn unit_rotations(&self) -> Vec<[f32; 4]> {
        self.rotations
            .iter()
            .map(|q| {
                let n = q.iter().map(|v| v * v).sum::<f32>().sqrt();
                if n.is_finite() && n > 0.0 {
                    q.map(|v| v / n)
                } else {
                    *q
                }
            })
            .collect()
    }

    /// The colour of every Gaussian seen from `eye` (world space): SH evaluated along
    /// `mean − eye`, `max(0, 0.5 + Σ c·Y)` (gsplat `rasterization`, `sh_degree` set).
    pub fn colors_from(&self, eye: Vec3) -> Vec<[f32; 3]> {
        use rayon::prelude::*;
        (0..self.len())
            .into_par_iter()
            .map(|i| {
                let dir = Vec3::from_array(self.means[i]) - eye;
                sh_to_rgb(self.sh_degree, self.sh_of(i), dir)
            })
            .collect()
    }

    /// Appends the Gaussians of `other` (same SH degree required).
    pub fn extend(&mut self, other: &GaussianCloud) -> Result<()> {
        if other.sh_degree != self.sh_degree {
            return Err(Error::invalid(
                "Gaussian cloud",
                format!(
                    "clouds must share an SH degree to merge, got {} and {}",
                    self.sh_degree.value(),
                    other.sh_degree.value()
                ),
            ));
        }
        self.means.extend_from_slice(&other.means);
        self.log_scales.extend_from_slice(&other.log_scales);
        self.rotations.extend_from_slice(&other.rotations);
        self.opacity_logits.extend_from_slice(&other.opacity_logits);
        self.sh.extend_from_slice(&other.sh);
        Ok(())
    }
}
