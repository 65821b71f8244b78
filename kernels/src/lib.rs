//! CubeCL kernels for pica's custom ops on the `Cube` (wgpu) backend.
//!
//! The host side (the `#[backend_extension]` impls) lives in the `pica` crate; this crate only
//! holds `#[cube(launch)]` kernels so that their compilation is isolated from the CPU build.
