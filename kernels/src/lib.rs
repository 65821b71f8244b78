//! CubeCL kernels of pica's custom ops on the `Cube` (wgpu) backend.
//!
//! The host side (the `#[backend_extension]` impls) lives in the `pica` crate
//! (`src/splat/cube.rs`); this crate only holds `#[cube(launch)]` kernels so that their
//! compilation is isolated from the CPU build.
//!
//! The kernels mirror the CPU rasterizer (`pica::splat::cpu`) stage by stage, with gsplat 1.5.3
//! "classic" semantics:
//!
//! | stage | kernel | grid |
//! |---|---|---|
//! | EWA projection, culling, tile rectangle | [`splat::project_forward`] | one unit per Gaussian |
//! | intersection count → offsets | [`splat::exclusive_scan`] | one cube of 256 units |
//! | emit `(tile, depth, gid)` keys | [`splat::emit_intersections`], [`splat::fill_key_padding`] | one unit per Gaussian / pad slot |
//! | sort by `(tile, depth, gid)` | [`splat::bitonic_step`] | `log₂P·(log₂P+1)/2` launches over `P = 2^⌈log₂M⌉` keys |
//! | tile ranges | [`splat::tile_ranges`] | one unit per tile (binary search) |
//! | rasterize forward | [`splat::rasterize_forward`] | one 16×16 cube per tile |
//! | rasterize backward | [`splat::rasterize_backward`] | one 16×16 cube per tile, f32 atomics |
//! | background gradient | [`splat::background_grad`] | one cube per channel |
//! | projection backward | [`splat::project_backward`] | one unit per Gaussian |
//!
//! The rasterizer's constants are not repeated here: the host passes them in the parameter
//! buffer ([`splat::params`]) and the record layout as a comptime [`splat::ProjLayout`], both
//! filled from `pica::splat::constants`.

// Kernel bodies are lowered by `#[cube]`, which accepts a subset of Rust (no iterators, no
// `div_ceil`), and the negated comparisons are deliberate NaN guards (NaN fails `!(x > 0)`'s
// inner test, so it is culled), mirroring the CPU path.
#![allow(
    clippy::neg_cmp_op_on_partial_ord,
    clippy::manual_div_ceil,
    clippy::needless_range_loop
)]

pub mod splat;
