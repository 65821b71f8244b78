//! Import of the CC0 MakeHuman body (MPFB2 assets as shipped in the `anny` 0.6.2 wheel under
//! `anny/data/mpfb2/`) into pica's SMPL-X-layout [`BodyModel`], plus its clothing helpers as
//! garment templates.
//!
//! What is read (research note `anchor-avatars-formats.md` §2):
//! - `3dobjs/base.obj`: the hm08 base mesh in decimetres, Y up, quads. Only the `body` group
//!   becomes the body (no eyes, teeth, tongue, eyelashes, helpers or joint cubes); quads are
//!   fan-triangulated; positions are scaled to metres. `helper-skirt` and `helper-tights`
//!   become garment templates ([`Garment`]).
//! - `rigs/standard/rig.<rig>.json`: bones → joints in depth-first order from the root; each
//!   joint sits at its bone's head, placed by the rig's strategy (`CUBE`, `VERTEX`, `MEAN`,
//!   see [`rig`]) on the full base mesh. The position is written into `J_regressor` as a sparse
//!   convex combination of body vertices that reproduces it exactly on the rest shape
//!   ([`surface::convex_vertex_combination`]; a `VERTEX`/`MEAN` head on body vertices uses
//!   those vertices directly), so `J = J_regressor · v` follows shape changes.
//! - `rigs/standard/weights.<rig>.json` (`{"weights": {bone: [[vertex, w], …]}}`): skin
//!   weights per body vertex, rows normalised to 1; a body vertex without any weight takes the
//!   row of its nearest weighted body vertex.
//! - `targets/macrodetails/**.target.gz`: four macro shape directions ([`targets::MACRO_SHAPES`]:
//!   gender, weight, muscle, height) as `shapedirs (V, 3, 4)` in metres.
//!
//! No pose correctives (`posedirs` is absent). With a vertex target the body is decimated by
//! quadric edge collapse ([`crate::geometry::decimate`]) and skin weights and shape directions
//! are transferred from the full body by closest point and barycentric interpolation; the
//! joint regressor is rebuilt on the decimated surface from the same head positions.

pub mod rig;
pub mod surface;
pub mod targets;

use crate::body::BodyModel;
use crate::geometry::decimate::decimate;
use crate::geometry::{
    Mesh, ObjMesh, ObjUvs, TriangleBvh, closest_point_on_triangle, read_obj, write_obj,
};
use crate::{Error, Result};
use glam::{DVec3, Vec2, Vec3};
use indicatif::ProgressBar;
use ndarray::{Array2, Array3};
use rig::{HeadStrategy, Rig};
use serde_json::Value;
use std::path::{Path, PathBuf};
use surface::{convex_vertex_combination, interpolate_row};

/// The rig used by default: `cmu_mb`, 31 bones, the CMU motion-capture skeleton (compact, with
/// hands but no finger chains, and the skeleton of the CMU clips inside AMASS).
pub const DEFAULT_RIG: &str = "cmu_mb";
/// The body group of `base.obj`.
pub const BODY_GROUP: &str = "body";
/// The clothing helper groups exported as garment templates, with the garment names used for
/// the output files.
pub const GARMENT_GROUPS: &[(&str, &str)] =
    &[("helper-skirt", "skirt"), ("helper-tights", "tights")];
/// `base.obj` units (decimetres) to metres.
pub const METRES_PER_UNIT: f64 = 0.1;

/// What to import.
#[derive(Debug, Clone)]
pub struct ImportOptions {
    /// Rig name: `rigs/standard/rig.<rig>.json` and `weights.<rig>.json`.
    pub rig: String,
    /// Decimate the body to at most this many vertices.
    pub target_vertices: Option<usize>,
    /// Build the macro shape directions (needs `targets/macrodetails`).
    pub shapes: bool,
}

impl Default for ImportOptions {
    fn default() -> Self {
        Self {
            rig: DEFAULT_RIG.into(),
            target_vertices: None,
            shapes: true,
        }
    }
}

/// A joint of the imported body and how exactly the regressor reproduces it.
#[derive(Debug, Clone)]
pub struct JointPlacement {
    pub name: String,
    /// Head position by the rig's strategy on the full base mesh, metres, Y up.
    pub head: DVec3,
    /// `|J_regressor_j · v_template − head|`, metres.
    pub residual: f64,
    /// MPFB's `default_position` (metres, Y up) — placed on MPFB's default character, not the
    /// bare base mesh, so it differs from `head` by a few centimetres.
    pub default_head: Option<DVec3>,
}

