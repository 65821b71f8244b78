//! [`ClothModel`]: a garment's rest state prepared for the solver — per-face StVK rest data,
//! per-hinge bending rest data, lumped masses, and the sparsity pattern of its Hessian.

use super::bending::HingeRest;
use super::linalg::BlockSparse;
use super::stvk::FaceRest;
use super::topology::oriented_hinges;
use crate::cloth::{Material, THICKNESS};
use crate::{Error, Result};
use glam::DVec3;

/// The material in f64, as the solver uses it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverMaterial {
    /// Area density, kg/m².
    pub density: f64,
    /// Lamé μ, Pa.
    pub mu: f64,
    /// Lamé λ, Pa.
    pub lambda: f64,
    /// Bending stiffness k, N·m.
    pub bending: f64,
    /// Membrane thickness h, m.
    pub thickness: f64,
}

impl From<&Material> for SolverMaterial {
    fn from(m: &Material) -> Self {
        Self {
            density: m.density as f64,
            mu: m.lame_mu as f64,
            lambda: m.lame_lambda as f64,
            bending: m.bending as f64,
            thickness: THICKNESS as f64,
        }
    }
}

/// A garment's rest state and the precomputed data of every energy element.
#[derive(Debug, Clone)]
pub struct ClothModel {
    pub faces: Vec<[usize; 3]>,
    pub rest: Vec<DVec3>,
    pub face_rest: Vec<FaceRest>,
    pub hinges: Vec<HingeRest>,
    /// Lumped vertex masses `m_i = density · Σ_{f ∋ i} A_f / 3` (HOOD `get_vertex_mass`), kg.
    pub masses: Vec<f64>,
    pub material: SolverMaterial,
    pattern: BlockSparse,
    pub(crate) face_slots: Vec<[usize; 9]>,
    pub(crate) hinge_slots: Vec<[usize; 16]>,
}

impl ClothModel {
    /// Prepares `rest`/`faces` with `material`; `flat_rest_bending` uses HOOD's θ̄ = 0 instead
    /// of the rest mesh's dihedral angles. Errors on degenerate faces or unused input.
    pub fn new(
        rest: Vec<DVec3>,
        faces: Vec<[usize; 3]>,
        material: &Material,
        flat_rest_bending: bool,
    ) -> Result<Self> {
        material.validate()?;
        let n = rest.len();
        if faces.is_empty() {
            return Err(Error::invalid("cloth mesh", "it has no faces"));
        }
        if let Some(i) = rest.iter().position(|p| !p.is_finite()) {
            return Err(Error::invalid(
                "cloth mesh",
                format!("vertex {i} is not finite"),
            ));
        }
        let mut face_rest = Vec::with_capacity(faces.len());
        for (fi, f) in faces.iter().enumerate() {
            if f.iter().any(|&v| v >= n) {
                return Err(Error::invalid(
                    "cloth mesh",
                    format!("face {fi} = {f:?} indexes past the {n} vertices"),
                ));
            }
            let fr = FaceRest::new(f.map(|v| rest[v])).ok_or_else(|| {
                Error::invalid(
                    "cloth mesh",
                    format!("face {fi} = {f:?} is degenerate (zero area) in the rest state"),
                )
            })?;
            face_rest.push(fr);
        }
        let material = SolverMaterial::from(material);
        let mut masses = vec![0.0; n];
        for (f, fr) in faces.iter().zip(&face_rest) {
            for &v in f {
                masses[v] += material.density * fr.area / 3.0;
            }
        }
        if let Some(i) = masses.iter().position(|&m| m <= 0.0) {
            return Err(Error::invalid(
                "cloth mesh",
                format!("vertex {i} belongs to no face (zero mass)"),
            ));
        }
        let areas: Vec<f64> = face_rest.iter().map(|f| f.area).collect();
        let hinges: Vec<HingeRest> = oriented_hinges(&rest, &faces)?
            .iter()
            .map(|h| HingeRest::new(h, &rest, &areas, flat_rest_bending))
            .collect();
        let pairs = faces
            .iter()
            .flat_map(|f| [(f[0], f[1]), (f[1], f[2]), (f[0], f[2])])
            .chain(hinges.iter().map(|h| (h.vertices[2], h.vertices[3])));
        let pattern = BlockSparse::with_pattern(n, pairs.collect::<Vec<_>>());
        let slot = |i: usize, j: usize| pattern.slot(i, j).expect("pattern holds element pairs");
        let face_slots = faces
            .iter()
            .map(|f| std::array::from_fn(|k| slot(f[k / 3], f[k % 3])))
            .collect();
        let hinge_slots = hinges
            .iter()
            .map(|h| std::array::from_fn(|k| slot(h.vertices[k / 4], h.vertices[k % 4])))
            .collect();
        Ok(Self {
            faces,
            rest,
            face_rest,
            hinges,
            masses,
            material,
            pattern,
            face_slots,
            hinge_slots,
        })
    }

    /// The same garment with another material: masses rescaled by the density ratio, the
    /// rest data kept (it does not depend on ρ).
    pub fn with_material(&self, material: &Material) -> Result<Self> {
        material.validate()?;
        let material = SolverMaterial::from(material);
        let ratio = material.density / self.material.density;
        Ok(Self {
            masses: self.masses.iter().map(|m| m * ratio).collect(),
            material,
            ..self.clone()
        })
    }

    pub fn vertex_count(&self) -> usize {
        self.rest.len()
    }

    /// An empty Hessian with this model's sparsity pattern.
    pub fn hessian_storage(&self) -> BlockSparse {
        let mut h = self.pattern.clone();
        h.clear();
        h
    }
}
