//! Reading converted LPIPS weights (`scripts/convert_lpips.py`) from an `.npz` file.
//!
//! Arrays: `net` (text "alex" | "vgg16"), `storage` (text "float32" | "float16"; float16 trunk
//! arrays hold IEEE half bits as uint16), `trunk.{i}.weight [out, in, k, k]`, `trunk.{i}.bias
//! [out]`, `lin.{k}.weight [C_k]` (float32).

use super::layout::{self, Stage};
use crate::io::npz::NpzArchive;
use crate::{Error, Result};
use ndarray::ArrayD;

/// Which trunk a weight file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LpipsNet {
    /// AlexNet (LPIPS's default; ActorsHQ's official metric).
    Alex,
    /// VGG16 (3DGS `metrics.py`, Animatable Gaussians).
    Vgg16,
}

impl LpipsNet {
    /// The name stored in the weight file's `net` array.
    pub fn name(self) -> &'static str {
        match self {
            LpipsNet::Alex => "alex",
            LpipsNet::Vgg16 => "vgg16",
        }
    }

    /// The trunk's layer layout.
    pub fn layout(self) -> &'static [Stage] {
        match self {
            LpipsNet::Alex => layout::ALEX,
            LpipsNet::Vgg16 => layout::VGG16,
        }
    }
}

/// One trunk convolution's host weights.
pub(super) struct ConvWeights {
    pub weight: ArrayD<f32>,
    pub bias: ArrayD<f32>,
    pub kernel: usize,
    pub stride: usize,
    pub padding: usize,
}

/// All host weights of a file, validated against the net's layout.
pub(super) struct LpipsWeights {
    pub net: LpipsNet,
    pub convs: Vec<ConvWeights>,
    /// The 1×1 `lin` heads, one per tap, `[C_k]`.
    pub lins: Vec<ArrayD<f32>>,
}

enum Storage {
    F32,
    F16,
}

fn read_trunk_array(npz: &mut NpzArchive, name: &str, storage: &Storage) -> Result<ArrayD<f32>> {
    match storage {
        Storage::F32 => npz.f32(name),
        Storage::F16 => {
            let bits = npz.i64(name)?;
            if let Some(v) = bits.iter().find(|&&v| !(0..=u16::MAX as i64).contains(&v)) {
                return Err(Error::format(
                    npz.path(),
                    name,
                    format!("float16 bit patterns stored as uint16 (found {v})"),
                ));
            }
            let values = bits.mapv(|v| half::f16::from_bits(v as u16).to_f32());
            if values.iter().any(|v| !v.is_finite()) {
                return Err(Error::format(npz.path(), name, "finite float16 values"));
            }
            Ok(values)
        }
    }
}

impl LpipsWeights {
    pub fn read(path: &std::path::Path) -> Result<Self> {
        let mut npz = NpzArchive::open(path)?;
        let net = match npz.text("net")?.as_str() {
            "alex" => LpipsNet::Alex,
            "vgg16" => LpipsNet::Vgg16,
            other => {
                return Err(Error::format(
                    path,
                    "net",
                    format!("\"alex\" or \"vgg16\", found {other:?}"),
                ));
            }
        };
        let storage = match npz.text("storage")?.as_str() {
            "float32" => Storage::F32,
            "float16" => Storage::F16,
            other => {
                return Err(Error::format(
                    path,
                    "storage",
                    format!("\"float32\" or \"float16\", found {other:?}"),
                ));
            }
        };
        let mut convs = Vec::new();
        let mut tap_widths = Vec::new();
        let mut channels = 3usize;
        for stage in net.layout() {
            match *stage {
                Stage::Conv {
                    kernel,
                    stride,
                    padding,
                } => {
                    let i = convs.len();
                    let wname = format!("trunk.{i}.weight");
                    let bname = format!("trunk.{i}.bias");
                    let weight = read_trunk_array(&mut npz, &wname, &storage)?;
                    npz.check_shape(
                        &wname,
                        &weight,
                        &[None, Some(channels), Some(kernel), Some(kernel)],
                    )?;
                    let out = weight.shape()[0];
                    let bias = read_trunk_array(&mut npz, &bname, &storage)?;
                    npz.check_shape(&bname, &bias, &[Some(out)])?;
                    channels = out;
                    convs.push(ConvWeights {
                        weight,
                        bias,
                        kernel,
                        stride,
                        padding,
                    });
                }
                Stage::Tap => tap_widths.push(channels),
                Stage::Pool { .. } => {}
            }
        }
        let extra = format!("trunk.{}.weight", convs.len());
        if npz.has(&extra) {
            return Err(Error::format(
                path,
                extra,
                format!(
                    "no such array: a {} trunk has {} convolutions",
                    net.name(),
                    convs.len()
                ),
            ));
        }
        let mut lins = Vec::new();
        for (k, width) in tap_widths.into_iter().enumerate() {
            let name = format!("lin.{k}.weight");
            let lin = npz.f32(&name)?;
            npz.check_shape(&name, &lin, &[Some(width)])?;
            lins.push(lin);
        }
        Ok(Self { net, convs, lins })
    }
}
