//! Start states from the implicit solver: the cloth states the GNN meets when it drives a
//! garment, which HOOD's LBS starts miss.
//!
//! HOOD starts every training sample from the LBS garment (research note §5.1). Its garments
//! (T-shirts, dresses on SMPL) touch the body, so LBS states carry contact. pica's procedural
//! garments sit 5–15 mm off the body, and in the first shipped model's 2,765 training
//! iterations the collision term was non-zero in under 5% of samples, with a mean depth four
//! orders of magnitude below what the model then met on a solver sequence (a skirt resting on
//! the hips): the model had never learnt to resolve contact. So some cases are simulated once
//! by the implicit solver ([`crate::cloth::solver::ClothSimulator`], the default material, one implicit
//! step per frame; the pinned waistband on its LBS targets, the body moving), and a share of the
//! samples ([`crate::cloth::gnn::train::config::GnnTrainSection::solver_start_probability`]) start from
//! those states instead of the LBS garment. The loss is unchanged (the incremental potential at
//! the prediction): the solver supplies start states, never targets.
//!
//! The tracks are cached in the run folder (`solver_states.npz`, keyed by the `[data]` table)
//! so that `--resume` reads them back instead of simulating again.

use super::config::GnnDataConfig;
use super::data::TrainingSet;
use crate::cloth::Material;
use crate::cloth::solver::{BodyStep, ClothModel, ClothSimulator, SolverConfig};
use crate::io::npz::{NpzArchive, NpzOut};
use crate::{Error, Result};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::path::Path;

/// One case simulated by the implicit solver: `frames[t]` is the cloth at the case's frame `t`
/// (the body at its motion's frame `t`).
#[derive(Debug, Clone, PartialEq)]
pub struct SolverTrack {
    pub case: usize,
    pub frames: Vec<Vec<Vec3>>,
}

/// The cases to simulate: `count` of `cases` (all when `count ≥ cases`), drawn without
/// replacement by a permutation seeded with `seed`, so that they spread over garments, motions
/// and shapes alike (the cases are ordered shape → motion → garment, and any fixed stride would
/// keep landing on the same garment). Returned sorted.
pub fn solver_case_indices(cases: usize, count: usize, seed: u64) -> Vec<usize> {
    use rand::seq::SliceRandom;
    use rand::{SeedableRng, rngs::StdRng};
    if count == 0 || cases == 0 {
        return Vec::new();
    }
    let mut all: Vec<usize> = (0..cases).collect();
    if count < cases {
        all.shuffle(&mut StdRng::seed_from_u64(seed ^ 0x501_7e55));
        all.truncate(count);
        all.sort_unstable();
    }
    all
}

pub(super) fn dvec(p: &[Vec3]) -> Vec<DVec3> {
    p.iter().map(|q| q.as_dvec3()).collect()
}

/// Simulates case `case` of `set`: the LBS garment at frame 0, `settle` static frames, then one
/// solver frame per motion frame, the pinned vertices on their LBS positions.
pub fn simulate_track(set: &TrainingSet, case: usize, settle: usize) -> Result<SolverTrack> {
    let c = set
        .cases
        .get(case)
        .ok_or_else(|| Error::invalid("solver track", format!("no case {case}")))?;
    let g = &set.garments[c.garment];
    let motion = &set.motions[c.motion];
    let faces: Vec<[usize; 3]> = g.faces.clone();
    let body_faces: Vec<[usize; 3]> = set
        .body_faces
        .iter()
        .map(|f| f.map(|v| v as usize))
        .collect();
    let model = ClothModel::new(g.garment.rest.clone(), faces, &Material::default(), false)?;
    let mut sim = ClothSimulator::new(model, SolverConfig::default(), g.pinned.clone())?;
    let start = dvec(&c.cloth_frames[0]);
    let n = start.len();
    sim.set_state(start, vec![DVec3::ZERO; n])?;
    let targets = |t: usize| -> Vec<DVec3> {
        g.pinned
            .iter()
            .map(|&v| c.cloth_frames[t][v].as_dvec3())
            .collect()
    };
    let has_body = !body_faces.is_empty() && !motion.frames[0].is_empty();
    let body: Vec<Vec<DVec3>> = motion.frames.iter().map(|f| dvec(f)).collect();
    let step = |sim: &mut ClothSimulator, a: usize, b: usize| -> Result<()> {
        let body_step = has_body.then(|| BodyStep {
            faces: &body_faces,
            start: &body[a],
            end: &body[b],
        });
        sim.step(body_step, Some(&targets(b)))?;
        Ok(())
    };
    for _ in 0..settle {
        step(&mut sim, 0, 0)?;
    }
    let frames_n = c.cloth_frames.len();
    let mut frames = Vec::with_capacity(frames_n);
    frames.push(sim.positions().iter().map(|p| p.as_vec3()).collect());
    for t in 1..frames_n {
        step(&mut sim, t - 1, t)?;
        if let Some(v) = sim.positions().iter().position(|p| !p.is_finite()) {
            return Err(Error::invalid(
                "solver track",
                format!("case {case}: vertex {v} is not finite at frame {t}"),
            ));
        }
        frames.push(sim.positions().iter().map(|p| p.as_vec3()).collect());
    }
    Ok(SolverTrack { case, frames })
}

