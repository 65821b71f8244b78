//! Held-out evaluation (PICA §4.2 protocol): render training frames from test cameras (novel
//! views) — or a held-out motion (novel poses) — and score them with PSNR, SSIM and LPIPS under
//! the 3DGS or the ActorsHQ protocol, plus the clothing-label IoU against the cloth masks.

use super::config::{EvalSection, Protocol};
use crate::avatar::{Avatar, AvatarRender};
use crate::capture::{Capture, View};
use crate::metrics;
use crate::metrics::Lpips;
use crate::{Error, Result};
use burn::tensor::{Tensor, TensorData};
use ndarray::{Array2, Array3};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};
use std::path::Path;

/// Scores of one rendered view.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ViewScore {
    pub frame: u32,
    pub camera: String,
    pub psnr: f64,
    pub ssim: f64,
    pub lpips: Option<f64>,
    /// IoU of (rendered label > ½) and (cloth mask > ½), when the capture has cloth masks.
    pub label_iou: Option<f64>,
}

/// Means over the scored views.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct MeanScores {
    pub psnr: f64,
    pub ssim: f64,
    pub lpips: Option<f64>,
    pub label_iou: Option<f64>,
}

/// An evaluation: the protocol, every view's scores and their means.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalSummary {
    pub protocol: Protocol,
    pub views: Vec<ViewScore>,
    pub mean: MeanScores,
}

impl EvalSummary {
    /// A flat JSON record of the means (for `eval.jsonl`).
    pub fn record(&self) -> Map<String, Value> {
        let mut m = Map::new();
        m.insert("views".into(), json!(self.views.len()));
        m.insert("psnr".into(), json!(self.mean.psnr));
        m.insert("ssim".into(), json!(self.mean.ssim));
        if let Some(l) = self.mean.lpips {
            m.insert("lpips".into(), json!(l));
        }
        if let Some(l) = self.mean.label_iou {
            m.insert("label_iou".into(), json!(l));
        }
        m
    }

    /// The summary of `views`: their scores and means (optional means over the views that have them).
    pub fn from_views(protocol: Protocol, views: Vec<ViewScore>) -> Self {
        let n = views.len().max(1) as f64;
        let opt_mean = |f: &dyn Fn(&ViewScore) -> Option<f64>| {
            let v: Vec<f64> = views.iter().filter_map(f).collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        let mean = MeanScores {
            psnr: views.iter().map(|v| v.psnr).sum::<f64>() / n,
            ssim: views.iter().map(|v| v.ssim).sum::<f64>() / n,
            lpips: opt_mean(&|v| v.lpips),
            label_iou: opt_mean(&|v| v.label_iou),
        };
        EvalSummary {
            protocol,
            views,
            mean,
        }
    }
}

/// An `[H, W, 3]` tensor as an array.
pub fn tensor_image(t: Tensor<3>) -> Result<Array3<f32>> {
    let [h, w, c] = t.dims();
    let data = t
        .into_data()
        .try_into_vec::<f32>()
        .map_err(|e| Error::invalid("rendered image", format!("{e:?}")))?;
    Array3::from_shape_vec((h, w, c), data)
        .map_err(|e| Error::invalid("rendered image", e.to_string()))
}

/// An `[H, W]` tensor as an array.
pub fn tensor_plane(t: Tensor<2>) -> Result<Array2<f32>> {
    let [h, w] = t.dims();
    let data = t
        .into_data()
        .try_into_vec::<f32>()
        .map_err(|e| Error::invalid("rendered plane", format!("{e:?}")))?;
    Array2::from_shape_vec((h, w), data)
        .map_err(|e| Error::invalid("rendered plane", e.to_string()))
}

fn array_tensor(a: &Array3<f32>, device: &burn::tensor::Device) -> Tensor<3> {
    let (h, w, c) = a.dim();
    Tensor::from_data(
        TensorData::new(a.iter().copied().collect::<Vec<_>>(), [h, w, c]),
        device,
    )
}

/// IoU of two thresholded masks (1 when both are empty).
pub fn mask_iou(a: &Array2<f32>, b: &Array2<f32>) -> f64 {
    let (mut inter, mut union) = (0usize, 0usize);
    for (&x, &y) in a.iter().zip(b.iter()) {
        let (x, y) = (x > 0.5, y > 0.5);
        inter += (x && y) as usize;
        union += (x || y) as usize;
    }
    if union == 0 {
        1.0
    } else {
        inter as f64 / union as f64
    }
}

/// The cloth mask a view's label is scored against: the view's, when the avatar renders a
/// clothing label (a single-layer avatar has none, so it gets no IoU).
pub fn scored_cloth_mask<'a>(avatar: &Avatar, view: &'a View) -> Option<&'a Array2<f32>> {
    view.cloth_mask
        .as_ref()
        .filter(|_| avatar.is_double_layer())
}

