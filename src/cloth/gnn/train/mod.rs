//! Self-supervised training of the cloth GNN (HOOD's recipe, research note `anchor-hood.md`
//! §4–5) with pica's energies as the loss: `pica cloth gnn train`.
//!
//! * [`config`]: the `configs/gnn-train.toml` tables.
//! * [`data`]: bodies, motions and garments without SMPL or AMASS, and per-iteration samples.
//! * [`loss`]: the incremental potential of a prediction.
//! * [`solver_states`]: start states with contact from the implicit solver.
//! * [`teacher`]: the implicit solver's minimiser of a step as a target.
//! * [`trainer`]: the loop, checkpoints, resume.

pub mod config;
pub mod data;
pub mod loss;
pub mod solver_states;
pub mod teacher;
pub mod trainer;

pub use config::{GarmentFamily, GnnDataConfig, GnnLossConfig, GnnTrainConfig, GnnTrainSection};
pub use data::{Sample, StepFrames, TrainingCase, TrainingGarment, TrainingMotion, TrainingSet};
pub use solver_states::{SolverTrack, add_solver_tracks};
pub use trainer::{GnnTrainer, IterationStats, StepRecord, StopReason, TrainSummary};
