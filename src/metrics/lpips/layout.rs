//! The torchvision feature trunks LPIPS taps (Zhang et al. 2018, `lpips/pretrained_networks.py`).
//!
//! - AlexNet (`torchvision.models.alexnet().features`): conv 11×11/4 pad 2 → ReLU (tap relu1) →
//!   maxpool 3/2 → conv 5×5 pad 2 → ReLU (relu2) → maxpool 3/2 → conv 3×3 pad 1 → ReLU (relu3) →
//!   conv 3×3 → ReLU (relu4) → conv 3×3 → ReLU (relu5).
//! - VGG16 (`torchvision.models.vgg16().features`): blocks of 2, 2, 3, 3, 3 convs 3×3 pad 1 + ReLU
//!   separated by maxpool 2/2; taps after the last ReLU of each block (relu1_2, relu2_2, relu3_3,
//!   relu4_3, relu5_3).
//!
//! Channel widths are not fixed here: they are read from the weight file, so a channel-reduced
//! trunk with the same layer layout loads too (the CI check of the VGG code path uses one).

/// One step of a trunk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// A square convolution followed by a ReLU.
    Conv {
        kernel: usize,
        stride: usize,
        padding: usize,
    },
    /// Max pooling without padding, floor mode.
    Pool { kernel: usize, stride: usize },
    /// The current activation is an LPIPS feature layer.
    Tap,
}

const fn conv(kernel: usize, stride: usize, padding: usize) -> Stage {
    Stage::Conv {
        kernel,
        stride,
        padding,
    }
}
const CONV3: Stage = conv(3, 1, 1);
const POOL2: Stage = Stage::Pool {
    kernel: 2,
    stride: 2,
};
const POOL3: Stage = Stage::Pool {
    kernel: 3,
    stride: 2,
};
use Stage::Tap;

/// AlexNet up to relu5.
pub const ALEX: &[Stage] = &[
    conv(11, 4, 2),
    Tap,
    POOL3,
    conv(5, 1, 2),
    Tap,
    POOL3,
    CONV3,
    Tap,
    CONV3,
    Tap,
    CONV3,
    Tap,
];

/// VGG16 up to relu5_3.
pub const VGG16: &[Stage] = &[
    CONV3, CONV3, Tap, POOL2, CONV3, CONV3, Tap, POOL2, CONV3, CONV3, CONV3, Tap, POOL2, CONV3,
    CONV3, CONV3, Tap, POOL2, CONV3, CONV3, CONV3, Tap,
];

/// The smallest input side for which every stage of `layout` has a non-empty output.
pub fn min_input_size(layout: &[Stage]) -> usize {
    (1..4096)
        .find(|&n| output_size(layout, n).is_some())
        .unwrap_or(usize::MAX)
}

/// The spatial size after all stages for an input side `n`, `None` when a stage empties it.
pub fn output_size(layout: &[Stage], mut n: usize) -> Option<usize> {
    for stage in layout {
        n = match *stage {
            Stage::Conv {
                kernel,
                stride,
                padding,
            } => (n + 2 * padding).checked_sub(kernel)? / stride + 1,
            Stage::Pool { kernel, stride } => n.checked_sub(kernel)? / stride + 1,
            Stage::Tap => n,
        };
    }
    Some(n)
}