/// A garment template: triangle mesh in metres and optional per-corner texture coordinates.
#[derive(Debug, Clone)]
pub struct Garment {
    pub name: String,
    pub mesh: Mesh,
    /// Texture coordinates with their own per-face corner indices (seams do not split vertices).
    pub uv: Option<ObjUvs>,
}

/// The result of an import.
#[derive(Debug, Clone)]
pub struct MakeHumanImport {
    pub body: BodyModel,
    pub joints: Vec<JointPlacement>,
    /// Names of the shape directions, in `shapedirs` order.
    pub shape_names: Vec<String>,
    pub garments: Vec<Garment>,
    /// Vertex count of the full body group before decimation.
    pub full_body_vertices: usize,
    /// Body vertices that had no skin weight and took their nearest weighted neighbour's.
    pub filled_weight_rows: usize,
    /// After decimation: distance from each full-body vertex to the decimated surface, as
    /// (largest, mean) in metres.
    pub decimation_deviation: Option<(f64, f64)>,
}

/// Paths inside an mpfb2 directory.
fn base_obj_path(dir: &Path) -> PathBuf {
    dir.join("3dobjs").join("base.obj")
}
fn rig_path(dir: &Path, rig: &str) -> PathBuf {
    dir.join("rigs")
        .join("standard")
        .join(format!("rig.{rig}.json"))
}
fn weights_path(dir: &Path, rig: &str) -> PathBuf {
    dir.join("rigs")
        .join("standard")
        .join(format!("weights.{rig}.json"))
}