/// Scores one rendered view against its ground truth under `protocol`.
pub fn score_view(
    render: AvatarRender,
    gt: &Array3<f32>,
    mask: &Array2<f32>,
    cloth_mask: Option<&Array2<f32>>,
    protocol: Protocol,
    lpips: Option<&Lpips>,
) -> Result<(ViewScore, Array3<f32>, Array2<f32>)> {
    let device = render.rgb.device();
    let pred = tensor_image(render.rgb.clone())?;
    let label = tensor_plane(render.label)?;
    let gt_t = array_tensor(gt, &device);
    let (psnr, ssim, lp) = match protocol {
        Protocol::Gs3d => {
            let psnr = metrics::psnr(render.rgb.clone(), gt_t.clone())?.into_scalar::<f32>() as f64;
            let ssim = metrics::ssim(render.rgb.clone(), gt_t.clone())?.into_scalar::<f32>() as f64;
            let lp = match lpips {
                Some(l) => Some(l.forward(render.rgb, gt_t)?.into_scalar::<f32>() as f64),
                None => None,
            };
            (psnr, ssim, lp)
        }
        Protocol::Actorshq => {
            let (h, w) = mask.dim();
            let mask_t = Tensor::<2>::from_data(
                TensorData::new(mask.iter().copied().collect::<Vec<_>>(), [h, w]),
                &device,
            );
            let s = metrics::actorshq_scores(render.rgb, gt_t, mask_t, lpips)?;
            (s.psnr, s.ssim, s.lpips)
        }
    };
    let score = ViewScore {
        frame: 0,
        camera: String::new(),
        psnr,
        ssim,
        lpips: lp,
        label_iou: cloth_mask.map(|c| mask_iou(&label, c)),
    };
    Ok((score, pred, label))
}

/// Renders and scores `views` (frame position, camera position) of `capture` at training frames.
/// With `images`, writes `ground truth | render | error` PNGs for up to `config.images` views.
pub fn evaluate_views(
    avatar: &Avatar,
    capture: &Capture,
    views: &[(usize, usize)],
    config: &EvalSection,
    background: [f32; 3],
    lpips: Option<&Lpips>,
    images: Option<&Path>,
) -> Result<EvalSummary> {
    let mut scores = Vec::with_capacity(views.len());
    for (i, &(f, c)) in views.iter().enumerate() {
        let view = capture.view(f, c)?;
        let r = avatar.render(f, &view.camera, background, 1.0)?;
        let cloth_mask = scored_cloth_mask(avatar, &view);
        let (mut s, pred, label) = score_view(
            r,
            &view.image,
            &view.mask,
            cloth_mask,
            config.protocol,
            lpips,
        )?;
        s.frame = view.frame;
        s.camera = view.camera_name.clone();
        if let Some(dir) = images
            && i < config.images
        {
            let path = dir.join(format!("{}_{:06}.png", view.camera_name, view.frame));
            write_view_panels(&path, &view.image, &pred, &label, cloth_mask)?;
        }
        scores.push(s);
    }
    Ok(EvalSummary::from_views(config.protocol, scores))
}

/// Writes `ground truth | render | error` and, when the view has a cloth mask, a fourth panel
/// comparing the thresholded clothing label with it ([`label_comparison_image`]).
pub fn write_view_panels(
    path: &Path,
    gt: &Array3<f32>,
    pred: &Array3<f32>,
    label: &Array2<f32>,
    cloth_mask: Option<&Array2<f32>>,
) -> Result<()> {
    let err = error_image(pred, gt);
    match cloth_mask {
        Some(c) => {
            let cmp = label_comparison_image(label, c);
            write_side_by_side(path, &[gt, pred, &err, &cmp])
        }
        None => write_side_by_side(path, &[gt, pred, &err]),
    }
}

/// The clothing label (> ½) against the cloth mask (> ½), pixel by pixel: both white, label only
/// (false positive) red, mask only (false negative) blue, neither black — the pixels behind
/// [`mask_iou`].
pub fn label_comparison_image(label: &Array2<f32>, cloth_mask: &Array2<f32>) -> Array3<f32> {
    let (h, w) = cloth_mask.dim();
    Array3::from_shape_fn((h, w, 3), |(y, x, k)| {
        let (p, g) = (label[[y, x]] > 0.5, cloth_mask[[y, x]] > 0.5);
        let rgb = match (p, g) {
            (true, true) => [1.0, 1.0, 1.0],
            (true, false) => [1.0, 0.0, 0.0],
            (false, true) => [0.0, 0.3, 1.0],
            (false, false) => [0.0, 0.0, 0.0],
        };
        rgb[k]
    })
}

/// `|pred − gt|` averaged over channels, ×4, as a grey image.
pub fn error_image(pred: &Array3<f32>, gt: &Array3<f32>) -> Array3<f32> {
    let (h, w, _) = gt.dim();
    Array3::from_shape_fn((h, w, 3), |(y, x, _)| {
        let e: f32 = (0..3)
            .map(|k| (pred[[y, x, k]] - gt[[y, x, k]]).abs())
            .sum::<f32>()
            / 3.0;
        (4.0 * e).min(1.0)
    })
}

/// Writes images of equal height side by side as one PNG (atomically).
pub fn write_side_by_side(path: &Path, images: &[&Array3<f32>]) -> Result<()> {
    let h = images.first().map(|i| i.dim().0).unwrap_or(0);
    if images.iter().any(|i| i.dim().0 != h || i.dim().2 != 3) {
        return Err(Error::invalid(
            "side-by-side images",
            "RGB images of equal height",
        ));
    }
    let w: usize = images.iter().map(|i| i.dim().1).sum();
    let mut img = image::RgbImage::new(w as u32, h as u32);
    let mut x0 = 0;
    for im in images {
        let (_, wi, _) = im.dim();
        for y in 0..h {
            for x in 0..wi {
                let px = [0, 1, 2].map(|k| crate::export::png::to_u8(im[[y, x, k]]));
                img.put_pixel((x0 + x) as u32, y as u32, image::Rgb(px));
            }
        }
        x0 += wi;
    }
    let mut bytes = Vec::new();
    image::DynamicImage::ImageRgb8(img)
        .write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .map_err(|e| Error::invalid("PNG encoding", e.to_string()))?;
    crate::io::write_atomic(path, &bytes)
}
