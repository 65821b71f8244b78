//! Stage 1 of PICA: reconstructing the double-layer avatar from a multi-view capture (§3.3) —
//! the losses, the training loop with checkpoints and resume, evaluation and the HTML report.

pub mod ablate;
pub mod checkpoint;
pub mod config;
pub mod data;
pub mod eval;
pub mod log;
pub mod losses;
pub mod plot;
pub mod progress;
pub mod report;
pub mod run;
pub mod sampler;
pub mod schedule;
pub mod spike;
pub mod trainer;

pub use config::TrainConfig;
pub use trainer::Trainer;