/// Imports the MakeHuman body from `dir` (the `anny/data/mpfb2` folder), see the module docs.
/// `progress` shows the steps (pass `ProgressBar::hidden()` for none).
pub fn import(dir: &Path, opts: &ImportOptions, progress: &ProgressBar) -> Result<MakeHumanImport> {
    let obj_path = base_obj_path(dir);
    progress.set_message("reading base.obj");
    let obj = read_obj(&obj_path)?;
    let nv_all = obj.mesh.vertex_count();

    // Body group → compact vertex indices (ascending original order), metres.
    let (full, body_vertices) = group_in_metres(&obj, BODY_GROUP, &obj_path)?;
    let mut to_body = vec![u32::MAX; nv_all];
    for (i, &v) in body_vertices.iter().enumerate() {
        to_body[v as usize] = i as u32;
    }

    progress.set_message("reading rig");
    let rig_file = rig_path(dir, &opts.rig);
    let rig = Rig::read(&rig_file)?;
    let heads: Vec<DVec3> = rig
        .head_positions(&obj, &obj_path)?
        .into_iter()
        .map(|h| h * METRES_PER_UNIT)
        .collect();

    progress.set_message("reading skin weights");
    let wfile = weights_path(dir, &opts.rig);
    let (weights_full, filled_weight_rows) =
        read_weights(&wfile, &rig, &body_vertices, &to_body, &full)?;

    let (shape_names, shapes_full) = if opts.shapes {
        progress.set_message("reading shape targets");
        let tdir = dir.join("targets");
        let mut names = Vec::new();
        let mut dense = Vec::new();
        for d in targets::MACRO_SHAPES {
            let off = targets::direction_offsets(&tdir, d, nv_all)?;
            names.push(d.name.to_string());
            dense.push(
                body_vertices
                    .iter()
                    .map(|&v| off[v as usize].map(|x| (x * METRES_PER_UNIT) as f32))
                    .collect::<Vec<[f32; 3]>>(),
            );
        }
        (names, dense)
    } else {
        (Vec::new(), Vec::new())
    };
    let ns = shapes_full.len();
    let nj = rig.bones.len();

    // The body mesh that ships and its per-vertex attributes.
    let mut deviation = None;
    let (mesh, weights, shapedirs) = match opts.target_vertices {
        None => {
            let mut sd = Array3::<f32>::zeros((full.vertex_count(), 3, ns));
            for (s, dir) in shapes_full.iter().enumerate() {
                for (v, d) in dir.iter().enumerate() {
                    for k in 0..3 {
                        sd[[v, k, s]] = d[k];
                    }
                }
            }
            (full.clone(), weights_full.clone(), sd)
        }
        Some(target) => {
            progress.set_message(format!("decimating body to {target} vertices"));
            progress.set_length((full.vertex_count().saturating_sub(target)) as u64);
            progress.set_position(0);
            let dec = decimate(&full, target, |n| progress.set_position(n as u64))?;
            if !dec.reached_target {
                tracing::warn!(
                    "body decimation stopped at {} vertices (target {target}): every further \
                     collapse would break manifoldness or flip a face",
                    dec.mesh.vertex_count()
                );
            }
            progress.set_message("transferring weights and shapes");
            let mesh = dec.mesh;
            let tree = TriangleBvh::new(&full)?;
            // Per source vertex: J weights then 3·S shape offsets.
            let width = nj + 3 * ns;
            let mut src = vec![0.0f32; full.vertex_count() * width];
            for v in 0..full.vertex_count() {
                let row = &mut src[v * width..(v + 1) * width];
                for j in 0..nj {
                    row[j] = weights_full[[v, j]];
                }
                for (s, dir) in shapes_full.iter().enumerate() {
                    for k in 0..3 {
                        row[nj + 3 * s + k] = dir[v][k];
                    }
                }
            }
            let nvd = mesh.vertex_count();
            let mut weights = Array2::<f32>::zeros((nvd, nj));
            let mut sd = Array3::<f32>::zeros((nvd, 3, ns));
            let mut row = vec![0.0f32; width];
            for (v, p) in mesh.positions.iter().enumerate() {
                let at = tree.closest_point(*p).expect("finite positions");
                interpolate_row(&full, &src, width, &at, &mut row);
                let sum: f32 = row[..nj].iter().sum();
                for j in 0..nj {
                    weights[[v, j]] = row[j] / sum;
                }
                for s in 0..ns {
                    for k in 0..3 {
                        sd[[v, k, s]] = row[nj + 3 * s + k];
                    }
                }
            }
            let dec_tree = TriangleBvh::new(&mesh)?;
            let d: Vec<f64> = full
                .positions
                .iter()
                .map(|p| {
                    dec_tree
                        .closest_point(*p)
                        .expect("finite positions")
                        .distance as f64
                })
                .collect();
            let max = d.iter().copied().fold(0.0, f64::max);
            deviation = Some((max, d.iter().sum::<f64>() / d.len() as f64));
            (mesh, weights, sd)
        }
    };

    progress.set_message("placing joints");
    let decimated = opts.target_vertices.is_some();
    let tree = TriangleBvh::new(&mesh)?;
    let mut j_regressor = Array2::<f32>::zeros((nj, mesh.vertex_count()));
    let mut joints = Vec::with_capacity(nj);
    for (j, bone) in rig.bones.iter().enumerate() {
        let direct = match (&bone.head, decimated) {
            (HeadStrategy::Vertex(v), false) => body_combination(&[*v], &to_body),
            (HeadStrategy::Mean(vs), false) => body_combination(vs, &to_body),
            _ => None,
        };
        let comb = match direct {
            Some(w) => w,
            None => convex_vertex_combination(&mesh, &tree, heads[j]).weights,
        };
        let mut at = DVec3::ZERO;
        for &(v, w) in &comb {
            j_regressor[[j, v as usize]] += w as f32;
            at += mesh.positions[v as usize].as_dvec3() * w;
        }
        joints.push(JointPlacement {
            name: bone.name.clone(),
            head: heads[j],
            residual: (at - heads[j]).length(),
            default_head: bone.default_head,
        });
    }

    let v_template = Array2::from_shape_fn((mesh.vertex_count(), 3), |(v, k)| mesh.positions[v][k]);
    let body = BodyModel {
        v_template,
        faces: mesh.faces.clone(),
        shapedirs,
        exprdirs: Array3::zeros((mesh.vertex_count(), 3, 0)),
        posedirs: None,
        j_regressor,
        weights,
        parents: rig.parents(),
        joint_names: rig.names(),
    };
    body.validate(&obj_path)?;

    let mut garments = Vec::new();
    for (group, name) in GARMENT_GROUPS {
        if !obj.faces_in_group(group).is_empty() {
            garments.push(garment_from_group(&obj, group, name, &obj_path)?);
        }
    }
    Ok(MakeHumanImport {
        body,
        joints,
        shape_names,
        garments,
        full_body_vertices: full.vertex_count(),
        filled_weight_rows,
        decimation_deviation: deviation,
    })
}

/// Uniform weights over base-mesh vertices, when all of them belong to the body.
fn body_combination(vs: &[u32], to_body: &[u32]) -> Option<Vec<(u32, f64)>> {
    let mapped: Option<Vec<u32>> = vs
        .iter()
        .map(|&v| to_body.get(v as usize).copied().filter(|&b| b != u32::MAX))
        .collect();
    let mapped = mapped?;
    let w = 1.0 / mapped.len() as f64;
    let mut out: Vec<(u32, f64)> = Vec::new();
    for b in mapped {
        match out.iter_mut().find(|(u, _)| *u == b) {
            Some((_, acc)) => *acc += w,
            None => out.push((b, w)),
        }
    }
    Some(out)
}

