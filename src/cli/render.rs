//! `pica render`: a standard 3DGS `.ply` seen from an ActorsHQ calibration camera or a look-at
//! camera, written as an 8-bit PNG.

use anyhow::{Context, bail};
use burn::tensor::{Device, Tensor, TensorData};
use clap::{ArgGroup, Args};
use glam::Vec3;
use indicatif::{ProgressBar, ProgressStyle};
use pica::capture::{Calibration, Camera};
use pica::export::{GaussianCloud, read_gaussian_ply, write_png_rgb};
use pica::splat::{Gaussians, RenderOptions};
use std::path::PathBuf;
use std::time::Instant;

/// Render a 3DGS .ply to a PNG.
///
/// From a calibration camera: `--calibration calibration.csv --camera Cam001 [--scale 4]`;
/// from a look-at camera: `--eye x,y,z --target x,y,z [--up 0,1,0] [--fov 45] [--width 512]
/// [--height 512]`.
#[derive(Debug, Args)]
#[command(group(ArgGroup::new("view").required(true).args(["calibration", "eye"])))]
pub struct RenderArgs {
    /// Gaussians in the standard 3DGS .ply layout (SH degree 0–3).
    #[arg(long)]
    ply: PathBuf,
    /// Output PNG (8-bit RGB, the camera's width × height).
    #[arg(long)]
    out: PathBuf,
    /// ActorsHQ-convention calibration.csv (camera-to-world axis-angle, normalised intrinsics).
    #[arg(long, requires = "camera", conflicts_with = "eye")]
    calibration: Option<PathBuf>,
    /// Camera name in the calibration file (e.g. Cam001).
    #[arg(long, requires = "calibration")]
    camera: Option<String>,
    /// Render at 1/scale of the calibration's image size (ActorsHQ 2x/4x).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=64), requires = "calibration")]
    scale: u32,
    /// Look-at camera position, world units: x,y,z.
    #[arg(long, value_parser = parse_vec3, requires = "target")]
    eye: Option<Vec3>,
    /// Point the look-at camera aims at: x,y,z.
    #[arg(long, value_parser = parse_vec3, requires = "eye")]
    target: Option<Vec3>,
    /// World direction that appears upward in the image.
    #[arg(long, value_parser = parse_vec3, default_value = "0,1,0", requires = "eye")]
    up: Vec3,
    /// Vertical field of view of the look-at camera, degrees.
    #[arg(long, default_value_t = 45.0, requires = "eye")]
    fov: f32,
    /// Look-at image width in pixels.
    #[arg(long, default_value_t = 512, value_parser = clap::value_parser!(u32).range(1..=16384), requires = "eye")]
    width: u32,
    /// Look-at image height in pixels.
    #[arg(long, default_value_t = 512, value_parser = clap::value_parser!(u32).range(1..=16384), requires = "eye")]
    height: u32,
    /// Background colour r,g,b in [0, 1].
    #[arg(long, value_parser = parse_vec3, default_value = "0,0,0")]
    background: Vec3,
}

/// Parses `x,y,z` into a vector of three finite numbers.
fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("three comma-separated numbers x,y,z, got `{s}`"));
    }
    let mut v = [0.0f32; 3];
    for (slot, p) in v.iter_mut().zip(&parts) {
        *slot = p
            .parse::<f32>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("a finite number, got `{p}` in `{s}`"))?;
    }
    Ok(Vec3::from_array(v))
}

impl RenderArgs {
    /// The camera the arguments describe.
    fn camera(&self) -> anyhow::Result<(String, Camera)> {
        if let (Some(path), Some(name)) = (&self.calibration, &self.camera) {
            let cal = Calibration::read(path)
                .with_context(|| format!("reading calibration {}", path.display()))?;
            let cam = cal
                .camera(name, self.scale)
                .with_context(|| format!("camera {name} of {}", path.display()))?;
            return Ok((format!("{name} (1/{} scale)", self.scale), cam));
        }
        if let (Some(eye), Some(target)) = (self.eye, self.target) {
            if !(self.fov > 0.0 && self.fov < 180.0) {
                bail!(
                    "--fov: an angle in degrees between 0 and 180, got {}",
                    self.fov
                );
            }
            let cam = Camera::look_at(
                eye,
                target,
                self.up,
                self.fov.to_radians(),
                self.width,
                self.height,
            )
            .context("look-at camera")?;
            return Ok((format!("look-at from {eye} to {target}"), cam));
        }
        bail!("give either --calibration FILE --camera NAME or --eye x,y,z --target x,y,z")
    }
}

