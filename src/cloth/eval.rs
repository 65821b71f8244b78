//! HOOD's physics evaluation of a cloth sequence (research note `anchor-hood.md` §8.2,
//! HOOD `utils/metrics.py::calc_metrics_by_seq`).
//!
//! For every frame `t ≥ 2`, with the canonical (rest) geometry and one material:
//! `(prev, pos, pred) = (x(t−2), x(t−1), x(t))`, body `(y(t−1), y(t))`, `dt = 1/30` s; all six
//! energy terms of the incremental potential, their `total`, `grad_norm = mean_i ‖∂total/∂x_i(t)‖₂` over the free (unpinned) vertices
//! (how far the frame is from a stationary point of the potential, i.e. from an implicit-Euler
//! solution), and the penetration fraction: the share of cloth vertices whose signed distance to
//! the closest body point at frame `t` (along that face's normal) is below ε = 1 mm. Next to it,
//! the face-based body-vertex penetration fraction
//! ([`crate::cloth::solver::contact::body_vertex_penetration_fraction`]): the share of body
//! vertices over or under the cloth (within [`BODY_CONTACT_RADIUS`]) that are on the wrong side
//! of their closest cloth face by the body's outward normal — body features cutting through
//! cloth faces between cloth vertices, which the vertex fraction cannot see.
//!
//! Choices: the collision term defaults to HOOD's metric variant (ε = 1 mm, weight 1,
//! [`CollisionParams::hood_metric`]); the cloth-body correspondence of the collision and friction
//! terms is the closest body point to `x(t−1)` on `y(t−1)`, held fixed, exactly as in the
//! potential a solver minimises (HOOD's metric re-pairs the collision term at `x(t)`; the
//! penetration fraction here does pair at `x(t)`).
//!
//! Sequence file (`.npz`): `cloth_positions` `[T, V, 3]`, `cloth_faces` `[F, 3]` (or the
//! simulator's `positions` / `faces`, `pica::cloth::sequence`), optional `cloth_rest` `[V, 3]`
//! (default: frame 0), optional `material` `[4]` (density, μ, λ, k), optional `body_positions`
//! `[T, Vb, 3]` with `body_faces` `[Fb, 3]` (without a body, collision and friction are zero).

use crate::cloth::Material;
use crate::cloth::energy::{
    BodySurface, CollisionParams, Correspondence, EnergyValues, HostBodyStep, PotentialParams,
    TERM_NAMES, potential_and_gradient,
};
use crate::cloth::garment::Garment;
use crate::geometry::{Mesh, TriangleBvh};
use crate::io::npz::NpzArchive;
use crate::{Error, Result};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Penetration margin of the penetration fraction, m (HOOD `collision_metrics.py`).
pub const PENETRATION_EPS: f64 = 1e-3;

/// Body vertices farther than this from the cloth are left out of the face-based metric, m
/// (the solver's default `contact_radius`).
pub const BODY_CONTACT_RADIUS: f64 = 0.05;

/// The cloth's unique edges `[a, b]`, `a ≤ b`, sorted, as the edge-strain figures count them
/// (every face's three edges, a repeated index included).
pub fn cloth_edges(faces: &[[u32; 3]]) -> Vec<[usize; 2]> {
    let mut edges: Vec<[usize; 2]> = faces
        .iter()
        .flat_map(|f| {
            let f = f.map(|v| v as usize);
            [[f[0], f[1]], [f[1], f[2]], [f[2], f[0]]].map(|[a, b]| [a.min(b), a.max(b)])
        })
        .collect();
    edges.sort_unstable();
    edges.dedup();
    edges
}

/// A cloth sequence on an optional body sequence.
#[derive(Debug, Clone)]
pub struct EvalSequence {
    /// Rest (canonical) positions of the garment.
    pub rest: Vec<DVec3>,
    pub cloth_faces: Vec<[u32; 3]>,
    /// `frames[t][v]`.
    pub cloth: Vec<Vec<DVec3>>,
    /// The body, if any.
    pub body: Option<BodySequence>,
    /// The material the sequence was made with, if the file records one.
    pub material: Option<Material>,
    /// Pinned (kinematic) vertices, if the file records them (`pinned`): they carry constraint
    /// forces, not a minimiser's zero gradient, so the gradient norm leaves them out.
    pub pinned: Vec<u32>,
}

