//! [`generate`]: runs the whole pipeline and writes the output folder (see [`super`]).

use super::config::{MotionSource, SynthConfig};
use super::ground_truth::{
    noisy_sequence, write_cloth_npz, write_garment_obj, write_material_json,
};
use super::render::{frame_meshes, render_and_write};
use super::rig::{CameraRig, SubjectBounds, build_rig};
use super::simulate::{
    ClothRun, FramePenetration, PenetrationSummary, posed_body_frames, simulate_cloth,
};
use super::subject::Subject;
use crate::body::BodySequence;
use crate::capture::split::farthest_point_views;
use crate::capture::{Calibration, Camera, CaptureWriter};
use crate::synth::motion::limits::check_joint_limits;
use crate::synth::motion::smpl_params::write_smpl_params;
use crate::synth::motion::{MotionKind, MotionSpec, generate_with_betas as generate_motion};
use crate::{Error, Result};
use glam::{DVec3, Vec3};
use indicatif::{ProgressBar, ProgressStyle};
use ndarray::{Array2, Array3};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Files and folders of the output (relative to its root).
pub const BODY_MODEL_FILE: &str = "body_model.npz";
pub const GARMENT_TEMPLATE_FILE: &str = "garment_template.obj";
pub const REPORT_FILE: &str = "synth.json";
pub const SMPL_PARAMS_FILE: &str = "smpl_params.npz";
pub const GROUND_TRUTH_DIR: &str = "ground_truth";
pub const HELDOUT_DIR: &str = "heldout";
pub const CLOTH_FILE: &str = "cloth.npz";
pub const GARMENT_REST_FILE: &str = "garment_rest.obj";
pub const MATERIAL_FILE: &str = "material.json";

/// Stream ids of the parameter noise (one per written sequence).
const TRAIN_NOISE_STREAM: u64 = 1;
const HELDOUT_NOISE_STREAM: u64 = 2;

/// One simulated sequence in the report.
#[derive(Debug, Clone, Serialize)]
pub struct SequenceReport {
    pub motion: String,
    pub frames: usize,
    pub cameras: Vec<String>,
    pub images: usize,
    pub penetration: PenetrationSummary,
    /// Per written frame.
    pub penetration_per_frame: Vec<FramePenetration>,
    pub unconverged_frames: usize,
    pub newton_iterations_per_frame: f64,
}

/// Wall-clock seconds per stage.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Timings {
    pub subject: f64,
    pub motion_and_lbs: f64,
    pub cloth: f64,
    pub render_and_write: f64,
    pub total: f64,
}

/// What was generated (`synth.json`).
#[derive(Debug, Clone, Serialize)]
pub struct SynthReport {
    pub config: SynthConfig,
    pub seed: u64,
    pub body_vertices: usize,
    pub body_faces: usize,
    pub body_source_faces: usize,
    pub garment_vertices: usize,
    pub garment_faces: usize,
    pub pinned_vertices: usize,
    pub camera_distance: f32,
    pub camera_aim: [f32; 3],
    pub train: SequenceReport,
    pub heldout: SequenceReport,
    pub timings: Timings,
}

fn bar(show: bool, len: u64, what: &str) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(len);
    b.set_style(
        ProgressStyle::with_template(&format!(
            "{what:>9} {{bar:40}} {{pos}}/{{len}} {{elapsed}}<{{eta}}"
        ))
        .expect("static progress template"),
    );
    b
}

fn motion(config: &SynthConfig, kind: MotionKind, frames: usize) -> MotionSpec {
    let m = &config.motion;
    MotionSpec {
        kind,
        frames,
        fps: m.fps,
        amplitude: m.amplitude,
        speed: m.speed,
        ease_frames: m.ease_frames,
        in_place: m.in_place,
    }
}

/// One motion of the capture: what the cloth solver runs through (`simulated`: a file's lead-in
/// first) and what is written (`written`: its last frames).
struct CaptureMotion {
    simulated: BodySequence,
    written: BodySequence,
    lead_in: usize,
}

