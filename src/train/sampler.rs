//! Which (frame, camera) a training iteration uses: a pure function of the seed and the
//! iteration number, so a resumed run draws exactly the samples the uninterrupted run would.

/// One training sample: a frame position (into the capture's selected frames, = avatar frame
/// `t`) and a camera position (into [`crate::capture::Capture::cameras`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sample {
    pub frame: usize,
    pub camera: usize,
}

/// Uniform random (frame, training camera) pairs.
#[derive(Debug, Clone)]
pub struct ViewSampler {
    seed: u64,
    frames: usize,
    cameras: Vec<usize>,
}

/// SplitMix64 (Steele et al. 2014): a statistically strong 64-bit mix of a counter.
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl ViewSampler {
    /// `frames` ≥ 1 training frames and a non-empty list of training cameras.
    pub fn new(seed: u64, frames: usize, cameras: Vec<usize>) -> crate::Result<Self> {
        if frames == 0 || cameras.is_empty() {
            return Err(crate::Error::invalid(
                "training views",
                format!(
                    "at least one frame and one training camera, got {frames} frames and {} cameras",
                    cameras.len()
                ),
            ));
        }
        Ok(Self {
            seed,
            frames,
            cameras,
        })
    }

    /// The sample of iteration `it` (0-based).
    pub fn sample(&self, it: usize) -> Sample {
        let h = splitmix64(self.seed ^ splitmix64(it as u64));
        let n = (self.frames * self.cameras.len()) as u64;
        // Multiply-shift maps the hash uniformly onto 0..n without modulo bias worth noting.
        let k = ((h as u128 * n as u128) >> 64) as usize;
        Sample {
            frame: k / self.cameras.len(),
            camera: self.cameras[k % self.cameras.len()],
        }
    }
}