/// The splat op's inputs for `cloud` seen from `camera`: activated scales, opacities and unit
/// quaternions; colours from the SH evaluated along each Gaussian's view direction.
fn splat_inputs(cloud: &GaussianCloud, camera: &Camera, device: &Device) -> Gaussians {
    let n = cloud.len();
    let flat3 = |v: Vec<[f32; 3]>| v.into_iter().flatten().collect::<Vec<f32>>();
    let tensor2 =
        |v: Vec<f32>, w: usize| Tensor::<2>::from_data(TensorData::new(v, [n, w]), device);
    Gaussians {
        means: tensor2(flat3(cloud.means().to_vec()), 3),
        quats: tensor2(cloud.unit_rotations().into_iter().flatten().collect(), 4),
        scales: tensor2(flat3(cloud.scales()), 3),
        opacities: Tensor::<1>::from_data(TensorData::new(cloud.opacities(), [n]), device),
        features: tensor2(flat3(cloud.colors_from(camera.center())), 3),
    }
}

/// Renders `cloud` from `camera` over `background`; returns `[H, W, 3]` linear RGB and the
/// number of tile intersections.
pub fn render_cloud(
    cloud: &GaussianCloud,
    camera: &Camera,
    background: Vec3,
) -> anyhow::Result<(Vec<f32>, usize)> {
    let device = pica::backend::device(pica::config::BackendKind::Ndarray)?;
    let gaussians = splat_inputs(cloud, camera, &device);
    let bg = Tensor::<1>::from_data(
        TensorData::new(background.to_array().to_vec(), [3]),
        &device,
    );
    let out = pica::splat::render(&gaussians, camera, bg, RenderOptions::default())
        .context("rasterizing")?;
    let pixels = out
        .features
        .into_data()
        .try_into_vec_as::<f32>()
        .map_err(|e| anyhow::anyhow!("reading the rendered image: {e:?}"))?;
    Ok((pixels, out.num_intersections))
}

pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    if !(args.background.min_element() >= 0.0 && args.background.max_element() <= 1.0) {
        bail!("--background: r,g,b in [0, 1], got {}", args.background);
    }
    let (camera_name, camera) = args.camera()?;
    let spinner = ProgressBar::new_spinner().with_style(
        ProgressStyle::with_template("{spinner} {msg} [{elapsed}]")
            .expect("static progress template"),
    );
    spinner.enable_steady_tick(std::time::Duration::from_millis(120));
    spinner.set_message(format!("reading {}", args.ply.display()));
    let cloud = read_gaussian_ply(&args.ply)
        .with_context(|| format!("reading Gaussians {}", args.ply.display()))?;
    spinner.set_message(format!(
        "rasterizing {} Gaussians at {}x{}",
        cloud.len(),
        camera.width,
        camera.height
    ));
    let start = Instant::now();
    let (pixels, intersections) = render_cloud(&cloud, &camera, args.background)?;
    let render_time = start.elapsed();
    spinner.set_message(format!("writing {}", args.out.display()));
    write_png_rgb(&args.out, camera.width, camera.height, &pixels)
        .with_context(|| format!("writing {}", args.out.display()))?;
    spinner.finish_and_clear();
    println!(
        "gaussians     {} (SH degree {})",
        cloud.len(),
        cloud.sh_degree().value()
    );
    println!(
        "camera        {camera_name}, {}x{}",
        camera.width, camera.height
    );
    println!("intersections {intersections}");
    println!("render        {:.1} ms", render_time.as_secs_f64() * 1e3);
    println!("wrote         {}", args.out.display());
    Ok(())
}
