//! [`BodyModel`]: a skinned, blend-shaped body in the SMPL-X `.npz` layout.
//!
//! Keys (research note `anchor-avatars-formats.md` §1b): `v_template (V,3)`, `f (F,3)`,
//! `shapedirs (V,3,S)`, `posedirs (V,3,9(J-1))`, `J_regressor (J,V)`, `weights (V,J)`,
//! `kintree_table (2,J)`. SMPL-X files keep expression directions inside `shapedirs` after the
//! first 300 (10 in v1.0 files); pica's own files store them as `expressiondirs (V,3,E)`.
//! Joint names are stored as UTF-8 text in a uint8 array `joint_names` (one per line).

use crate::io::npz::{NpzArchive, NpzOut};
use crate::{Error, Result};
use ndarray::{Array2, Array3, Axis, Ix2, Ix3, s};
use std::path::Path;

/// A body model: template, blend shapes, joint regressor, skinning weights and kinematic tree.
#[derive(Debug, Clone)]
pub struct BodyModel {
    /// Rest-pose template vertices, metres, Y up: (V, 3).
    pub v_template: Array2<f32>,
    /// Triangles.
    pub faces: Vec<[u32; 3]>,
    /// Identity shape directions: (V, 3, S); S may be 0.
    pub shapedirs: Array3<f32>,
    /// Expression directions: (V, 3, E); E may be 0.
    pub exprdirs: Array3<f32>,
    /// Pose-corrective directions over the 9(J-1) entries of (R_k − I), k ≥ 1: (V, 3, 9(J−1));
    /// `None` when the model has no pose correctives.
    pub posedirs: Option<Array3<f32>>,
    /// Joint regressor: (J, V), joints = J_regressor · v_shaped.
    pub j_regressor: Array2<f32>,
    /// Linear-blend-skinning weights: (V, J), rows sum to 1.
    pub weights: Array2<f32>,
    /// Parent of each joint (−1 for the root); parents precede children.
    pub parents: Vec<i32>,
    /// Joint names (may be empty when the file has none).
    pub joint_names: Vec<String>,
}

impl BodyModel {
    pub fn vertex_count(&self) -> usize {
        self.v_template.nrows()
    }

    pub fn joint_count(&self) -> usize {
        self.parents.len()
    }

    pub fn num_betas(&self) -> usize {
        self.shapedirs.shape()[2]
    }

    pub fn num_expressions(&self) -> usize {
        self.exprdirs.shape()[2]
    }

    /// Checks every shape and index invariant; `source` names the file (or origin) in errors.
    pub fn validate(&self, source: &Path) -> Result<()> {
        let v = self.vertex_count();
        let j = self.joint_count();
        let bad = |field: &str, expected: String| Err(Error::format(source, field, expected));
        if self.v_template.ncols() != 3 {
            return bad(
                "v_template",
                format!("shape (V, 3), found {:?}", self.v_template.shape()),
            );
        }
        if j == 0 {
            return bad("kintree_table", "at least one joint".into());
        }
        if let Some((i, f)) = self
            .faces
            .iter()
            .enumerate()
            .find(|(_, f)| f.iter().any(|&x| x as usize >= v))
        {
            return bad("f", format!("vertex indices < {v}, face {i} is {f:?}"));
        }
        for (name, a) in [
            ("shapedirs", &self.shapedirs),
            ("expressiondirs", &self.exprdirs),
        ] {
            if a.shape()[0] != v || a.shape()[1] != 3 {
                return bad(name, format!("shape ({v}, 3, *), found {:?}", a.shape()));
            }
        }
        if let Some(p) = &self.posedirs {
            let want = [v, 3, 9 * (j - 1)];
            if p.shape() != want {
                return bad(
                    "posedirs",
                    format!(
                        "shape {want:?} (9 per non-root joint), found {:?}",
                        p.shape()
                    ),
                );
            }
        }
        if self.j_regressor.shape() != [j, v] {
            return bad(
                "J_regressor",
                format!("shape ({j}, {v}), found {:?}", self.j_regressor.shape()),
            );
        }
        if self.weights.shape() != [v, j] {
            return bad(
                "weights",
                format!("shape ({v}, {j}), found {:?}", self.weights.shape()),
            );
        }
        for (k, &p) in self.parents.iter().enumerate() {
            let ok = if k == 0 {
                p == -1
            } else {
                p >= 0 && (p as usize) < k
            };
            if !ok {
                return bad(
                    "kintree_table",
                    format!(
                        "joint 0 as root (parent −1) and every other joint's parent before it; joint {k} has parent {p}"
                    ),
                );
            }
        }
        if !self.joint_names.is_empty() && self.joint_names.len() != j {
            return bad(
                "joint_names",
                format!("{j} names, found {}", self.joint_names.len()),
            );
        }
        Ok(())
    }

