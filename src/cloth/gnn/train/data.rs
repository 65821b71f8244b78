//! The training samples of the cloth GNN without SMPL or AMASS (research note §5.1, pica's
//! substitute for HOOD's VTO sequences and garment archive).
//!
//! Bodies: the body model at rest and `shapes − 1` random shapes (`v_template + Σ β_s S_s`,
//! `β_s ~ U(−beta_scale, beta_scale)`), each posed by every configured procedural motion
//! ([`crate::synth::motion`]) at every amplitude, by the library's LBS. Garments: the synthetic
//! capture's procedural flared skirts and sleeveless tops ([`crate::synth::capture::flared`],
//! [`crate::synth::capture::top`]) fitted to each body shape, `variants` per family with random
//! length and flare, their waistbands (`pin_band`) pinned. Each garment is skinned with weights
//! transferred from its body ([`smoothed_skinning_weights`], HOOD / SSCH's averaged weights) and
//! posed by the same LBS transforms at every frame: the LBS garment is the initial state and the
//! pinned vertices' target, as in HOOD (`utils/mesh_creation.py`).
//!
//! A [`Sample`] (one training iteration) is drawn deterministically from `(seed, iteration)`:
//! case, start frame, material ([`sample_material`]), warm start and noise, so a resumed run
//! draws exactly what an uninterrupted one would.