/// A body mesh sequence: `frames[t][v]` (same frame count as the cloth) and triangles.
#[derive(Debug, Clone)]
pub struct BodySequence {
    pub frames: Vec<Vec<DVec3>>,
    pub faces: Vec<[u32; 3]>,
}

fn points3(a: &ndarray::ArrayD<f32>) -> Vec<DVec3> {
    a.as_standard_layout()
        .iter()
        .copied()
        .collect::<Vec<f32>>()
        .chunks_exact(3)
        .map(|c| DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64))
        .collect()
}

fn faces(npz: &mut NpzArchive, name: &str, vertices: usize) -> Result<Vec<[u32; 3]>> {
    let a = npz.i64(name)?;
    npz.check_shape(name, &a, &[None, Some(3)])?;
    let v: Vec<i64> = a.iter().copied().collect();
    if let Some(i) = v.iter().position(|&i| i < 0 || i as usize >= vertices) {
        return Err(Error::format(
            npz.path(),
            name,
            format!("vertex indices in 0..{vertices} (element {i} is {})", v[i]),
        ));
    }
    Ok(v.chunks_exact(3)
        .map(|c| [c[0] as u32, c[1] as u32, c[2] as u32])
        .collect())
}

fn frames(npz: &mut NpzArchive, name: &str) -> Result<(Vec<Vec<DVec3>>, usize)> {
    let a = npz.f32(name)?;
    npz.check_shape(name, &a, &[None, None, Some(3)])?;
    let (t, v) = (a.shape()[0], a.shape()[1]);
    let all = points3(&a);
    Ok((
        all.chunks_exact(v.max(1))
            .take(t)
            .map(<[DVec3]>::to_vec)
            .collect(),
        v,
    ))
}

impl EvalSequence {
    /// Reads the `.npz` layout described in the module docs; errors name the file and array.
    pub fn load_npz(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let mut npz = NpzArchive::open(path)?;
        // pica's own layout, or the simulator's (`pica::cloth::sequence`: positions/faces).
        let (pos_name, face_name) = if npz.has("cloth_positions") || !npz.has("positions") {
            ("cloth_positions", "cloth_faces")
        } else {
            ("positions", "faces")
        };
        let (cloth, nv) = frames(&mut npz, pos_name)?;
        if cloth.len() < 3 {
            return Err(Error::format(
                path,
                pos_name,
                format!("at least 3 frames (T, V, 3), found {}", cloth.len()),
            ));
        }
        let cloth_faces = faces(&mut npz, face_name, nv)?;
        let material = match npz.f32_opt("material")? {
            Some(m) => {
                npz.check_shape("material", &m, &[Some(4)])?;
                let m: Vec<f32> = m.iter().copied().collect();
                Some(
                    Material::from_array([m[0], m[1], m[2], m[3]])
                        .map_err(|e| Error::format(path, "material", e.to_string()))?,
                )
            }
            None => None,
        };
        let rest = match npz.f32_opt("cloth_rest")? {
            Some(a) => {
                npz.check_shape("cloth_rest", &a, &[Some(nv), Some(3)])?;
                points3(&a)
            }
            None => cloth[0].clone(),
        };
        let body = if npz.has("body_positions") {
            let (body, nb) = frames(&mut npz, "body_positions")?;
            if body.len() != cloth.len() {
                return Err(Error::format(
                    path,
                    "body_positions",
                    format!(
                        "{} frames like {pos_name}, found {}",
                        cloth.len(),
                        body.len()
                    ),
                ));
            }
            let bf = faces(&mut npz, "body_faces", nb)?;
            if bf.is_empty() {
                return Err(Error::format(path, "body_faces", "at least one face"));
            }
            Some(BodySequence {
                frames: body,
                faces: bf,
            })
        } else {
            None
        };
        let pinned = match npz.i64_opt("pinned")? {
            Some(a) => {
                let v: Vec<i64> = a.iter().copied().collect();
                if let Some(i) = v.iter().position(|&i| i < 0 || i as usize >= nv) {
                    return Err(Error::format(
                        path,
                        "pinned",
                        format!("vertex indices in 0..{nv} (element {i} is {})", v[i]),
                    ));
                }
                v.into_iter().map(|i| i as u32).collect()
            }
            None => Vec::new(),
        };
        Ok(Self {
            rest,
            cloth_faces,
            cloth,
            body,
            material,
            pinned,
        })
    }

    pub fn frame_count(&self) -> usize {
        self.cloth.len()
    }
}

