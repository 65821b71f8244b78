//! Training checkpoints: `RUN/checkpoints/it-NNNNNNN/{avatar.bpk, optimizer.bpk, state.json}` and
//! a `RUN/checkpoints/latest` file naming the newest complete one.
//!
//! A checkpoint is written into a hidden `.partial` folder, every file fsynced, then the folder is
//! renamed and `latest` replaced atomically, so an interrupted save never hides or corrupts the
//! previous checkpoint. Older checkpoints beyond `keep` are removed only after the new one is
//! complete.

use super::spike::SpikeGuard;
use crate::io::write_atomic;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Loop state saved next to the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Iterations completed (the next iteration to run).
    pub iteration: usize,
    /// Wall-clock seconds of training so far, summed over resumed runs.
    pub elapsed_s: f64,
    /// The pica version that wrote it.
    pub version: String,
    /// The avatar trainer's gradient-spike guard (absent in older checkpoints and in the cloth
    /// GNN's).
    #[serde(default, skip_serializing_if = "SpikeGuard::is_unused")]
    pub spike: SpikeGuard,
}

/// The bytes of one checkpoint.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    pub state: TrainState,
    /// The model: the avatar's Burn record (burnpack bytes), or the cloth GNN's `.bpk` file.
    pub avatar: Vec<u8>,
    /// The optimizer's Burn record (burnpack bytes).
    pub optimizer: Vec<u8>,
}

const AVATAR: &str = "avatar.bpk";
const OPTIMIZER: &str = "optimizer.bpk";
const STATE: &str = "state.json";
const LATEST: &str = "latest";

/// The checkpoint folder of a run.
pub fn checkpoints_dir(run: &Path) -> PathBuf {
    run.join("checkpoints")
}

fn name_of(iteration: usize) -> String {
    format!("it-{iteration:07}")
}

/// Saves `ckpt` under `run`, points `latest` at it, keeps the newest `keep` checkpoints.
pub fn save(run: &Path, ckpt: &Checkpoint, keep: usize) -> Result<PathBuf> {
    save_as(run, ckpt, keep, AVATAR)
}

/// [`save`] with the model's record stored as `model_file` (the cloth GNN's `gnn.bpk`).
pub fn save_as(run: &Path, ckpt: &Checkpoint, keep: usize, model_file: &str) -> Result<PathBuf> {
    let root = checkpoints_dir(run);
    let name = name_of(ckpt.state.iteration);
    let partial = root.join(format!(".{name}.partial"));
    let done = root.join(&name);
    if partial.exists() {
        std::fs::remove_dir_all(&partial).map_err(|e| Error::io(&partial, e))?;
    }
    crate::io::create_dir(&partial)?;
    write_atomic(&partial.join(model_file), &ckpt.avatar)?;
    write_atomic(&partial.join(OPTIMIZER), &ckpt.optimizer)?;
    let state = serde_json::to_vec_pretty(&ckpt.state)
        .map_err(|e| Error::invalid("checkpoint state", e.to_string()))?;
    write_atomic(&partial.join(STATE), &state)?;
    if done.exists() {
        std::fs::remove_dir_all(&done).map_err(|e| Error::io(&done, e))?;
    }
    std::fs::rename(&partial, &done).map_err(|e| Error::io(&done, e))?;
    write_atomic(&root.join(LATEST), name.as_bytes())?;
    prune(&root, keep.max(1), &name)?;
    Ok(done)
}

/// Removes all but the newest `keep` complete checkpoints (never `current`).
fn prune(root: &Path, keep: usize, current: &str) -> Result<()> {
    let mut names: Vec<String> = std::fs::read_dir(root)
        .map_err(|e| Error::io(root, e))?
        .filter_map(|e| e.ok())
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.starts_with("it-") && root.join(n).is_dir())
        .collect();
    names.sort();
    let excess = names.len().saturating_sub(keep);
    for n in names.into_iter().take(excess) {
        if n != current {
            let p = root.join(&n);
            std::fs::remove_dir_all(&p).map_err(|e| Error::io(&p, e))?;
        }
    }
    Ok(())
}

/// The newest complete checkpoint of `run`, if any.
pub fn latest(run: &Path) -> Result<Option<PathBuf>> {
    let root = checkpoints_dir(run);
    let latest = root.join(LATEST);
    if !latest.exists() {
        return Ok(None);
    }
    let name = std::fs::read_to_string(&latest).map_err(|e| Error::io(&latest, e))?;
    let dir = root.join(name.trim());
    if !dir.join(STATE).exists() {
        return Err(Error::format(
            &latest,
            "latest",
            format!(
                "the name of a complete checkpoint folder; {} has no {STATE}",
                dir.display()
            ),
        ));
    }
    Ok(Some(dir))
}

/// Reads the checkpoint in `dir`.
pub fn load(dir: &Path) -> Result<Checkpoint> {
    load_as(dir, AVATAR)
}

/// [`load`] of a checkpoint whose model record is `model_file`.
pub fn load_as(dir: &Path, model_file: &str) -> Result<Checkpoint> {
    let read = |f: &str| {
        let p = dir.join(f);
        std::fs::read(&p).map_err(|e| Error::io(&p, e))
    };
    let state_path = dir.join(STATE);
    let state: TrainState = serde_json::from_slice(&read(STATE)?).map_err(|e| {
        Error::format(
            &state_path,
            "state",
            format!("JSON with iteration, elapsed_s, version ({e})"),
        )
    })?;
    Ok(Checkpoint {
        state,
        avatar: read(model_file)?,
        optimizer: read(OPTIMIZER)?,
    })
}