use super::config::{GarmentFamily, GnnDataConfig, GnnTrainSection, sample_material};
use crate::body::skinning_transfer::{nearest_skinning_weights, smoothed_skinning_weights};
use crate::body::{BodyModel, BodyTensors, PoseBatch, lbs, lbs::tensor_points};
use crate::cloth::Material;
use crate::cloth::garment::Garment;
use crate::cloth::gnn::ClothGraph;
use crate::geometry::Mesh;
use crate::synth::capture::config::{GarmentConfig, GarmentKind};
use crate::synth::capture::simulate::waistband;
use crate::synth::capture::{flared::flared_skirt, top::sleeveless_top};
use crate::synth::motion::{MotionKind, MotionSpec, generate};
use crate::{Error, Result};
use burn::tensor::{Device, Tensor, TensorData};
use glam::{DVec3, Vec3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// A posed body sequence (one shape, one motion variant).
#[derive(Debug, Clone)]
pub struct TrainingMotion {
    pub name: String,
    pub shape: usize,
    /// Body vertices per frame.
    pub frames: Vec<Vec<Vec3>>,
}

/// A garment fitted to one body shape.
#[derive(Debug, Clone)]
pub struct TrainingGarment {
    pub name: String,
    pub family: GarmentFamily,
    pub shape: usize,
    pub garment: Garment,
    pub faces: Vec<[usize; 3]>,
    pub pinned: Vec<usize>,
    pub graph: ClothGraph,
}

/// A garment on a motion of its body shape: the LBS garment at every frame.
#[derive(Debug, Clone)]
pub struct TrainingCase {
    pub garment: usize,
    pub motion: usize,
    pub cloth_frames: Vec<Vec<Vec3>>,
}

/// Every body, garment and case of a run.
#[derive(Debug, Clone)]
pub struct TrainingSet {
    pub body_faces: Vec<[u32; 3]>,
    pub motions: Vec<TrainingMotion>,
    pub garments: Vec<TrainingGarment>,
    pub cases: Vec<TrainingCase>,
    /// Cases simulated by the implicit solver ([`super::solver_states`]; empty unless added).
    pub solver_tracks: Vec<super::solver_states::SolverTrack>,
}

/// `model` with its template moved along the shape directions: `v_template + Σ β_s S_s`
/// (the joints follow through the regressor at posing time; shape coefficients become zero).
pub fn shaped_model(model: &BodyModel, betas: &[f32]) -> BodyModel {
    let mut m = model.clone();
    let s = m.shapedirs.shape()[2].min(betas.len());
    for v in 0..m.v_template.nrows() {
        for k in 0..3 {
            let mut d = 0.0f32;
            for (j, b) in betas.iter().enumerate().take(s) {
                d += m.shapedirs[[v, k, j]] * b;
            }
            m.v_template[[v, k]] += d;
        }
    }
    m.shapedirs = ndarray::Array3::zeros((m.v_template.nrows(), 3, 0));
    m
}

fn rest_mesh(model: &BodyModel) -> Result<Mesh> {
    let positions = model
        .v_template
        .rows()
        .into_iter()
        .map(|r| Vec3::new(r[0], r[1], r[2]))
        .collect();
    Mesh::new(positions, model.faces.clone())
}

/// Vertex positions per frame.
type Frames = Vec<Vec<Vec3>>;

/// Body frames and the garments' LBS frames of `seq` posed on `model` (garment weights (N, J)).
fn pose_all(
    model: &BodyModel,
    seq: &crate::body::BodySequence,
    garments: &[(&[Vec3], &ndarray::Array2<f32>)],
    device: &Device,
) -> Result<(Frames, Vec<Frames>)> {
    const BATCH: usize = 16;
    let body = BodyTensors::new(model, device);
    let n = seq.frame_count();
    let mut frames = Vec::with_capacity(n);
    let mut cloth: Vec<Frames> = vec![Vec::with_capacity(n); garments.len()];
    let tensors: Vec<(Tensor<2>, Tensor<2>)> = garments
        .iter()
        .map(|(p, w)| {
            let flat: Vec<f32> = p.iter().flat_map(|q| q.to_array()).collect();
            let pts = Tensor::<2>::from_data(TensorData::new(flat, [p.len(), 3]), device);
            let wv: Vec<f32> = w.iter().copied().collect();
            let wt = Tensor::<2>::from_data(TensorData::new(wv, [w.nrows(), w.ncols()]), device);
            (pts, wt)
        })
        .collect();
    let mut start = 0;
    while start < n {
        let end = (start + BATCH).min(n);
        let b = end - start;
        let batch = PoseBatch::from_sequence(seq, start..end, &body)?;
        let out = lbs(&body, &batch)?;
        for i in 0..b {
            frames.push(tensor_points(&out.vertices, i)?);
        }
        for (g, (pts, w)) in tensors.iter().enumerate() {
            let posed = out.skin(
                w.clone(),
                pts.clone().unsqueeze_dim::<3>(0).repeat_dim(0, b),
            );
            for i in 0..b {
                cloth[g].push(tensor_points(&posed, i)?);
            }
        }
        start = end;
    }
    Ok((frames, cloth))
}

fn garment_config(family: GarmentFamily, data: &GnnDataConfig, rng: &mut StdRng) -> GarmentConfig {
    let mut c = GarmentConfig {
        segments: data.segments,
        rows: data.rows,
        ..GarmentConfig::default()
    };
    match family {
        GarmentFamily::Skirt => {
            c.kind = GarmentKind::Flared;
            c.hem = rng.random_range(0.45..1.1);
            c.flare = rng.random_range(0.02..0.2);
            c.clearance = rng.random_range(0.005..0.015);
        }
        GarmentFamily::Top => {
            c.kind = GarmentKind::Top;
            c.hem_below_hips = rng.random_range(0.0..0.12);
            c.top_flare = rng.random_range(0.0..0.08);
            c.clearance = rng.random_range(0.005..0.015);
        }
    }
    c
}

/// Builds the garment of `family` for `model` with `config`.
fn fit_garment(model: &BodyModel, family: GarmentFamily, config: &GarmentConfig) -> Result<Mesh> {
    let obj = match family {
        GarmentFamily::Skirt => flared_skirt(model, config)?,
        GarmentFamily::Top => sleeveless_top(model, config)?,
    };
    Ok(obj.mesh)
}

impl TrainingSet {
    /// Builds the set of `data` (module docs), seeded by `seed`. `coarse_levels` is the model's.
    pub fn build(data: &GnnDataConfig, seed: u64, coarse_levels: usize) -> Result<Self> {
        let path = crate::io::resolve_asset(&data.body);
        let mut model = BodyModel::load_npz(&path)?;
        if data.body_faces > 0 && model.faces.len() > data.body_faces {
            model = crate::synth::capture::subject::decimate_body(&model, data.body_faces)?;
        }
        #[allow(deprecated)]
        let device = Device::ndarray();
        let mut rng = StdRng::seed_from_u64(seed ^ 0x5eed_da7a);
        let kinds: Vec<MotionKind> = data
            .motions
            .iter()
            .map(|m| m.parse())
            .collect::<Result<_>>()?;
        let mut set = TrainingSet {
            body_faces: model.faces.clone(),
            motions: Vec::new(),
            garments: Vec::new(),
            cases: Vec::new(),
            solver_tracks: Vec::new(),
        };
        for shape in 0..data.shapes {
            let betas: Vec<f32> = if shape == 0 {
                Vec::new()
            } else {
                (0..model.num_betas())
                    .map(|_| rng.random_range(-1.0..1.0) * data.beta_scale as f32)
                    .collect()
            };
            let shaped = shaped_model(&model, &betas);
            let rest = rest_mesh(&shaped)?;
            // Garments of this shape, with their skinning weights.
            let mut fitted = Vec::new();
            for &family in &data.garments {
                for v in 0..data.variants {
                    let cfg = garment_config(family, data, &mut rng);
                    let mesh = fit_garment(&shaped, family, &cfg).map_err(|e| {
                        Error::invalid(
                            "GNN training garment",
                            format!("{} {v} on body shape {shape}: {e}", family.name()),
                        )
                    })?;
                    let weights = if data.skinning_sigma > 0.0 {
                        smoothed_skinning_weights(
                            &rest,
                            &shaped.weights,
                            &mesh.positions,
                            data.skinning_sigma as f32,
                        )?
                    } else {
                        nearest_skinning_weights(&rest, &shaped.weights, &mesh.positions)?
                    };
                    let positions: Vec<DVec3> =
                        mesh.positions.iter().map(|p| p.as_dvec3()).collect();
                    let pinned = waistband(&positions, data.pin_band);
                    let garment = Garment::from_f64(positions, mesh.faces.clone())?;
                    let graph = ClothGraph::new(&garment, &pinned, coarse_levels)?;
                    set.garments.push(TrainingGarment {
                        name: format!("{}-{v}-shape{shape}", family.name()),
                        family,
                        shape,
                        faces: mesh.faces.iter().map(|f| f.map(|i| i as usize)).collect(),
                        garment,
                        pinned,
                        graph,
                    });
                    fitted.push((set.garments.len() - 1, mesh.positions, weights));
                }
            }
            for &kind in &kinds {
                for &amplitude in &data.amplitudes {
                    let spec = MotionSpec {
                        amplitude,
                        speed: amplitude.clamp(0.5, 1.5),
                        in_place: true,
                        ..MotionSpec::new(kind, data.motion_frames)
                    };
                    let seq = generate(&shaped, &spec)?;
                    let inputs: Vec<(&[Vec3], &ndarray::Array2<f32>)> =
                        fitted.iter().map(|(_, p, w)| (p.as_slice(), w)).collect();
                    let (frames, cloth) = pose_all(&shaped, &seq, &inputs, &device)?;
                    set.motions.push(TrainingMotion {
                        name: format!("{}-a{amplitude}-shape{shape}", kind.name()),
                        shape,
                        frames,
                    });
                    let motion = set.motions.len() - 1;
                    for ((g, _, _), cloth_frames) in fitted.iter().zip(cloth) {
                        set.cases.push(TrainingCase {
                            garment: *g,
                            motion,
                            cloth_frames,
                        });
                    }
                }
            }
        }
        Ok(set)
    }

    /// A one-case set from a built-in scene ([`crate::cloth::scene`]) over `frames + 1`
    /// frames: the garment at rest, its pinned vertices following the scene's pin trajectory
    /// (the LBS stand-in: free vertices stay at rest), the scene's body if it has one.
    pub fn from_scene(scene: &crate::cloth::scene::Scene, coarse_levels: usize) -> Result<Self> {
        let faces: Vec<[u32; 3]> = scene.faces.iter().map(|f| f.map(|v| v as u32)).collect();
        let garment = Garment::from_f64(scene.rest.clone(), faces)?;
        let graph = ClothGraph::new(&garment, &scene.pinned, coarse_levels)?;
        let rest: Vec<Vec3> = scene.rest.iter().map(|p| p.as_vec3()).collect();
        let frames = match (&scene.pin_trajectory, &scene.body) {
            (Some(p), _) => p.len(),
            (None, Some(b)) => b.frames.len(),
            (None, None) => 32,
        };
        let cloth_frames: Vec<Vec<Vec3>> = (0..frames)
            .map(|t| {
                let mut x = rest.clone();
                if let Some(traj) = &scene.pin_trajectory {
                    for (&v, q) in scene.pinned.iter().zip(&traj[t]) {
                        x[v] = q.as_vec3();
                    }
                }
                x
            })
            .collect();
        let (body_faces, body_frames) = match &scene.body {
            Some(b) => (
                b.faces.iter().map(|f| f.map(|v| v as u32)).collect(),
                b.frames
                    .iter()
                    .map(|f| f.iter().map(|p| p.as_vec3()).collect())
                    .collect(),
            ),
            None => (Vec::new(), vec![Vec::new(); frames]),
        };
        Ok(Self {
            body_faces,
            motions: vec![TrainingMotion {
                name: scene.name.to_string(),
                shape: 0,
                frames: body_frames,
            }],
            garments: vec![TrainingGarment {
                name: scene.name.to_string(),
                family: GarmentFamily::Skirt,
                shape: 0,
                garment,
                faces: scene.faces.clone(),
                pinned: scene.pinned.clone(),
                graph,
            }],
            cases: vec![TrainingCase {
                garment: 0,
                motion: 0,
                cloth_frames,
            }],
            solver_tracks: Vec::new(),
        })
    }

    /// Frames of every motion (they all have the same length).
    pub fn frame_count(&self) -> usize {
        self.motions.first().map_or(0, |m| m.frames.len())
    }
}

/// One rollout step's inputs, by frame index into the case.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepFrames {
    /// Body frames `(prev, pos, next)`.
    pub body: [usize; 3],
    /// The LBS frame the pinned vertices (and the output normaliser's target) go to; `None`:
    /// they stay where they are (the warm start's static step).
    pub target: Option<usize>,
    /// Δt, s.
    pub timestep: f64,
}