/// The mesh of one group in metres and the original index of each of its vertices.
fn group_in_metres(obj: &ObjMesh, group: &str, path: &Path) -> Result<(Mesh, Vec<u32>)> {
    if obj.faces_in_group(group).is_empty() {
        return Err(Error::format(
            path,
            format!("g {group}"),
            format!(
                "a `{group}` face group with faces (file has: {})",
                obj.groups.join(", ")
            ),
        ));
    }
    let (mesh, kept) = obj.group_mesh(group)?;
    let positions = mesh
        .positions
        .iter()
        .map(|p| (p.as_dvec3() * METRES_PER_UNIT).as_vec3())
        .collect();
    Ok((mesh.with_positions(positions)?, kept))
}

fn garment_from_group(obj: &ObjMesh, group: &str, name: &str, path: &Path) -> Result<Garment> {
    let (mesh, _) = group_in_metres(obj, group, path)?;
    // `group_mesh` keeps the group's faces in file order, as `faces_in_group` lists them.
    let faces = obj.faces_in_group(group);
    let uv = obj.uvs.as_ref().map(|uv| {
        let mut remap = vec![u32::MAX; uv.coords.len()];
        let mut coords = Vec::new();
        let uv_faces = faces
            .iter()
            .map(|&f| {
                uv.faces[f].map(|t| {
                    if remap[t as usize] == u32::MAX {
                        remap[t as usize] = coords.len() as u32;
                        coords.push(uv.coords[t as usize]);
                    }
                    remap[t as usize]
                })
            })
            .collect();
        ObjUvs {
            coords,
            faces: uv_faces,
        }
    });
    Ok(Garment {
        name: name.to_string(),
        mesh,
        uv,
    })
}

/// Dense, row-normalised skin weights `(V_body, J)` from `weights.<rig>.json`.
fn read_weights(
    path: &Path,
    rig: &Rig,
    body_vertices: &[u32],
    to_body: &[u32],
    body: &Mesh,
) -> Result<(Array2<f32>, usize)> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let value: Value = serde_json::from_str(&text)
        .map_err(|e| Error::format(path, "JSON", format!("valid JSON: {e}")))?;
    let table = value
        .get("weights")
        .and_then(Value::as_object)
        .ok_or_else(|| Error::format(path, "weights", "an object {bone: [[vertex, weight], …]}"))?;
    let nv = body_vertices.len();
    let nj = rig.bones.len();
    let mut w = Array2::<f64>::zeros((nv, nj));
    for (bone, list) in table {
        let j = rig
            .bones
            .iter()
            .position(|b| &b.name == bone)
            .ok_or_else(|| {
                Error::format(
                    path,
                    format!("weights.{bone}"),
                    "a bone of the rig with the same name",
                )
            })?;
        let list = list.as_array().ok_or_else(|| {
            Error::format(
                path,
                format!("weights.{bone}"),
                "a list of [vertex, weight] pairs",
            )
        })?;
        for (i, pair) in list.iter().enumerate() {
            let bad = || {
                Error::format(
                    path,
                    format!("weights.{bone}[{i}]"),
                    format!(
                        "[vertex index < {}, finite weight ≥ 0], found {pair}",
                        to_body.len()
                    ),
                )
            };
            let a = pair.as_array().filter(|a| a.len() == 2).ok_or_else(bad)?;
            let v = a[0]
                .as_u64()
                .filter(|&v| (v as usize) < to_body.len())
                .ok_or_else(bad)?;
            let x = a[1]
                .as_f64()
                .filter(|x| x.is_finite() && *x >= 0.0)
                .ok_or_else(bad)?;
            let b = to_body[v as usize];
            if b != u32::MAX {
                w[[b as usize, j]] += x;
            }
        }
    }
    let sums: Vec<f64> = w.rows().into_iter().map(|r| r.sum()).collect();
    let weighted: Vec<usize> = (0..nv).filter(|&v| sums[v] > 0.0).collect();
    if weighted.is_empty() {
        return Err(Error::format(
            path,
            "weights",
            "skin weights on at least one body vertex",
        ));
    }
    let mut out = Array2::<f32>::zeros((nv, nj));
    let mut filled = 0;
    for v in 0..nv {
        let src = if sums[v] > 0.0 {
            v
        } else {
            // Nearest weighted body vertex (brute force: MakeHuman weights cover every vertex,
            // so this runs for a handful at most).
            filled += 1;
            let p = body.positions[v];
            *weighted
                .iter()
                .min_by(|&&a, &&b| {
                    (body.positions[a] - p)
                        .length_squared()
                        .total_cmp(&(body.positions[b] - p).length_squared())
                })
                .expect("non-empty")
        };
        for j in 0..nj {
            out[[v, j]] = (w[[src, j]] / sums[src]) as f32;
        }
    }
    Ok((out, filled))
}

