//! Small fully connected networks with a split first layer.
//!
//! The deformation and colour MLPs take a per-row input (a vertex's positional encoding, a
//! Gaussian's feature and view direction) and a conditioning vector shared by every row (the
//! frame latent `h_t`, the pose code). Their first layer `W [x; c] + b` is computed as
//! `W_x x + (W_c c + b)` with the conditioning term evaluated once and broadcast: the same
//! function as an MLP on the concatenated input, without materialising `N` copies of `c`.

use crate::{Error, Result};
use burn::module::{Module, Param};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// `U(−a, a)` values from a seeded generator.
pub(crate) fn uniform(rng: &mut StdRng, n: usize, a: f32) -> Vec<f32> {
    (0..n)
        .map(|_| (rng.random::<f32>() * 2.0 - 1.0) * a)
        .collect()
}

/// A generator for one named part of the initialisation, so adding a part never reshuffles
/// another part's values.
pub(crate) fn part_rng(seed: u64, part: u64) -> StdRng {
    StdRng::seed_from_u64(seed ^ part.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// `y = x W + b`, `W [in, out]`.
#[derive(Module, Debug)]
pub struct Dense {
    pub weight: Param<Tensor<2>>,
    pub bias: Option<Param<Tensor<1>>>,
}

impl Dense {
    /// PyTorch's default `nn.Linear` init, `U(−1/√in, 1/√in)` for weight and bias; `zero`
    /// makes both exactly zero (an output layer that starts at 0).
    pub fn new(
        d_in: usize,
        d_out: usize,
        bias: bool,
        zero: bool,
        rng: &mut StdRng,
        device: &Device,
    ) -> Self {
        let a = if zero {
            0.0
        } else {
            1.0 / (d_in.max(1) as f32).sqrt()
        };
        let weight = Param::from_tensor(Tensor::from_data(
            TensorData::new(uniform(rng, d_in * d_out, a), [d_in, d_out]),
            device,
        ));
        let bias = bias.then(|| {
            Param::from_tensor(Tensor::from_data(
                TensorData::new(uniform(rng, d_out, a), [d_out]),
                device,
            ))
        });
        Self { weight, bias }
    }

    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let y = x.matmul(self.weight.val());
        match &self.bias {
            Some(b) => y + b.val().unsqueeze_dim(0),
            None => y,
        }
    }
}

/// Shapes of a [`ConditionedMlp`].
#[derive(Debug, Clone)]
pub struct MlpShape {
    /// Widths of the per-row input parts (concatenated, conceptually).
    pub d_points: Vec<usize>,
    /// Shared conditioning width (0 = none).
    pub d_cond: usize,
    pub hidden: usize,
    /// Hidden layers after the first one.
    pub layers: usize,
    pub d_out: usize,
    /// Start the output layer at exactly zero (the network outputs 0 at initialisation).
    pub zero_output: bool,
}

/// `out(relu(… relu(Σ_p x_p W_p + (W_c c + b))))`, see the module doc: the first layer takes
/// its per-row input in parts (no concatenation copy) and adds the bias and the conditioning
/// term as one broadcast row.
#[derive(Module, Debug)]
pub struct ConditionedMlp {
    pub first_inputs: Vec<Dense>,
    pub first_bias: Param<Tensor<1>>,
    pub first_cond: Option<Dense>,
    pub hidden: Vec<Dense>,
    pub output: Dense,
}

impl ConditionedMlp {
    pub fn new(shape: MlpShape, rng: &mut StdRng, device: &Device) -> Self {
        let d_in: usize = shape.d_points.iter().sum::<usize>() + shape.d_cond;
        // Every part of the first layer shares the fan-in of the concatenated input.
        let a = 1.0 / (d_in.max(1) as f32).sqrt();
        let mut first = |d: usize| Dense {
            weight: Param::from_tensor(Tensor::from_data(
                TensorData::new(uniform(rng, d * shape.hidden, a), [d, shape.hidden]),
                device,
            )),
            bias: None,
        };
        let first_inputs = shape.d_points.iter().map(|&d| first(d)).collect();
        let first_cond = (shape.d_cond > 0).then(|| first(shape.d_cond));
        let first_bias = Param::from_tensor(Tensor::from_data(
            TensorData::new(uniform(rng, shape.hidden, a), [shape.hidden]),
            device,
        ));
        let hidden = (0..shape.layers)
            .map(|_| Dense::new(shape.hidden, shape.hidden, true, false, rng, device))
            .collect();
        let output = Dense::new(
            shape.hidden,
            shape.d_out,
            true,
            shape.zero_output,
            rng,
            device,
        );
        Self {
            first_inputs,
            first_bias,
            first_cond,
            hidden,
            output,
        }
    }

    /// `parts` (each `[N, d_p]`, in the order of [`MlpShape::d_points`]), `cond [1, d_cond]`
    /// (ignored when the network has no conditioning) → `[N, d_out]` (no output activation).
    /// Errors when the parts do not match the network.
    pub fn forward(&self, parts: Vec<Tensor<2>>, cond: Option<Tensor<2>>) -> Result<Tensor<2>> {
        if parts.len() != self.first_inputs.len()
            || parts
                .iter()
                .zip(&self.first_inputs)
                .any(|(x, l)| x.dims()[1] != l.weight.val().dims()[0])
        {
            return Err(Error::invalid(
                "MLP input",
                format!(
                    "parts of widths {:?}, got {:?}",
                    self.first_inputs
                        .iter()
                        .map(|l| l.weight.val().dims()[0])
                        .collect::<Vec<_>>(),
                    parts.iter().map(|x| x.dims()).collect::<Vec<_>>()
                ),
            ));
        }
        let mut shift = self.first_bias.val().unsqueeze_dim::<2>(0);
        if let (Some(layer), Some(c)) = (&self.first_cond, cond) {
            shift = shift + layer.forward(c);
        }
        let mut h: Option<Tensor<2>> = None;
        for (x, layer) in parts.into_iter().zip(&self.first_inputs) {
            let y = x.matmul(layer.weight.val());
            h = Some(match h {
                Some(acc) => acc + y,
                None => y,
            });
        }
        let h = h.ok_or_else(|| Error::invalid("MLP input", "no input parts"))? + shift;
        let mut h = relu(h);
        for layer in &self.hidden {
            h = relu(layer.forward(h));
        }
        Ok(self.output.forward(h))
    }
}