    /// Loads a model in the SMPL-X `.npz` layout (f32 or f64; pickled entries are ignored;
    /// `shapedirs`, `posedirs`, `expressiondirs`, `joint_names` are optional).
    pub fn load_npz(path: impl AsRef<Path>) -> Result<Self> {
        Self::read_npz(&mut NpzArchive::open(path)?)
    }

    /// [`Self::load_npz`] from an open archive, under its current prefix (a portable avatar file
    /// holds its body model as `body_model.*`).
    pub fn read_npz(npz: &mut NpzArchive) -> Result<Self> {
        let path = &npz.path().to_path_buf();
        let v_template = npz.f32("v_template")?;
        npz.check_shape("v_template", &v_template, &[None, Some(3)])?;
        let v_template = v_template.into_dimensionality::<Ix2>().expect("checked");
        let nv = v_template.nrows();

        let f = npz.i64("f")?;
        npz.check_shape("f", &f, &[None, Some(3)])?;
        let mut faces = Vec::with_capacity(f.shape()[0]);
        for row in f.rows() {
            let tri = [row[0], row[1], row[2]];
            if tri.iter().any(|&x| x < 0 || x as usize >= nv) {
                return Err(Error::format(
                    path,
                    npz.key("f"),
                    format!("vertex indices in [0, {nv}), found {tri:?}"),
                ));
            }
            faces.push([tri[0] as u32, tri[1] as u32, tri[2] as u32]);
        }

        let kin = npz.i64("kintree_table")?;
        npz.check_shape("kintree_table", &kin, &[Some(2), None])?;
        let nj = kin.shape()[1];
        // Row 0 holds parents; the root's entry is a sentinel (−1 or a large unsigned value).
        let parents: Vec<i32> = (0..nj)
            .map(|k| {
                let p = kin[[0, k]];
                if k == 0 || p < 0 || p >= nj as i64 {
                    -1
                } else {
                    p as i32
                }
            })
            .collect();

        let j_regressor = npz.f32("J_regressor")?;
        npz.check_shape("J_regressor", &j_regressor, &[Some(nj), Some(nv)])?;
        let weights = npz.f32("weights")?;
        npz.check_shape("weights", &weights, &[Some(nv), Some(nj)])?;

        let shapedirs_all = match npz.f32_opt("shapedirs")? {
            Some(a) => {
                npz.check_shape("shapedirs", &a, &[Some(nv), Some(3), None])?;
                a.into_dimensionality::<Ix3>().expect("checked")
            }
            None => Array3::zeros((nv, 3, 0)),
        };
        let (shapedirs, exprdirs) = match npz.f32_opt("expressiondirs")? {
            Some(e) => {
                npz.check_shape("expressiondirs", &e, &[Some(nv), Some(3), None])?;
                (
                    shapedirs_all,
                    e.into_dimensionality::<Ix3>().expect("checked"),
                )
            }
            None => {
                // SMPL-X v1.1: 300 shape + 100 expression; v1.0: 10 + 10.
                let split = match shapedirs_all.shape()[2] {
                    400 => 300,
                    20 if nj == 55 => 10,
                    n => n,
                };
                (
                    shapedirs_all.slice(s![.., .., ..split]).to_owned(),
                    shapedirs_all.slice(s![.., .., split..]).to_owned(),
                )
            }
        };
        let posedirs = match npz.f32_opt("posedirs")? {
            Some(p) => {
                npz.check_shape("posedirs", &p, &[Some(nv), Some(3), Some(9 * (nj - 1))])?;
                Some(p.into_dimensionality::<Ix3>().expect("checked"))
            }
            None => None,
        };
        let joint_names = if npz.has("joint_names") {
            npz.text("joint_names")?
                .lines()
                .map(str::to_string)
                .collect()
        } else {
            Vec::new()
        };
        let model = BodyModel {
            v_template,
            faces,
            shapedirs,
            exprdirs,
            posedirs,
            j_regressor: j_regressor.into_dimensionality::<Ix2>().expect("checked"),
            weights: weights.into_dimensionality::<Ix2>().expect("checked"),
            parents,
            joint_names,
        };
        model.validate(path)?;
        Ok(model)
    }

    /// Writes the model in pica's `.npz` layout (SMPL-X keys, f32; see the module docs).
    pub fn save_npz(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        self.validate(path)?;
        let mut out = NpzOut::create(path)?;
        self.write_npz(&mut out)?;
        out.finish()?;
        Ok(())
    }

