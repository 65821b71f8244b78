//! pica's integration tests, as one test binary: one crate to compile and link instead of one
//! per area, and one process whose tests share both cores instead of running binary after
//! binary. Each module is one area (`cargo test --test suite cloth_fit::` runs one).

mod common;

mod animate;
mod avatar;
mod body;
mod capture;
mod cli_errors;
mod cloth_collision;
mod cloth_energy;
mod cloth_fit;
mod cloth_gnn;
mod cloth_gnn_hood;
mod cloth_gnn_train;
mod cloth_gnn_wgpu;
mod cloth_pins;
mod cloth_solver;
mod clothing_cut;
mod config;
mod fuzz_readers;
mod geometry;
mod makehuman;
mod metrics;
mod ops;
mod ops_gaussians;
mod pth;
mod render;
mod skinning;
mod splat;
mod splat_lanes;
mod splat_wgpu;
mod synth_capture;
mod synth_motion;
mod synth_raster;
mod synth_shape;
mod template;
mod template_refine;
mod train;
mod train_parts;
mod train_wgpu;
mod tryon;
