//! Backend selection: Burn's ndarray CPU backend (default, tests) or wgpu (feature `wgpu`).

#![allow(deprecated)] // burn 0.22 marks NdArray deprecated in favour of Flex; the design card names ndarray.

use crate::config::{BackendKind, RuntimeConfig};
use crate::{Error, Result};
use burn::tensor::Device;

/// The device for `kind`, without autodiff. Errors clearly when the backend is unavailable.
pub fn device(kind: BackendKind) -> Result<Device> {
    match kind {
        BackendKind::Ndarray => Ok(Device::ndarray()),
        BackendKind::Wgpu => wgpu_device(),
    }
}

/// The device for `kind` with autodiff enabled (for training).
pub fn autodiff_device(kind: BackendKind) -> Result<Device> {
    Ok(device(kind)?.autodiff())
}

#[cfg(feature = "wgpu")]
fn wgpu_device() -> Result<Device> {
    use std::sync::OnceLock;
    static DEVICE: OnceLock<std::result::Result<Device, String>> = OnceLock::new();
    DEVICE
        .get_or_init(|| match Device::wgpu_options().init() {
            Ok(device) => Ok(device),
            // The default runtime was already registered in this process (by a host
            // application, or a CubeCL client made on the default device first): reuse it,
            // as `init` cannot reconfigure it. burn reports this only as a message.
            Err(e) if e.to_string().contains("already initialized") => {
                Ok(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice))
            }
            Err(e) => Err(format!(
                "no usable wgpu adapter ({e}); install a Vulkan, Metal or DX12 driver \
                 (on Debian: mesa-vulkan-drivers libvulkan1) or set runtime.backend = \"ndarray\""
            )),
        })
        .clone()
        .map_err(Error::Backend)
}

#[cfg(not(feature = "wgpu"))]
fn wgpu_device() -> Result<Device> {
    Err(Error::Backend(
        "this pica was built without the `wgpu` feature; rebuild with `cargo build --release \
         --features wgpu` or set runtime.backend = \"ndarray\""
            .into(),
    ))
}

/// Applies the runtime settings that are process-wide: the rayon thread count and the seed.
/// Safe to call more than once (later thread counts are ignored once the pool exists).
pub fn init_runtime(runtime: &RuntimeConfig, device: &Device) {
    if runtime.threads > 0 {
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(runtime.threads)
            .build_global();
    }
    device.seed(runtime.seed);
}

/// The inner-backend primitive of an `Autodiff` tensor (for the `Autodiff` halves of pica's
/// backend extensions, `splat` and `ops`).
pub(crate) fn autodiff_inner<B, C>(
    t: burn::backend::tensor::FloatTensor<burn::backend::Autodiff<B, C>>,
) -> burn::backend::tensor::FloatTensor<B>
where
    B: burn::backend::Backend,
    C: burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy,
{
    <burn::backend::Autodiff<B, C> as burn::backend::AutodiffBackend>::inner(t)
}

/// An inner-backend primitive as an untracked `Autodiff` tensor (a constant of the graph).
pub(crate) fn autodiff_lift<B, C>(
    t: burn::backend::tensor::FloatTensor<B>,
) -> burn::backend::tensor::FloatTensor<burn::backend::Autodiff<B, C>>
where
    B: burn::backend::Backend,
    C: burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy,
{
    <burn::backend::Autodiff<B, C> as burn::backend::AutodiffBackend>::from_inner(t)
}
