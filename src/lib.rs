//! # pica — Physics-Integrated Clothed Avatars on Burn
//!
//! Reconstructs a double-layer (body + clothing) avatar of mesh-aligned 3D Gaussians from
//! multi-view video and drives the clothing with a HOOD-style neural cloth simulator
//! (PICA, Peng et al., TVCG 2025). Module dependencies run one way:
//! `geometry ← body ← capture ← splat ← avatar ← train`, `geometry ← cloth`; [`ops`] (hot tensor
//! ops as backend extensions) serves the networks of both.

pub mod animate;
pub mod avatar;
pub mod backend;
pub mod body;
pub mod capture;
pub mod cloth;
pub mod config;
mod error;
pub mod export;
pub mod geometry;
pub mod io;
pub mod metrics;
pub mod ops;
pub mod splat;
pub mod synth;
pub mod train;
pub mod tryon;

pub use error::{Error, Result};
