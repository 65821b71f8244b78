//! HOOD's cloth energies on Burn tensors (research note `anchor-hood.md` §4), so autodiff gives
//! gradients with respect to the positions **and** the material ρ.
//!
//! The incremental potential of one backward-Euler step (HOOD / PICA eq. 5) is
//! `E(x(t+1)) = E_stretch + E_bend + E_inertia + E_gravity + E_collision + E_friction`;
//! minimising it over `x(t+1)` is implicit Euler. [`incremental_potential`] evaluates every term
//! on tensors (any float dtype, any device); [`potential_and_gradient`] is the one-call f64 host
//! version with `∂E/∂x(t+1)`. Units: SI, y up, velocities per frame (m/frame), `dt` in seconds.
//!
//! Where pica departs from HOOD, deliberately: bending is measured from the rest mesh's dihedral
//! angles by default ([`BendingRest::Flat`] is HOOD's choice); collision and friction pair each
//! cloth vertex with the closest point on the body surface instead of the nearest face centroid
//! ([`contact`]); friction's quirks are resolved as listed in [`friction`]. The collision weight
//! defaults to HOOD's final ramped value 5·10⁵ with ε = 2 mm ([`CollisionParams`]).

pub mod bending;
pub mod collision;
pub mod contact;
pub mod friction;
pub mod inertia;
pub mod stretching;

pub use bending::{BendingRest, bending_energy, dihedral_angles, face_normals};
pub use collision::{CollisionParams, collision_energy};
pub use contact::{BodySurface, ContactTensors, Correspondence, closest_point_on_triangle};
pub use friction::{FrictionParams, friction_energy};
pub use inertia::{gravity_energy, inertia_energy};
pub use stretching::{deformation_gradient, stretching_energy};

use crate::cloth::garment::GarmentTensors;
use crate::cloth::{Material, THICKNESS};
use burn::tensor::{DType, Device, Int, Tensor, TensorCreationOptions, TensorData};
use serde::{Deserialize, Serialize};

/// Standard gravity, m/s² (HOOD `gravitational_energy.py`).
pub const GRAVITY: f64 = 9.81;
/// Cloth frame time step, s (30 fps).
pub const FRAME_DT: f64 = 1.0 / 30.0;

/// Rows `x[idx]` of a `[n, c]` tensor.
pub(crate) fn rows(x: &Tensor<2>, idx: &Tensor<1, Int>) -> Tensor<2> {
    x.clone().select(0, idx.clone())
}

/// Row-wise dot product of two `[n, 3]` tensors, `[n, 1]`.
pub(crate) fn dot_rows(a: &Tensor<2>, b: &Tensor<2>) -> Tensor<2> {
    (a.clone() * b.clone()).sum_dim(1)
}

/// Rows scaled to unit length.
pub(crate) fn unit_rows(v: Tensor<2>) -> Tensor<2> {
    let len = dot_rows(&v, &v).sqrt();
    v / len
}

/// Material ρ as four `[1]` tensors, so a loss can be differentiated with respect to each.
#[derive(Debug, Clone)]
pub struct MaterialTensors {
    /// Area density, kg/m².
    pub density: Tensor<1>,
    /// Lamé μ, Pa.
    pub lame_mu: Tensor<1>,
    /// Lamé λ, Pa.
    pub lame_lambda: Tensor<1>,
    /// Bending stiffness k, N·m.
    pub bending: Tensor<1>,
}

impl MaterialTensors {
    /// `material` on `device` with float dtype `dtype`.
    pub fn new(material: &Material, device: &Device, dtype: DType) -> Self {
        let [a, b, c, d] = material.to_array().map(f64::from);
        Self::from_f64([a, b, c, d], device, dtype)
    }

    /// From `[density, μ, λ, k]` in f64 (no f32 rounding, for gradient checks).
    pub fn from_f64(values: [f64; 4], device: &Device, dtype: DType) -> Self {
        let opts = TensorCreationOptions::new(device.clone()).with_dtype(dtype);
        let t = |v: f64| Tensor::<1>::from_data(TensorData::new(vec![v], [1]), opts.clone());
        Self {
            density: t(values[0]),
            lame_mu: t(values[1]),
            lame_lambda: t(values[2]),
            bending: t(values[3]),
        }
    }

    /// Every parameter marked as requiring gradients (the device must have autodiff).
    pub fn require_grad(self) -> Self {
        Self {
            density: self.density.require_grad(),
            lame_mu: self.lame_mu.require_grad(),
            lame_lambda: self.lame_lambda.require_grad(),
            bending: self.bending.require_grad(),
        }
    }
}