/// Metrics of one evaluated frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameMetrics {
    /// Index of the evaluated frame `t` in the sequence.
    pub frame: usize,
    pub terms: EnergyValues,
    pub total: f64,
    pub grad_norm: f64,
    pub penetration_fraction: f64,
    /// Face-based: fraction of the body vertices over or under the cloth that are on the wrong
    /// side of it (0 without a body; absent in reports written before it existed).
    #[serde(default)]
    pub body_vertex_penetration_fraction: f64,
    /// Largest relative edge-length change `max_e |l_e / l_e,rest − 1|` at frame `t` (a
    /// diverging rollout shows here first).
    #[serde(default)]
    pub max_edge_strain: f64,
}

/// The whole evaluation: per-frame metrics and their means over frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub material: Material,
    pub params: PotentialParams,
    pub frames: Vec<FrameMetrics>,
    pub mean: MeanMetrics,
    /// Vertex distances to a reference sequence (`pica cloth eval --reference`), if asked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<SequenceDistance>,
}

/// Vertex distances between two sequences of one garment (e.g. a GNN rollout and the implicit
/// solver's on the same body motion), over the free vertices of every common frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceDistance {
    pub frames: usize,
    /// Mean and 95th percentile of `|x_v(t) − x_ref,v(t)|` over all (frame, free vertex), m.
    pub mean: f64,
    pub p95: f64,
    pub max: f64,
    /// Mean distance of each frame, m.
    pub per_frame: Vec<f64>,
}

/// [`SequenceDistance`] of `seq` to `reference` over their common frames (`pinned` left out).
pub fn sequence_distance(seq: &EvalSequence, reference: &EvalSequence) -> Result<SequenceDistance> {
    let nv = seq.rest.len();
    if reference.rest.len() != nv {
        return Err(Error::invalid(
            "reference sequence",
            format!(
                "{} vertices, the sequence has {nv} (the two must be the same garment)",
                reference.rest.len()
            ),
        ));
    }
    let frames = seq.cloth.len().min(reference.cloth.len());
    let mut pinned = vec![false; nv];
    for &v in seq.pinned.iter().chain(&reference.pinned) {
        pinned[v as usize] = true;
    }
    let mut all = Vec::with_capacity(frames * nv);
    let mut per_frame = Vec::with_capacity(frames);
    for t in 0..frames {
        let d: Vec<f64> = (0..nv)
            .filter(|&v| !pinned[v])
            .map(|v| (seq.cloth[t][v] - reference.cloth[t][v]).length())
            .collect();
        per_frame.push(d.iter().sum::<f64>() / d.len().max(1) as f64);
        all.extend(d);
    }
    all.sort_by(f64::total_cmp);
    let n = all.len().max(1);
    Ok(SequenceDistance {
        frames,
        mean: all.iter().sum::<f64>() / n as f64,
        p95: all
            .get(((n - 1) as f64 * 0.95).round() as usize)
            .copied()
            .unwrap_or(0.0),
        max: all.last().copied().unwrap_or(0.0),
        per_frame,
    })
}

/// Means over the evaluated frames (HOOD reports these).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MeanMetrics {
    pub n_steps: usize,
    pub terms: EnergyValues,
    pub total: f64,
    pub grad_norm: f64,
    pub penetration_fraction: f64,
    /// Face-based: fraction of the body vertices over or under the cloth that are on the wrong
    /// side of it (0 without a body; absent in reports written before it existed).
    #[serde(default)]
    pub body_vertex_penetration_fraction: f64,
    /// The largest [`FrameMetrics::max_edge_strain`] over the frames (a maximum, not a mean).
    #[serde(default)]
    pub max_edge_strain: f64,
}

/// Evaluation settings: HOOD's protocol by default.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalConfig {
    pub material: Material,
    pub params: PotentialParams,
    /// Margin of the penetration fraction, m.
    pub penetration_eps: f64,
    /// Radius of the face-based metric's body-vertex search, m.
    pub body_contact_radius: f64,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            material: Material::default(),
            params: PotentialParams {
                collision: CollisionParams::hood_metric(),
                ..PotentialParams::default()
            },
            penetration_eps: PENETRATION_EPS,
            body_contact_radius: BODY_CONTACT_RADIUS,
        }
    }
}

/// Fraction of `points` whose signed distance to the closest point of `body` is below `eps`
/// (exact f64 brute force over the faces; [`evaluate`] does the same through a BVH).
pub fn penetration_fraction(points: &[DVec3], body: BodySurface<'_>, eps: f64) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let corr = Correspondence::closest_points(points, body);
    let d = corr.signed_distances(points, body);
    d.iter().filter(|&&d| d < eps).count() as f64 / points.len() as f64
}