/// `frames` frames of `source` on the shaped subject ([`super::config::MotionSource`]).
fn motion_sequence(
    config: &SynthConfig,
    source: &MotionSource,
    frames: usize,
    subject: &Subject,
) -> Result<CaptureMotion> {
    match source {
        MotionSource::Kind(kind) => {
            let seq = generate_motion(
                &subject.body,
                &motion(config, *kind, frames),
                &subject.betas,
            )?;
            check_joint_limits(&subject.shaped, &seq)?;
            Ok(CaptureMotion {
                simulated: seq.clone(),
                written: seq,
                lead_in: 0,
            })
        }
        MotionSource::File(path) => file_motion(config, path, frames, subject),
    }
}

/// A motion file's first `frames` frames, re-centred, with the subject's betas and a lead-in
/// from the rest pose ([`super::config::MotionSource`]).
fn file_motion(
    config: &SynthConfig,
    path: &Path,
    frames: usize,
    subject: &Subject,
) -> Result<CaptureMotion> {
    let fps = config.motion.fps;
    let seq = crate::body::load_motion(path, &subject.body)?;
    if let Some(f) = seq.fps()
        && (f - fps).abs() > 1e-3 * fps
    {
        return Err(Error::format(
            path,
            "fps",
            format!("the capture's motion.fps ({fps}); the file is at {f} fps (set motion.fps)"),
        ));
    }
    if seq.frame_count() < frames {
        return Err(Error::format(
            path,
            "frames",
            format!(
                "at least the {frames} frames the capture asks for (motion.train_frames /                  motion.heldout_frames); the file has {}",
                seq.frame_count()
            ),
        ));
    }
    let lead = config.motion.ease_frames;
    let (go, jp, tr, ex) = (
        seq.global_orient(),
        seq.joint_pose(),
        seq.transl(),
        seq.expression(),
    );
    let (nj, ne) = (jp.shape()[1], ex.shape()[1]);
    let origin = [tr[[0, 0]], 0.0, tr[[0, 2]]];
    let total = lead + frames;
    let mut g = Array2::<f32>::zeros((total, 3));
    let mut j = Array3::<f32>::zeros((total, nj, 3));
    let mut t = Array2::<f32>::zeros((total, 3));
    let mut e = Array2::<f32>::zeros((total, ne));
    for k in 0..total {
        // The lead-in scales the first frame from the rest pose (k = 0) towards it.
        let (src, s) = if k < lead {
            (0, crate::synth::motion::ease(k as f64, lead as f64) as f32)
        } else {
            (k - lead, 1.0)
        };
        for c in 0..3 {
            g[[k, c]] = s * go[[src, c]];
            t[[k, c]] = s * (tr[[src, c]] - origin[c]);
            for q in 0..nj {
                j[[k, q, c]] = s * jp[[src, q, c]];
            }
        }
        for q in 0..ne {
            e[[k, q]] = s * ex[[src, q]];
        }
    }
    let mut betas = subject.betas.clone();
    betas.resize(subject.body.num_betas(), 0.0);
    let simulated = BodySequence::new(path, Some(fps), betas, g, j, e, t)?;
    let written_frames: Vec<u32> = (lead as u32..total as u32).collect();
    let written = crate::train::data::select_frames(&simulated, &written_frames)?;
    Ok(CaptureMotion {
        simulated,
        written,
        lead_in: lead,
    })
}

fn points_of(run: &ClothRun) -> impl Iterator<Item = Vec3> + '_ {
    run.body
        .iter()
        .chain(&run.cloth)
        .flatten()
        .map(|p: &DVec3| p.as_vec3())
}

/// Writes one capture folder (calibration, images, smpl_params) for `run` seen by `cameras`.
#[allow(clippy::too_many_arguments)]
fn write_capture(
    root: &Path,
    cameras: &[(String, Camera)],
    subject: &Subject,
    run: &ClothRun,
    params: &BodySequence,
    config: &SynthConfig,
    progress: &ProgressBar,
) -> Result<usize> {
    let writer = CaptureWriter::new(root, config.render.rgb_format()?);
    let calib = Calibration::from_cameras(cameras.iter().map(|(n, c)| (n.as_str(), c)))?;
    writer.write_calibration(&calib)?;
    write_smpl_params(root.join(SMPL_PARAMS_FILE), &subject.body, params)?;
    let meshes = frame_meshes(run)?;
    render_and_write(
        &writer,
        cameras,
        subject,
        &meshes,
        config.render.supersample,
        progress,
    )
}