/// Settings of the incremental potential (everything but the garment, material and state).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PotentialParams {
    /// Time step, s.
    pub dt: f64,
    /// Gravity, m/s² (acting along −y).
    pub gravity: f64,
    /// Membrane thickness h, m.
    pub thickness: f64,
    /// Rest dihedral angles.
    pub bending_rest: BendingRest,
    pub collision: CollisionParams,
    pub friction: FrictionParams,
}

impl Default for PotentialParams {
    fn default() -> Self {
        Self {
            dt: FRAME_DT,
            gravity: GRAVITY,
            thickness: f64::from(THICKNESS),
            bending_rest: BendingRest::RestMesh,
            collision: CollisionParams::default(),
            friction: FrictionParams::default(),
        }
    }
}

/// The body during one step: positions at `t` and `t+1` (`[Vb, 3]`) and the cloth-body
/// correspondence found at the start of the step.
#[derive(Debug, Clone)]
pub struct BodyStep<'a> {
    pub y_t: Tensor<2>,
    pub y_next: Tensor<2>,
    pub contact: &'a ContactTensors,
}

/// The six terms of the incremental potential, each `[1]`.
#[derive(Debug, Clone)]
pub struct EnergyTerms {
    pub stretching: Tensor<1>,
    pub bending: Tensor<1>,
    pub inertia: Tensor<1>,
    pub gravity: Tensor<1>,
    pub collision: Tensor<1>,
    pub friction: Tensor<1>,
}

/// Host values of [`EnergyTerms`] (J).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EnergyValues {
    pub stretching: f64,
    pub bending: f64,
    pub inertia: f64,
    pub gravity: f64,
    pub collision: f64,
    pub friction: f64,
}

/// Names of the terms in the order of [`EnergyValues::to_array`].
pub const TERM_NAMES: [&str; 6] = [
    "stretching",
    "bending",
    "inertia",
    "gravity",
    "collision",
    "friction",
];

impl EnergyValues {
    pub fn to_array(&self) -> [f64; 6] {
        [
            self.stretching,
            self.bending,
            self.inertia,
            self.gravity,
            self.collision,
            self.friction,
        ]
    }

    pub fn total(&self) -> f64 {
        self.to_array().iter().sum()
    }
}

/// The value of a one-element tensor (NaN if it cannot be read).
pub(crate) fn scalar(t: &Tensor<1>) -> f64 {
    t.to_data()
        .convert::<f64>()
        .try_to_vec::<f64>()
        .map(|v| v[0])
        .unwrap_or(f64::NAN)
}

impl EnergyTerms {
    /// The sum of all terms, `[1]`.
    pub fn total(&self) -> Tensor<1> {
        self.stretching.clone()
            + self.bending.clone()
            + self.inertia.clone()
            + self.gravity.clone()
            + self.collision.clone()
            + self.friction.clone()
    }

    /// Reads every term back to the host.
    pub fn values(&self) -> EnergyValues {
        EnergyValues {
            stretching: scalar(&self.stretching),
            bending: scalar(&self.bending),
            inertia: scalar(&self.inertia),
            gravity: scalar(&self.gravity),
            collision: scalar(&self.collision),
            friction: scalar(&self.friction),
        }
    }
}

/// The incremental potential of one implicit-Euler step at the candidate `x_next` (`[V, 3]`),
/// from the state `x_t`, per-frame velocity `v_t = x(t) − x(t−1)` and, optionally, the body
/// (without one, collision and friction are zero). The entry point for training losses, the
/// material fit, evaluation and cross-checks against the native solver:
/// `terms.total()` is the potential, `terms.values()` the per-term values.
pub fn incremental_potential(
    garment: &GarmentTensors,
    material: &MaterialTensors,
    x_next: &Tensor<2>,
    x_t: &Tensor<2>,
    v_t: &Tensor<2>,
    body: Option<&BodyStep<'_>>,
    params: &PotentialParams,
) -> EnergyTerms {
    let stretching = stretching_energy(
        garment,
        x_next,
        &material.lame_mu,
        &material.lame_lambda,
        params.thickness,
    );
    let bending = bending_energy(garment, x_next, &material.bending, params.bending_rest);
    let inertia = inertia_energy(garment, x_next, x_t, v_t, &material.density, params.dt);
    let gravity = gravity_energy(garment, x_next, &material.density, params.gravity);
    let (collision, friction) = match body {
        Some(body) => (
            collision_energy(body.contact, x_next, &body.y_next, params.collision),
            friction_energy(
                garment,
                body.contact,
                x_next,
                x_t,
                &body.y_t,
                &body.y_next,
                &material.density,
                params.gravity,
                params.friction,
            ),
        ),
        None => (
            stretching.clone().zeros_like(),
            stretching.clone().zeros_like(),
        ),
    };
    EnergyTerms {
        stretching,
        bending,
        inertia,
        gravity,
        collision,
        friction,
    }
}