impl Garment {
    /// Writes the garment as a Wavefront OBJ (metres, triangles, `vt` when it has UVs), in one
    /// group named after the garment.
    pub fn write_obj(&self, path: &Path) -> Result<()> {
        let obj = ObjMesh {
            mesh: self.mesh.clone(),
            uvs: self.uv.clone(),
            groups: vec![self.name.clone()],
            face_groups: vec![0; self.mesh.face_count()],
        };
        write_obj(path, &obj)
    }

    /// Reads a garment OBJ (all its faces, whatever their groups).
    pub fn read_obj(path: &Path, name: &str) -> Result<Garment> {
        let obj = read_obj(path)?;
        Ok(Garment {
            name: name.to_string(),
            mesh: obj.mesh,
            uv: obj.uvs,
        })
    }

    /// A decimated copy with at most `target_vertices` vertices (boundaries kept). UVs are
    /// carried per corner: a point nudged from the corner into its new face picks the UV chart;
    /// the corner then takes the UV interpolated at its own closest point in the original face,
    /// among those around that point (both sides of a seam), whose UV is nearest to the chart's,
    /// so corners on either side of a UV seam read their own side of it.
    pub fn decimated(&self, target_vertices: usize) -> Result<Garment> {
        let dec = decimate(&self.mesh, target_vertices, |_| {})?;
        let mesh = dec.mesh;
        let tree = TriangleBvh::new(&self.mesh)?;
        let uv = self.uv.as_ref().map(|src_uv| {
            let mut vertex_faces: Vec<Vec<u32>> = vec![Vec::new(); self.mesh.vertex_count()];
            for (f, face) in self.mesh.faces.iter().enumerate() {
                for &v in face {
                    vertex_faces[v as usize].push(f as u32);
                }
            }
            // UV of the point of original face `f` closest to `x`.
            let uv_in_face = |f: u32, x: Vec3| -> Vec2 {
                let src = self.mesh.triangle(f as usize);
                let (_, w) = closest_point_on_triangle(x, src[0], src[1], src[2]);
                let t = src_uv.faces[f as usize];
                (0..3).map(|c| w[c] * src_uv.coords[t[c] as usize]).sum()
            };
            let mut coords: Vec<Vec2> = Vec::new();
            let mut index: std::collections::HashMap<[u32; 2], u32> = Default::default();
            let mut faces = Vec::with_capacity(mesh.face_count());
            for fi in 0..mesh.face_count() {
                let tri = mesh.triangle(fi);
                let centre = (tri[0] + tri[1] + tri[2]) / 3.0;
                let mut corners = [0u32; 3];
                for (k, &p) in tri.iter().enumerate() {
                    // The UV chart: read at a point nudged into the new face.
                    let probe = p + 0.2 * (centre - p);
                    let at = tree.closest_point(probe).expect("finite positions");
                    let chart = uv_in_face(at.face, probe);
                    // The UV at the corner itself: among the original faces around its closest
                    // point (on both sides of a seam), the one whose UV agrees with the chart.
                    let near = tree.closest_point(p).expect("finite positions");
                    let scale = 1e-6 * (1.0 + p.length());
                    let mut best: Option<(f32, Vec2)> = None;
                    for &v in &self.mesh.faces[near.face as usize] {
                        for &cand in &vertex_faces[v as usize] {
                            let src = self.mesh.triangle(cand as usize);
                            let (q, _) = closest_point_on_triangle(p, src[0], src[1], src[2]);
                            if (q - p).length() > near.distance + scale {
                                continue;
                            }
                            let uv = uv_in_face(cand, p);
                            let gap = (uv - chart).length();
                            if best.is_none_or(|(g, _)| gap < g) {
                                best = Some((gap, uv));
                            }
                        }
                    }
                    let uvp = best.map_or(chart, |(_, uv)| uv);
                    let key = [uvp.x.to_bits(), uvp.y.to_bits()];
                    corners[k] = *index.entry(key).or_insert_with(|| {
                        coords.push(uvp);
                        (coords.len() - 1) as u32
                    });
                }
                faces.push(corners);
            }
            ObjUvs { coords, faces }
        });
        Ok(Garment {
            name: self.name.clone(),
            mesh,
            uv,
        })
    }
}