/// What one training iteration does (drawn by [`Sample::draw`]).
#[derive(Debug, Clone)]
pub struct Sample {
    pub case: usize,
    pub start: usize,
    pub material: Material,
    /// HOOD's zero-velocity warm start on the first step.
    pub warm_start: bool,
    /// The start state is frame `start` of this solver track (`TrainingSet::solver_tracks`)
    /// instead of the LBS garment.
    pub solver_track: Option<usize>,
    pub steps: Vec<StepFrames>,
    /// Initial cloth `prev` and `pos` (noise added to the free vertices).
    pub prev: Vec<Vec3>,
    pub pos: Vec<Vec3>,
}

/// SplitMix64 of `(seed, iteration)`: independent, reproducible per-iteration seeds.
fn iteration_seed(seed: u64, iteration: usize) -> u64 {
    let mut z = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(iteration as u64)
        .wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn gaussian(rng: &mut StdRng) -> f32 {
    let u1 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2 = rng.random::<f64>();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

impl Sample {
    /// The sample of iteration `iteration` (module docs). `initial_timestep` and
    /// `regular_timestep` are the model's.
    pub fn draw(
        set: &TrainingSet,
        train: &GnnTrainSection,
        seed: u64,
        iteration: usize,
        timesteps: (f64, f64),
    ) -> Result<Self> {
        if set.cases.is_empty() {
            return Err(Error::invalid("GNN training set", "no cases"));
        }
        let mut rng = StdRng::seed_from_u64(iteration_seed(seed, iteration));
        let roll = train.roll_steps(iteration);
        let frames = set.frame_count();
        if frames < roll + 2 {
            return Err(Error::invalid(
                "GNN training motions",
                format!(
                    "{frames} frames, a rollout of {roll} steps needs at least {}",
                    roll + 2
                ),
            ));
        }
        let solver = (!set.solver_tracks.is_empty()
            && rng.random::<f64>() < train.solver_start_probability)
            .then(|| rng.random_range(0..set.solver_tracks.len()));
        let case = match solver {
            Some(k) => set.solver_tracks[k].case,
            None => rng.random_range(0..set.cases.len()),
        };
        let start = rng.random_range(1..frames - roll);
        let material = sample_material([
            rng.random::<f64>(),
            rng.random::<f64>(),
            rng.random::<f64>(),
            rng.random::<f64>(),
        ]);
        let warm_start =
            solver.is_none() && (roll > 1 || rng.random::<f64>() < train.warm_start_probability);
        let (dt0, dt) = timesteps;
        let steps: Vec<StepFrames> = (0..roll)
            .map(|k| {
                if warm_start {
                    if k == 0 {
                        StepFrames {
                            body: [start; 3],
                            target: None,
                            timestep: dt0,
                        }
                    } else {
                        let pos = start + k - 1;
                        StepFrames {
                            body: [pos.saturating_sub(1).max(start), pos, pos + 1],
                            target: Some(pos + 1),
                            timestep: dt,
                        }
                    }
                } else {
                    let pos = start + k;
                    StepFrames {
                        body: [pos - 1, pos, pos + 1],
                        target: Some(pos + 1),
                        timestep: dt,
                    }
                }
            })
            .collect();
        let c = &set.cases[case];
        let g = &set.garments[c.garment];
        let (mut pos, mut prev) = match solver {
            Some(k) => {
                let track = &set.solver_tracks[k].frames;
                (track[start].clone(), track[start - 1].clone())
            }
            None => {
                let pos = c.cloth_frames[start].clone();
                let prev = if warm_start {
                    pos.clone()
                } else {
                    c.cloth_frames[start - 1].clone()
                };
                (pos, prev)
            }
        };
        if train.noise > 0.0 {
            let sigma = train.noise as f32;
            let mut pinned = vec![false; pos.len()];
            for &v in &g.pinned {
                pinned[v] = true;
            }
            for v in 0..pos.len() {
                if pinned[v] {
                    continue;
                }
                let n = Vec3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng));
                pos[v] += sigma * n;
                if warm_start {
                    prev[v] = pos[v];
                } else {
                    let m = Vec3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng));
                    prev[v] += sigma * m;
                }
            }
        }
        Ok(Self {
            case,
            start,
            material,
            warm_start,
            solver_track: solver,
            steps,
            prev,
            pos,
        })
    }
}