/// [`penetration_fraction`] of f32 `points` against the mesh `body` at `eps = 0`: the share of
/// clothing vertices inside the body, as `pica eval` and `pica tryon` report it.
pub fn inside_fraction(points: &[glam::Vec3], body: &Mesh) -> Result<f64> {
    let positions: Vec<DVec3> = body.positions.iter().map(|p| p.as_dvec3()).collect();
    let surface = BodySurface::new(&positions, &body.faces)?;
    let pts: Vec<DVec3> = points.iter().map(|p| p.as_dvec3()).collect();
    Ok(penetration_fraction(&pts, surface, 0.0))
}

/// Evaluates `seq` frame by frame (`t = 2..T`) on the CPU in f64; `on_frame` is called after
/// each frame (for progress bars).
pub fn evaluate(
    seq: &EvalSequence,
    config: &EvalConfig,
    mut on_frame: impl FnMut(usize),
) -> Result<EvalReport> {
    config.material.validate()?;
    let nv = seq.rest.len();
    if let Some(t) = seq.cloth.iter().position(|f| f.len() != nv) {
        return Err(Error::invalid(
            "cloth sequence",
            format!(
                "frame {t} has {} vertices, rest has {nv}",
                seq.cloth[t].len()
            ),
        ));
    }
    if let Some(body) = &seq.body
        && body.frames.len() != seq.cloth.len()
    {
        return Err(Error::invalid(
            "body sequence",
            format!(
                "{} body frames for {} cloth frames",
                body.frames.len(),
                seq.cloth.len()
            ),
        ));
    }
    let garment = Garment::from_f64(seq.rest.clone(), seq.cloth_faces.clone())?;
    let params = config.params;
    let mut free = vec![true; nv];
    for &p in &seq.pinned {
        if let Some(f) = free.get_mut(p as usize) {
            *f = false;
        }
    }
    let free_count = free.iter().filter(|&&f| f).count().max(1);
    let cloth_faces: Vec<[usize; 3]> = seq
        .cloth_faces
        .iter()
        .map(|f| f.map(|v| v as usize))
        .collect();
    let body_faces: Vec<[usize; 3]> = seq
        .body
        .as_ref()
        .map(|b| b.faces.iter().map(|f| f.map(|v| v as usize)).collect())
        .unwrap_or_default();
    // Closest body points of every cloth frame k ≥ 1 on body frame k (BVH refitted per frame):
    // frame t uses k = t−1 for the potential's correspondence and k = t for penetration.
    let pairs: Vec<Correspondence> = match &seq.body {
        Some(body) => {
            let to_f32 = |p: &[DVec3]| p.iter().map(|v| v.as_vec3()).collect::<Vec<_>>();
            let mesh = Mesh::new(to_f32(&body.frames[1]), body.faces.clone())?;
            let mut bvh = TriangleBvh::new(&mesh)?;
            let mut out = Vec::with_capacity(seq.frame_count());
            for k in 1..seq.frame_count() {
                bvh.refit(&to_f32(&body.frames[k]))?;
                let surface = BodySurface::new(&body.frames[k], &body.faces)?;
                out.push(Correspondence::from_bvh(&seq.cloth[k], &bvh, surface)?);
            }
            out
        }
        None => Vec::new(),
    };
    // Unique mesh edges and their rest lengths (for the edge strain).
    let edges = cloth_edges(&seq.cloth_faces);
    let rest_lengths: Vec<f64> = edges
        .iter()
        .map(|[a, b]| (seq.rest[*a] - seq.rest[*b]).length().max(1e-12))
        .collect();
    let mut frames = Vec::with_capacity(seq.frame_count().saturating_sub(2));
    for t in 2..seq.frame_count() {
        let (x_prev, x_t, x_next) = (&seq.cloth[t - 2], &seq.cloth[t - 1], &seq.cloth[t]);
        let v: Vec<DVec3> = x_t.iter().zip(x_prev).map(|(a, b)| *a - *b).collect();
        let body_vertex_penetration = match &seq.body {
            Some(body) => {
                crate::cloth::solver::contact::body_vertex_penetration_fraction(
                    x_next,
                    &cloth_faces,
                    &body.frames[t],
                    &body_faces,
                    config.body_contact_radius,
                    config.penetration_eps,
                )?
                .0
            }
            None => 0.0,
        };
        let ((values, grad), penetration) = match &seq.body {
            Some(body) => {
                let now = BodySurface::new(&body.frames[t], &body.faces)?;
                let step = HostBodyStep {
                    y_t: &body.frames[t - 1],
                    y_next: &body.frames[t],
                    faces: &body.faces,
                    correspondence: &pairs[t - 2],
                };
                let d = pairs[t - 1].signed_distances(x_next, now);
                let pen = d.iter().filter(|&&d| d < config.penetration_eps).count() as f64
                    / nv.max(1) as f64;
                (
                    potential_and_gradient(
                        &garment,
                        &config.material,
                        x_next,
                        x_t,
                        &v,
                        Some(step),
                        &params,
                    )?,
                    pen,
                )
            }
            None => (
                potential_and_gradient(&garment, &config.material, x_next, x_t, &v, None, &params)?,
                0.0,
            ),
        };
        // Mean over free vertices (pinned ones carry constraint forces).
        let grad_norm = grad
            .iter()
            .zip(&free)
            .filter(|(_, f)| **f)
            .map(|(g, _)| g.length())
            .sum::<f64>()
            / free_count as f64;
        let max_edge_strain = edges
            .iter()
            .zip(&rest_lengths)
            .map(|([a, b], l0)| ((x_next[*a] - x_next[*b]).length() / l0 - 1.0).abs())
            .fold(0.0, f64::max);
        frames.push(FrameMetrics {
            frame: t,
            terms: values,
            total: values.total(),
            grad_norm,
            penetration_fraction: penetration,
            body_vertex_penetration_fraction: body_vertex_penetration,
            max_edge_strain,
        });
        on_frame(t);
    }
    let mean = mean_metrics(&frames);
    Ok(EvalReport {
        material: config.material,
        params,
        frames,
        mean,
        reference: None,
    })
}

