//! One frame of physics-driven animation (PICA §3.4, issue #15), per stage: the body's pose
//! (body model, non-rigid MLPs at the mean latent, LBS), one cloth frame against that body (the
//! implicit solver with `pica animate`'s settings, [`animation_solver`]: 4 implicit steps per
//! frame; one cloth-GNN step; or none for LBS clothing), and the render: the pose again
//! for the render's layers with the driven clothing placed, Gaussians from the meshes, the
//! colour MLP, the rasterizer. PICA reports 12 frames per second on an A100.
//!
//! `cargo bench --bench animate -- [RUN] [--frames N] [--sizes 256,512] [--drivers lbs,solver,gnn]
//! [--gnn MODEL] [--motion KIND]`
//!
//! With a trained run (`pica train --out RUN`) its avatar and body model are used; without one,
//! an untrained avatar at the demo's scale (the shipped demo body, the skirt template, the demo
//! config's avatar settings), which renders the same number of Gaussians in the same time.
//! Frame 0 (the driver's start) is not timed; the remaining frames are averaged.

#![allow(deprecated)] // Device::ndarray()

use burn::tensor::Device;
use glam::Vec3;
use ndarray::{Array2, Array3};
use pica::animate::{
    AnimatedFrame, ClothDrive, ClothMode, animate, animation_solver, output::orbit_camera,
};
use pica::avatar::{Avatar, AvatarInit, RenderTimings};
use pica::body::{BodyModel, BodySequence};
use pica::cloth::Material;
use pica::geometry::read_obj;
use pica::synth::motion::{MotionKind, MotionSpec, generate};
use pica::train::TrainConfig;
use std::path::{Path, PathBuf};
use std::time::Instant;

struct Args {
    run: Option<PathBuf>,
    frames: usize,
    sizes: Vec<u32>,
    drivers: Vec<ClothMode>,
    gnn: PathBuf,
    motion: MotionKind,
}

fn parse_args() -> Args {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut args = Args {
        run: None,
        frames: 6,
        sizes: vec![256, 512],
        drivers: vec![ClothMode::Lbs, ClothMode::Solver, ClothMode::Gnn],
        gnn: root.join("assets/cloth/gnn-cpu.bpk"),
        motion: MotionKind::ALL[0],
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().unwrap_or_else(|| panic!("{name} needs a value"));
        match a.as_str() {
            "--bench" => {}
            "--frames" => args.frames = value("--frames").parse().expect("--frames N"),
            "--sizes" => {
                args.sizes = value("--sizes")
                    .split(',')
                    .map(|s| s.parse().expect("--sizes 256,512"))
                    .collect()
            }
            "--drivers" => {
                args.drivers = value("--drivers")
                    .split(',')
                    .map(|s| s.parse().expect("--drivers lbs,solver,gnn"))
                    .collect()
            }
            "--gnn" => args.gnn = value("--gnn").into(),
            "--motion" => args.motion = value("--motion").parse().expect("--motion KIND"),
            s if !s.starts_with('-') => args.run = Some(s.into()),
            s => panic!("unknown argument {s}"),
        }
    }
    assert!(
        args.frames >= 2,
        "--frames: at least 2 (frame 0 is not timed)"
    );
    args
}

/// The avatar and its body model: a trained run's, or an untrained one at the demo's scale.
fn avatar(run: Option<&Path>) -> (Avatar, BodyModel, String) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    if let Some(run) = run {
        let loaded = pica::train::run::load_run(run, None).expect("loading the run");
        let path = pica::train::data::body_model_path(&loaded.capture, &loaded.config.data);
        let body = BodyModel::load_npz(&path).expect("body model");
        return (
            loaded.avatar,
            body,
            format!("trained run {}", run.display()),
        );
    }
    let body = BodyModel::load_npz(root.join("assets/body/makehuman-demo.npz")).expect("body");
    let skirt = read_obj(&root.join("assets/garments/skirt.obj"))
        .expect("skirt")
        .mesh;
    let config: TrainConfig =
        pica::config::load_config(&root.join("configs/demo.toml"), &[]).expect("demo config");
    let j = body.joint_count();
    let t = 4;
    let poses = BodySequence::new(
        "bench",
        None,
        vec![0.0; body.num_betas()],
        Array2::zeros((t, 3)),
        Array3::zeros((t, j - 1, 3)),
        Array2::zeros((t, body.num_expressions())),
        Array2::zeros((t, 3)),
    )
    .expect("poses");
    let init = AvatarInit {
        body: body.clone(),
        poses,
        clothing: Some(skirt),
    };
    let avatar = Avatar::new(&init, &config.avatar, &Device::ndarray()).expect("avatar");
    (
        avatar,
        body,
        "untrained, demo scale (demo body, skirt)".into(),
    )
}