/// `[n, 3]` positions as a tensor on `device` with dtype `dtype`.
pub fn positions_tensor(p: &[glam::DVec3], device: &Device, dtype: DType) -> Tensor<2> {
    let data: Vec<f64> = p.iter().flat_map(|v| v.to_array()).collect();
    Tensor::from_data(
        TensorData::new(data, [p.len(), 3]),
        TensorCreationOptions::new(device.clone()).with_dtype(dtype),
    )
}

/// A `[n, 3]` tensor read back as f64 positions.
pub fn tensor_positions(t: &Tensor<2>) -> Vec<glam::DVec3> {
    let v: Vec<f64> = t
        .to_data()
        .convert::<f64>()
        .try_to_vec::<f64>()
        .unwrap_or_default();
    v.chunks_exact(3)
        .map(|c| glam::DVec3::new(c[0], c[1], c[2]))
        .collect()
}

/// The body during one step, as host data: positions at `t` and `t+1`, triangles, and the
/// cloth-body correspondence found at the start of the step.
#[derive(Debug, Clone, Copy)]
pub struct HostBodyStep<'a> {
    pub y_t: &'a [glam::DVec3],
    pub y_next: &'a [glam::DVec3],
    pub faces: &'a [[u32; 3]],
    pub correspondence: &'a Correspondence,
}

/// One-call host evaluation in f64 on the CPU autodiff backend: the terms of
/// [`incremental_potential`] and the gradient `∂total/∂x(t+1)` per vertex. The entry point for
/// cross-checks against the native solver's analytic gradients and for evaluation.
pub fn potential_and_gradient(
    garment: &crate::cloth::garment::Garment,
    material: &Material,
    x_next: &[glam::DVec3],
    x_t: &[glam::DVec3],
    v_t: &[glam::DVec3],
    body: Option<HostBodyStep<'_>>,
    params: &PotentialParams,
) -> crate::Result<(EnergyValues, Vec<glam::DVec3>)> {
    let nv = garment.vertex_count();
    for (name, p) in [("x_next", x_next), ("x_t", x_t), ("v_t", v_t)] {
        if p.len() != nv {
            return Err(crate::Error::invalid(
                "potential state",
                format!("{name} has {} vertices, the garment {nv}", p.len()),
            ));
        }
    }
    #[allow(deprecated)]
    let device = Device::ndarray().autodiff();
    let dtype = DType::F64;
    let g = garment.tensors(&device, dtype);
    let m = MaterialTensors::new(material, &device, dtype);
    let x = positions_tensor(x_next, &device, dtype).require_grad();
    let xt = positions_tensor(x_t, &device, dtype);
    let vt = positions_tensor(v_t, &device, dtype);
    let terms = match body {
        Some(b) => {
            if b.correspondence.len() != nv {
                return Err(crate::Error::invalid(
                    "correspondence",
                    format!("{} entries for {nv} cloth vertices", b.correspondence.len()),
                ));
            }
            if b.y_t.len() != b.y_next.len() {
                return Err(crate::Error::invalid(
                    "body step",
                    format!("{} vertices at t, {} at t+1", b.y_t.len(), b.y_next.len()),
                ));
            }
            BodySurface::new(b.y_next, b.faces)?;
            let contact =
                b.correspondence
                    .tensors(b.faces, params.friction.radius, &device, dtype)?;
            let step = BodyStep {
                y_t: positions_tensor(b.y_t, &device, dtype),
                y_next: positions_tensor(b.y_next, &device, dtype),
                contact: &contact,
            };
            incremental_potential(&g, &m, &x, &xt, &vt, Some(&step), params)
        }
        None => incremental_potential(&g, &m, &x, &xt, &vt, None, params),
    };
    let values = terms.values();
    let grads = terms.total().backward();
    let grad = x
        .grad(&grads)
        .map(|t| tensor_positions(&t))
        .ok_or_else(|| crate::Error::invalid("potential", "no gradient w.r.t. x(t+1)"))?;
    Ok((values, grad))
}