fn mean_metrics(frames: &[FrameMetrics]) -> MeanMetrics {
    let n = frames.len();
    if n == 0 {
        return MeanMetrics::default();
    }
    let mut terms = [0.0; 6];
    let (mut total, mut grad, mut pen, mut face_pen) = (0.0, 0.0, 0.0, 0.0);
    for f in frames {
        for (acc, v) in terms.iter_mut().zip(f.terms.to_array()) {
            *acc += v / n as f64;
        }
        total += f.total / n as f64;
        grad += f.grad_norm / n as f64;
        pen += f.penetration_fraction / n as f64;
        face_pen += f.body_vertex_penetration_fraction / n as f64;
    }
    let max_edge_strain = frames.iter().map(|f| f.max_edge_strain).fold(0.0, f64::max);
    MeanMetrics {
        n_steps: n,
        terms: EnergyValues {
            stretching: terms[0],
            bending: terms[1],
            inertia: terms[2],
            gravity: terms[3],
            collision: terms[4],
            friction: terms[5],
        },
        total,
        grad_norm: grad,
        penetration_fraction: pen,
        body_vertex_penetration_fraction: face_pen,
        max_edge_strain,
    }
}

impl EvalReport {
    /// A text table: one row per frame and a final row of means (J, J/m, fraction).
    pub fn table(&self) -> String {
        let mut s = format!("{:>6}", "frame");
        for name in
            TERM_NAMES
                .iter()
                .copied()
                .chain(["total", "grad_norm", "penetration", "body_pen"])
        {
            s += &format!(" {name:>12}");
        }
        s.push('\n');
        let row = |label: String, terms: &EnergyValues, total: f64, g: f64, p: f64, q: f64| {
            let mut r = format!("{label:>6}");
            for v in terms.to_array().iter().chain(&[total, g, p, q]) {
                r += &format!(" {v:>12.4e}");
            }
            r.push('\n');
            r
        };
        for f in &self.frames {
            s += &row(
                f.frame.to_string(),
                &f.terms,
                f.total,
                f.grad_norm,
                f.penetration_fraction,
                f.body_vertex_penetration_fraction,
            );
        }
        let m = &self.mean;
        s += &row(
            "mean".into(),
            &m.terms,
            m.total,
            m.grad_norm,
            m.penetration_fraction,
            m.body_vertex_penetration_fraction,
        );
        s
    }

    /// Writes the report as pretty JSON, atomically.
    pub fn write_json(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| Error::invalid("evaluation report", e.to_string()))?;
        crate::io::write_atomic(path, text.as_bytes())
    }
}