fn main() {
    let args = parse_args();
    let (avatar, body, what) = avatar(args.run.as_deref());
    let spec = MotionSpec::new(args.motion, args.frames);
    let poses = generate(&body, &spec).expect("motion").frames();
    let gnn = args.drivers.contains(&ClothMode::Gnn).then(|| {
        pica::cloth::gnn::checkpoint::load_model(&args.gnn, None, &Device::ndarray())
            .expect("cloth GNN")
    });
    println!(
        "animation frame: {what}, {} Gaussians, motion {} ({} frames, frame 0 untimed), ndarray CPU, {} threads",
        avatar.gaussian_count(),
        args.motion.name(),
        args.frames,
        rayon::current_num_threads()
    );
    println!(
        "{:<8}{:>6}{:>10}{:>10}{:>10}{:>11}{:>9}{:>9}{:>10}{:>8}",
        "driver",
        "size",
        "body ms",
        "cloth ms",
        "pose ms",
        "Gaussians",
        "colour",
        "splat",
        "total ms",
        "fps"
    );
    for &mode in &args.drivers {
        let drive = ClothDrive {
            mode,
            material: Material::default(),
            solver: animation_solver(spec.fps),
            gnn: if mode == ClothMode::Gnn {
                gnn.clone()
            } else {
                None
            },
            ..ClothDrive::lbs()
        };
        let animation =
            animate(&avatar, &poses, &drive, |_: usize, _: &AnimatedFrame| {}).expect("animation");
        let timed = &animation.frames[1..];
        let n = timed.len() as f64;
        let body_s = timed.iter().map(|f| f.lbs_seconds).sum::<f64>() / n;
        let cloth_s = timed.iter().map(|f| f.cloth_seconds).sum::<f64>() / n;
        let target = {
            let (lo, hi) = animation.frames[0]
                .body
                .iter()
                .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(*p), hi.max(*p))
                });
            0.5 * (lo + hi)
        };
        for &size in &args.sizes {
            let camera = orbit_camera(target, 2.2, 0.2, 0.3, 0.8, size, size).expect("camera");
            let mut sum = RenderTimings::default();
            let mut wall = 0.0;
            for (t, frame) in animation.frames.iter().enumerate().skip(1) {
                let clothing = match mode {
                    ClothMode::Lbs => None,
                    _ => frame.clothing.as_deref(),
                };
                let clock = Instant::now();
                let (r, tm) = avatar
                    .render_pose_timed(&poses[t], clothing, &camera, [0.0; 3])
                    .expect("render");
                let _ = r.rgb.into_data();
                wall += clock.elapsed().as_secs_f64();
                sum.deform += tm.deform;
                sum.gaussians += tm.gaussians;
                sum.color += tm.color;
                sum.splat += tm.splat;
            }
            let ms = |s: f64| 1e3 * s / n;
            let total = body_s + cloth_s + wall / n;
            println!(
                "{:<8}{:>6}{:>10.1}{:>10.1}{:>10.1}{:>11.1}{:>9.1}{:>9.1}{:>10.1}{:>8.2}",
                mode.name(),
                size,
                1e3 * body_s,
                1e3 * cloth_s,
                ms(sum.deform),
                ms(sum.gaussians),
                ms(sum.color),
                ms(sum.splat),
                1e3 * total,
                1.0 / total
            );
        }
    }
}