fn sequence_report(
    motion: &str,
    run: &ClothRun,
    cameras: &[(String, Camera)],
    images: usize,
    settle: usize,
    lead_in: usize,
) -> SequenceReport {
    // Every solver step: the settle, a motion file's lead-in and the written frames.
    let steps = (settle + lead_in + run.cloth.len().saturating_sub(1)).max(1);
    SequenceReport {
        motion: motion.into(),
        frames: run.cloth.len(),
        cameras: cameras.iter().map(|(n, _)| n.clone()).collect(),
        images,
        penetration: run.summary(),
        penetration_per_frame: run.penetration.clone(),
        unconverged_frames: run.unconverged_frames,
        newton_iterations_per_frame: run.newton_iterations as f64 / steps as f64,
    }
}

/// Runs the pipeline of `config` into `out` (see the module docs of [`super`]). `progress`
/// shows bars for the simulation and the rendering.
pub fn generate(config: &SynthConfig, out: &Path, progress: bool) -> Result<SynthReport> {
    config.cloth.solver.check()?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(config.runtime.threads)
        .build()
        .map_err(|e| Error::invalid("thread pool", e.to_string()))?;
    pool.install(|| run(config, out, progress))
}

fn run(config: &SynthConfig, out: &Path, progress: bool) -> Result<SynthReport> {
    let start = Instant::now();
    let mut timings = Timings::default();
    let train_source = config.motion.train_source()?;
    let heldout_source = config.motion.heldout_source()?;
    let format = config.render.rgb_format()?;
    let _ = format;

    let clock = Instant::now();
    let subject = Subject::build(&config.subject, &config.garment)?;
    timings.subject = clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    // The model with its shape space, posed with the subject's betas in every frame (LBS
    // shapes the body); the motions are made on the shaped skeleton.
    let model = &subject.body;
    let train_motion =
        motion_sequence(config, &train_source, config.motion.train_frames, &subject)?;
    let heldout_motion = motion_sequence(
        config,
        &heldout_source,
        config.motion.heldout_frames,
        &subject,
    )?;
    #[allow(deprecated)]
    let device = burn::tensor::Device::ndarray();
    let train_body = posed_body_frames(model, &train_motion.simulated, &device)?;
    let heldout_body = posed_body_frames(model, &heldout_motion.simulated, &device)?;
    timings.motion_and_lbs = clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let body_faces: Vec<[usize; 3]> = model.faces.iter().map(|f| f.map(|v| v as usize)).collect();
    let rest: Vec<DVec3> = subject
        .garment
        .rest()
        .positions
        .iter()
        .map(|p| p.as_dvec3())
        .collect();
    let garment_faces: Vec<[usize; 3]> = subject
        .garment
        .rest()
        .faces
        .iter()
        .map(|f| f.map(|v| v as usize))
        .collect();
    let settle = config.cloth.settle_frames;
    let steps = 2 * settle + train_body.len() + heldout_body.len() - 2;
    let sim_bar = bar(progress, steps as u64, "cloth");
    let mut train_run = simulate_cloth(
        &rest,
        &garment_faces,
        train_body,
        &body_faces,
        &config.cloth,
        &sim_bar,
    )?;
    let mut heldout_run = simulate_cloth(
        &rest,
        &garment_faces,
        heldout_body,
        &body_faces,
        &config.cloth,
        &sim_bar,
    )?;
    train_run.drop_lead_in(train_motion.lead_in);
    heldout_run.drop_lead_in(heldout_motion.lead_in);
    let (train_seq, heldout_seq) = (&train_motion.written, &heldout_motion.written);
    sim_bar.finish();
    timings.cloth = clock.elapsed().as_secs_f64();

    // Cameras around everything either motion covers.
    let points: Vec<Vec3> = points_of(&train_run)
        .chain(points_of(&heldout_run))
        .collect();
    let bounds = SubjectBounds::of_points(&points)
        .ok_or_else(|| Error::invalid("synthetic subject", "it has no vertices"))?;
    let rig: CameraRig = build_rig(&config.cameras, &bounds)?;
    let all: Vec<(String, Camera)> = rig
        .names
        .iter()
        .cloned()
        .zip(rig.cameras.iter().copied())
        .collect();
    let centres: Vec<DVec3> = rig.cameras.iter().map(|c| c.center().as_dvec3()).collect();
    let mut held_idx = farthest_point_views(&centres, config.heldout.cameras);
    held_idx.sort_unstable();
    let held_cams: Vec<(String, Camera)> = held_idx.iter().map(|&i| all[i].clone()).collect();

    let clock = Instant::now();
    crate::io::create_dir(out)?;
    let gt = out.join(GROUND_TRUTH_DIR);
    let material = config.cloth.material.material();
    let held = gt.join(HELDOUT_DIR);
    model.save_npz(out.join(BODY_MODEL_FILE))?;
    write_garment_obj(&out.join(GARMENT_TEMPLATE_FILE), &subject.garment.obj)?;
    write_garment_obj(&gt.join(GARMENT_REST_FILE), &subject.garment.obj)?;
    write_material_json(&gt.join(MATERIAL_FILE), &material)?;
    let fps = config.motion.fps;
    write_cloth_npz(&gt.join(CLOTH_FILE), &train_run, &rest, &material, fps)?;
    write_cloth_npz(
        &held.join(GROUND_TRUTH_DIR).join(CLOTH_FILE),
        &heldout_run,
        &rest,
        &material,
        fps,
    )?;
    write_smpl_params(gt.join(SMPL_PARAMS_FILE), model, train_seq)?;
    let seed = config.runtime.seed;
    let train_params = noisy_sequence(model, train_seq, &config.noise, seed, TRAIN_NOISE_STREAM)?;
    let held_params = noisy_sequence(
        model,
        heldout_seq,
        &config.noise,
        seed,
        HELDOUT_NOISE_STREAM,
    )?;
    let images = all.len() * train_run.cloth.len() + held_cams.len() * heldout_run.cloth.len();
    let render_bar = bar(progress, images as u64, "render");
    let train_images = write_capture(
        out,
        &all,
        &subject,
        &train_run,
        &train_params,
        config,
        &render_bar,
    )?;
    let held_images = write_capture(
        &held,
        &held_cams,
        &subject,
        &heldout_run,
        &held_params,
        config,
        &render_bar,
    )?;
    render_bar.finish();
    timings.render_and_write = clock.elapsed().as_secs_f64();
    timings.total = start.elapsed().as_secs_f64();

    let report = SynthReport {
        config: config.clone(),
        seed,
        body_vertices: model.vertex_count(),
        body_faces: model.faces.len(),
        body_source_faces: subject.source_faces,
        garment_vertices: rest.len(),
        garment_faces: garment_faces.len(),
        pinned_vertices: train_run.pinned.len(),
        camera_distance: rig.distance,
        camera_aim: rig.aim.to_array(),
        train: sequence_report(
            &train_source.name(),
            &train_run,
            &all,
            train_images,
            settle,
            train_motion.lead_in,
        ),
        heldout: sequence_report(
            &heldout_source.name(),
            &heldout_run,
            &held_cams,
            held_images,
            settle,
            heldout_motion.lead_in,
        ),
        timings,
    };
    let text = serde_json::to_string_pretty(&report)
        .map_err(|e| Error::invalid("synth.json", e.to_string()))?;
    crate::io::write_atomic(&out.join(REPORT_FILE), text.as_bytes())?;
    Ok(report)
}

/// Paths of the main files of an output folder.
pub fn report_path(out: &Path) -> PathBuf {
    out.join(REPORT_FILE)
}
