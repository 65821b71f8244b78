//! The loss landscape around the optimum over the two directions the identifiability
//! argument is about: the overall scale `c` of (density, μ, λ) — which inertia, gravity and
//! stretching share — and the bending stiffness k. Away from contact `E(x; cρ) = c E(x; ρ)`
//! leaves the minimiser unchanged, so the loss is constant along `k ∝ c`: a diagonal valley,
//! which contact (not scaled by ρ) closes only weakly.

use super::optimise::{log_of, material_of};
use super::teacher::OneStepData;
use crate::Result;
use crate::cloth::Material;
use image::{Rgb, RgbImage};
use indicatif::ProgressBar;
use serde::Serialize;

/// RMS one-step error on a grid of `log10 c` × `log10 k / k*` offsets.
#[derive(Debug, Clone, Serialize)]
pub struct Landscape {
    /// Offsets of `log10 c` (density, μ, λ scaled together) from the optimum.
    pub scale_decades: Vec<f64>,
    /// Offsets of `log10 k` from the optimum.
    pub bending_decades: Vec<f64>,
    /// `rms[i][j]` at `(scale_decades[i], bending_decades[j])`, m.
    pub rms: Vec<Vec<f64>>,
    /// The scored frames.
    pub steps: Vec<usize>,
}

/// Evaluates the landscape around `optimum` on `size × size` points, `decades` either side.
pub fn landscape(
    data: &OneStepData,
    optimum: &Material,
    size: usize,
    decades: f64,
    steps: &[usize],
    bar: &ProgressBar,
) -> Result<Landscape> {
    let offsets: Vec<f64> = (0..size)
        .map(|i| -decades + 2.0 * decades * i as f64 / (size - 1) as f64)
        .collect();
    let base = log_of(optimum);
    let ln10 = std::f64::consts::LN_10;
    let mut rms = vec![vec![0.0; size]; size];
    for (i, &c) in offsets.iter().enumerate() {
        for (j, &k) in offsets.iter().enumerate() {
            let mut log = base;
            for v in &mut log[..3] {
                *v += c * ln10;
            }
            log[3] += k * ln10;
            let m = material_of(&log)?;
            rms[i][j] = data.evaluate(&m, Some(steps), false)?.rms();
            bar.inc(1);
        }
    }
    Ok(Landscape {
        scale_decades: offsets.clone(),
        bending_decades: offsets,
        rms,
        steps: steps.to_vec(),
    })
}

/// A colour map from dark blue (low) through green to yellow (high).
fn colour(t: f64) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let stops = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let x = t * (stops.len() - 1) as f64;
    let i = (x.floor() as usize).min(stops.len() - 2);
    let f = x - i as f64;
    std::array::from_fn(|c| (stops[i][c] * (1.0 - f) + stops[i + 1][c] * f) as u8)
}

impl Landscape {
    /// A heat map of `log rms`: scale `c` along x (left to right), bending along y (bottom to
    /// top), one `cell`-pixel square per point; white cross at the optimum (the centre), and
    /// a red cross at `reference` (the sequence's own material) when it lies in the window.
    pub fn image(&self, cell: u32, optimum: &Material, reference: Option<&Material>) -> RgbImage {
        let n = self.rms.len() as u32;
        let mut img = RgbImage::new(n * cell, n * cell);
        let logs: Vec<f64> = self
            .rms
            .iter()
            .flatten()
            .map(|v| v.max(1e-15).ln())
            .collect();
        let (lo, hi) = logs
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(*v), b.max(*v)));
        let span = (hi - lo).max(1e-12);
        for i in 0..n {
            for j in 0..n {
                let t = (self.rms[i as usize][j as usize].max(1e-15).ln() - lo) / span;
                let c = colour(t);
                for dx in 0..cell {
                    for dy in 0..cell {
                        img.put_pixel(i * cell + dx, (n - 1 - j) * cell + dy, Rgb(c));
                    }
                }
            }
        }
        let half = self.scale_decades.last().copied().unwrap_or(1.0);
        let size = (n * cell) as f64;
        let mut cross = |x: f64, y: f64, c: [u8; 3]| {
            // (x, y) in decades from the centre; y up.
            let px = ((x / half + 1.0) * 0.5 * size) as i64;
            let py = ((1.0 - (y / half + 1.0) * 0.5) * size) as i64;
            for d in -6i64..=6 {
                for (u, v) in [(px + d, py), (px, py + d)] {
                    if u >= 0 && v >= 0 && (u as u32) < n * cell && (v as u32) < n * cell {
                        img.put_pixel(u as u32, v as u32, Rgb(c));
                    }
                }
            }
        };
        cross(0.0, 0.0, [255, 255, 255]);
        if let Some(r) = reference {
            let o = optimum.to_array();
            let r = r.to_array();
            let x = ((r[0] / o[0]) as f64).log10();
            let y = ((r[3] / o[3]) as f64).log10();
            if x.abs() <= half && y.abs() <= half {
                cross(x, y, [255, 40, 40]);
            }
        }
        img
    }
}