    /// Adds the arrays of [`Self::save_npz`] to `out` under its current prefix.
    pub fn write_npz(&self, out: &mut NpzOut) -> Result<()> {
        out.add("v_template", &self.v_template)?;
        let f = Array2::from_shape_fn((self.faces.len(), 3), |(i, k)| self.faces[i][k]);
        out.add("f", &f)?;
        out.add("shapedirs", &self.shapedirs)?;
        out.add("expressiondirs", &self.exprdirs)?;
        if let Some(p) = &self.posedirs {
            out.add("posedirs", p)?;
        }
        out.add("J_regressor", &self.j_regressor)?;
        out.add("weights", &self.weights)?;
        let nj = self.joint_count();
        let kin = Array2::from_shape_fn((2, nj), |(r, k)| {
            if r == 0 {
                self.parents[k] as i64
            } else {
                k as i64
            }
        });
        out.add("kintree_table", &kin)?;
        if !self.joint_names.is_empty() {
            out.add_text("joint_names", &self.joint_names.join("\n"))?;
        }
        Ok(())
    }

    /// Rest joints of the template: J_regressor · v_template, (J, 3).
    pub fn rest_joints(&self) -> Array2<f32> {
        self.j_regressor.dot(&self.v_template)
    }

    /// Rest position of joint `k` for shape `betas` and expression `expression` (host, f64):
    /// `J_k = Σ_v 𝒥_kv (T̄_v + Σ_s β_s S_vs + Σ_e ψ_e E_ve)`. Coefficients beyond the model's
    /// spaces are ignored, missing ones are zero.
    pub fn shaped_joint(&self, k: usize, betas: &[f32], expression: &[f32]) -> [f64; 3] {
        let mut out = [0.0f64; 3];
        let nb = betas.len().min(self.num_betas());
        let ne = expression.len().min(self.num_expressions());
        for (vi, &w) in self.j_regressor.row(k).iter().enumerate() {
            if w == 0.0 {
                continue;
            }
            for (c, o) in out.iter_mut().enumerate() {
                let mut p = self.v_template[[vi, c]] as f64;
                for (s, &b) in betas[..nb].iter().enumerate() {
                    p += b as f64 * self.shapedirs[[vi, c, s]] as f64;
                }
                for (e, &x) in expression[..ne].iter().enumerate() {
                    p += x as f64 * self.exprdirs[[vi, c, e]] as f64;
                }
                *o += w as f64 * p;
            }
        }
        out
    }

    /// Per-vertex shape offsets `Σ_s β_s S_vs`, (V, 3): what [`crate::body::lbs()`] adds to the
    /// template for shape `betas` (missing coefficients are zero). `betas` must be finite and
    /// at most [`BodyModel::num_betas`] long; errors name the coefficients `betas`.
    pub fn shape_offsets(&self, betas: &[f32]) -> Result<Array2<f32>> {
        let ns = self.num_betas();
        if betas.len() > ns {
            return Err(Error::invalid(
                "betas",
                format!(
                    "at most {ns} coefficients (the model's shape directions), got {}",
                    betas.len()
                ),
            ));
        }
        if let Some(i) = betas.iter().position(|b| !b.is_finite()) {
            return Err(Error::invalid(
                "betas",
                format!("finite coefficients, coefficient {i} is {}", betas[i]),
            ));
        }
        let mut out = Array2::<f32>::zeros((self.vertex_count(), 3));
        for (s, &b) in betas.iter().enumerate() {
            if b != 0.0 {
                out.scaled_add(b, &self.shapedirs.slice(s![.., .., s]));
            }
        }
        Ok(out)
    }

    /// The model re-centred on shape `betas`: its template is the shaped rest body
    /// `v_template + Σ_s β_s S_s` (so [`BodyModel::rest_joints`] and
    /// [`BodyModel::template_mesh`] are the shaped rest joints `J_regressor · v_shaped` and
    /// surface), everything else is unchanged. Shape coefficients `β'` on the result give the
    /// body of `β + β'` on `self`, so pose it with zero betas. All-zero (or empty) `betas`
    /// return an exact copy. Errors as [`BodyModel::shape_offsets`].
    pub fn shaped(&self, betas: &[f32]) -> Result<BodyModel> {
        let offsets = self.shape_offsets(betas)?;
        let mut m = self.clone();
        // Skipped for zero shape so that the copy is bit-exact (`-0.0 + 0.0` is `+0.0`).
        if betas.iter().any(|&b| b != 0.0) {
            m.v_template += &offsets;
        }
        Ok(m)
    }

    /// The template as a [`crate::geometry::Mesh`].
    pub fn template_mesh(&self) -> crate::geometry::Mesh {
        let positions = self
            .v_template
            .axis_iter(Axis(0))
            .map(|r| glam::Vec3::new(r[0], r[1], r[2]))
            .collect();
        crate::geometry::Mesh::new(positions, self.faces.clone()).expect("validated model")
    }
}