/// The cache key: the `[data]` table, which fixes the cases and their simulation.
fn cache_key(data: &GnnDataConfig, seed: u64) -> String {
    let table = toml::to_string(data).unwrap_or_default();
    format!("seed = {seed}\n{table}")
}

fn read_cache(path: &Path, key: &str, set: &TrainingSet) -> Result<Option<Vec<SolverTrack>>> {
    let mut npz = NpzArchive::open(path)?;
    if npz.text("key")? != key {
        return Ok(None);
    }
    let cases = npz.i64("cases")?;
    let mut tracks = Vec::new();
    for &case in cases.iter() {
        let case = usize::try_from(case)
            .ok()
            .filter(|&c| c < set.cases.len())
            .ok_or_else(|| Error::format(path, "cases", "case indices of the training set"))?;
        let name = format!("case_{case}");
        let a = npz.f32(&name)?;
        let c = &set.cases[case];
        let (f, nv) = (c.cloth_frames.len(), c.cloth_frames[0].len());
        if a.shape() != [f, nv, 3] {
            return Err(Error::format(
                path,
                &name,
                format!("shape [{f}, {nv}, 3], got {:?}", a.shape()),
            ));
        }
        let flat: Vec<f32> = a.iter().copied().collect();
        let frames = flat
            .chunks(nv * 3)
            .map(|fr| fr.chunks(3).map(|p| Vec3::new(p[0], p[1], p[2])).collect())
            .collect();
        tracks.push(SolverTrack { case, frames });
    }
    Ok(Some(tracks))
}

fn write_cache(path: &Path, key: &str, tracks: &[SolverTrack]) -> Result<()> {
    let mut out = NpzOut::create(path)?;
    out.add_text("key", key)?;
    let cases: Vec<i64> = tracks.iter().map(|t| t.case as i64).collect();
    out.add("cases", &ndarray::Array1::from(cases))?;
    for t in tracks {
        let (f, nv) = (t.frames.len(), t.frames[0].len());
        let flat: Vec<f32> = t
            .frames
            .iter()
            .flat_map(|fr| fr.iter().flat_map(|p| p.to_array()))
            .collect();
        let a = ndarray::Array3::from_shape_vec((f, nv, 3), flat)
            .map_err(|e| Error::invalid("solver track", e.to_string()))?;
        out.add(&format!("case_{}", t.case), &a)?;
    }
    out.finish()?;
    Ok(())
}

/// Fills `set.solver_tracks` for `data.solver_cases` cases: read from `cache` when it holds
/// tracks made with the same `[data]` table and seed, otherwise simulated (cases in parallel,
/// `on_case` after each) and written there.
pub fn add_solver_tracks(
    set: &mut TrainingSet,
    data: &GnnDataConfig,
    seed: u64,
    cache: Option<&Path>,
    on_case: impl Fn() + Sync,
) -> Result<()> {
    let indices = solver_case_indices(set.cases.len(), data.solver_cases, seed);
    if indices.is_empty() {
        set.solver_tracks.clear();
        return Ok(());
    }
    let key = cache_key(data, seed);
    if let Some(path) = cache.filter(|p| p.is_file())
        && let Some(tracks) = read_cache(path, &key, set)?
    {
        set.solver_tracks = tracks;
        return Ok(());
    }
    let shared: &TrainingSet = set;
    let tracks = indices
        .par_iter()
        .map(|&case| {
            let t = simulate_track(shared, case, data.solver_settle_frames);
            on_case();
            t
        })
        .collect::<Result<Vec<_>>>()?;
    if let Some(path) = cache {
        write_cache(path, &key, &tracks)?;
    }
    set.solver_tracks = tracks;
    Ok(())
}
