//! `pica capture …`: inspect a capture folder in the ActorsHQ layout.

use anyhow::Context;
use clap::{ArgGroup, Args, Subcommand};
use pica::capture::options::parse_camera_list;
use pica::capture::{CameraId, Capture, CaptureOptions, FrameRange, HeaderCheck, SplitSpec};
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum CaptureCommand {
    /// Open and validate a capture; print its cameras, frames, image sizes and train/test split.
    Info(InfoArgs),
}

/// Which capture to open, and how (shared by every command that reads a capture).
#[derive(Debug, Args)]
#[command(group(ArgGroup::new("split").args(["train_count", "train_cameras", "test_cameras", "siggraph_test"])))]
pub struct CaptureArgs {
    /// Capture folder: holds calibration.csv, rgbs/, masks/ (or an ActorsHQ sequence folder with
    /// 1x/ 2x/ 4x/ inside; pick one with --scale).
    pub dir: PathBuf,
    /// Image downscale factor (ActorsHQ 1, 2, 4); default: the folder's own (4x/ → 4), else 1.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub scale: Option<u32>,
    /// Cameras to read, comma-separated names or 0-based calibration indices (Cam001,Cam007 or 0,6).
    #[arg(long, value_parser = parse_cameras)]
    pub cameras: Option<Vec<CameraId>>,
    /// Frame numbers start:end[:step] (end exclusive; 15:215, ::2, 100).
    #[arg(long, default_value = ":", value_parser = parse_frames)]
    pub frames: FrameRange,
    /// Pick this many evenly distributed training cameras (farthest-point on view directions);
    /// the rest test.
    #[arg(long)]
    pub train_count: Option<usize>,
    /// Training cameras (names or indices); the rest test.
    #[arg(long, value_parser = parse_cameras)]
    pub train_cameras: Option<Vec<CameraId>>,
    /// Test cameras (names or indices); the rest train.
    #[arg(long, value_parser = parse_cameras)]
    pub test_cameras: Option<Vec<CameraId>>,
    /// The official ActorsHQ siggraph_test cameras test; the rest train.
    #[arg(long)]
    pub siggraph_test: bool,
    /// Read every image header on open and decode every image fully (default: the headers of
    /// the first and last frame of each camera).
    #[arg(long)]
    pub check_all: bool,
}

fn parse_cameras(s: &str) -> Result<Vec<CameraId>, String> {
    parse_camera_list(s).map_err(|e| e.to_string())
}

fn parse_frames(s: &str) -> Result<FrameRange, String> {
    s.parse().map_err(|e: pica::Error| e.to_string())
}

impl CaptureArgs {
    pub fn options(&self) -> CaptureOptions {
        let split = if let Some(n) = self.train_count {
            SplitSpec::EvenTrain(n)
        } else if let Some(t) = &self.train_cameras {
            SplitSpec::TrainCameras(t.clone())
        } else if let Some(t) = &self.test_cameras {
            SplitSpec::TestCameras(t.clone())
        } else if self.siggraph_test {
            SplitSpec::SiggraphTest
        } else {
            SplitSpec::AllTrain
        };
        CaptureOptions {
            scale: self.scale,
            cameras: self.cameras.clone(),
            frames: self.frames,
            split,
            header_check: if self.check_all {
                HeaderCheck::All
            } else {
                HeaderCheck::Sample
            },
        }
    }

    pub fn open(&self) -> anyhow::Result<Capture> {
        Capture::open(&self.dir, &self.options())
            .with_context(|| format!("opening capture {}", self.dir.display()))
    }
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    #[command(flatten)]
    pub capture: CaptureArgs,
}

pub fn run(cmd: CaptureCommand) -> anyhow::Result<()> {
    match cmd {
        CaptureCommand::Info(args) => info(&args),
    }
}

/// Frame numbers as compact runs: `0..=199`, `0..=398 step 2`, or a list.
fn describe_frames(frames: &[u32]) -> String {
    if frames.len() == 1 {
        return frames[0].to_string();
    }
    let step = frames[1] - frames[0];
    if frames.windows(2).all(|w| w[1] - w[0] == step) {
        let (a, b) = (frames[0], frames[frames.len() - 1]);
        if step == 1 {
            format!("{a}..={b}")
        } else {
            format!("{a}..={b} step {step}")
        }
    } else {
        let list: Vec<String> = frames.iter().map(u32::to_string).collect();
        list.join(",")
    }
}

fn info(args: &InfoArgs) -> anyhow::Result<()> {
    let cap = args.capture.open()?;
    if args.capture.check_all {
        let all: Vec<usize> = (0..cap.cameras().len()).collect();
        let views = cap.views_of(&all);
        let bar = if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
            pica::train::progress::bar(views.len() as u64, "decode ")
        } else {
            indicatif::ProgressBar::hidden()
        };
        cap.decode_views(&views, || bar.inc(1))
            .with_context(|| format!("decoding every image of {}", cap.root().display()))?;
        bar.finish_and_clear();
    }
    println!("capture   {}", cap.root().display());
    println!("scale     {}x", cap.scale());
    println!(
        "frames    {} ({})",
        cap.frames().len(),
        describe_frames(cap.frames())
    );
    println!(
        "cameras   {} selected of {} in calibration.csv",
        cap.cameras().len(),
        cap.calibration().len()
    );
    println!("views     {}", cap.view_count());
    println!(
        "cloth     {}",
        if cap.has_cloth_masks() {
            "cloth_masks/ present"
        } else {
            "no cloth masks"
        }
    );
    match cap.body() {
        Some(b) => println!(
            "body      {} ({} frames of SMPL-X parameters)",
            b.source().display(),
            b.frame_count()
        ),
        None => println!("body      no smpl_params.npz"),
    }
    let split = cap.split();
    println!(
        "split     {} train, {} test",
        split.train.len(),
        split.test.len()
    );
    println!();
    println!(
        "{:<10} {:>5} {:>11} {:<9} {:<5} {:>4} {:>28}",
        "camera", "index", "size", "layout", "split", "ext", "centre (m)"
    );
    for (i, c) in cap.cameras().iter().enumerate() {
        let role = if split.train.binary_search(&i).is_ok() {
            "train"
        } else {
            "test"
        };
        let centre = c.camera.center();
        println!(
            "{:<10} {:>5} {:>11} {:<9} {:<5} {:>4} {:>28}",
            c.name,
            c.calibration_index,
            format!("{}x{}", c.camera.width, c.camera.height),
            if c.is_portrait() {
                "portrait"
            } else {
                "landscape"
            },
            role,
            c.rgb_extension,
            format!("({:.3}, {:.3}, {:.3})", centre.x, centre.y, centre.z)
        );
    }
    Ok(())
}
