//! Body contact: the cubic collision penalty and lagged smooth friction, per cloth vertex.
//!
//! **Collision** (HOOD `collision_penalty.py`, research note §4.5, with the closest point on the
//! body surface instead of the nearest face centroid): at the start of a step each cloth vertex
//! is matched to the closest point `p` on the body at the step's end, with that face's outward
//! unit normal `n`; within the step the penalty is `E = w max(ε − d, 0)³`, `d = (x − p)·n`.
//! Gradient `−3w(ε−d)² n`, Hessian `6w(ε−d) n nᵀ` (PSD). Fixing `(p, n)` for the step is HOOD's
//! lagged correspondence, and keeps the energy smooth inside Newton.
//! (`solver.contact_pairing = "carried"` finds `p` on the body at the step's start instead and
//! carries it, by its face and barycentrics, to the step's end: [`super::ContactPairing`].)
//!
//! **Friction** (replaces HOOD's `friction_energy.py`; its quirks — squared-distance radius,
//! fixed z "floor" normal, body frames offset by one — are deliberately not reproduced, see
//! research note §4.6): IPC-style lagged smooth friction (Li et al. 2020). For a vertex that was
//! in contact at the end of the previous step (penalty force there `λ = 3w(ε−d)² > 0`) the anchor is where it would be
//! if it stuck to the body, `a = x₀ + Δc` (`Δc` = motion of its closest body point over the
//! step), the tangent slip is `u = (I − nnᵀ)(x − a)` and `E = μ λ f₀(|u|)` with IPC's
//! `f₀(s) = −s³/(3ε_v²) + s²/ε_v + ε_v/3` for `s < ε_v`, `s` beyond (C¹; ε_v is the slip below
//! which friction is static). Gradient `μλ f₁(s) û`; Hessian
//! `μλ [f₀''(s) ûûᵀ + f₁(s)/s (T − ûûᵀ)]`, `T = I − nnᵀ`, which is PSD.

use glam::{DMat3, DVec3};

/// The body's tangent plane under one cloth vertex, fixed for a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Closest point on the body surface.
    pub point: DVec3,
    /// Outward unit normal of the body face there.
    pub normal: DVec3,
}

/// Parameters of the collision penalty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Penalty {
    /// Weight `w`, J/m³.
    pub weight: f64,
    /// Margin `ε`, m.
    pub margin: f64,
}

impl Penalty {
    /// `d = (x − p)·n`.
    #[inline]
    pub fn distance(x: DVec3, c: &Contact) -> f64 {
        (x - c.point).dot(c.normal)
    }

    /// `w max(ε − d, 0)³`.
    #[inline]
    pub fn energy(&self, x: DVec3, c: &Contact) -> f64 {
        let s = (self.margin - Self::distance(x, c)).max(0.0);
        self.weight * s * s * s
    }

    /// `−3w max(ε − d, 0)² n`.
    #[inline]
    pub fn gradient(&self, x: DVec3, c: &Contact) -> DVec3 {
        let s = (self.margin - Self::distance(x, c)).max(0.0);
        -3.0 * self.weight * s * s * c.normal
    }

    /// `6w max(ε − d, 0) n nᵀ`.
    #[inline]
    pub fn hessian(&self, x: DVec3, c: &Contact) -> DMat3 {
        let s = (self.margin - Self::distance(x, c)).max(0.0);
        outer(c.normal, c.normal) * (6.0 * self.weight * s)
    }

    /// Magnitude of the penalty force at `x`: `3w max(ε − d, 0)²`.
    #[inline]
    pub fn force(&self, x: DVec3, c: &Contact) -> f64 {
        let s = (self.margin - Self::distance(x, c)).max(0.0);
        3.0 * self.weight * s * s
    }
}

/// Lagged friction data of one vertex for one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionAnchor {
    /// Sticking position `x₀ + Δc`.
    pub anchor: DVec3,
    /// Contact normal (unit).
    pub normal: DVec3,
    /// `μ λ`, newtons.
    pub scale: f64,
    /// Static slip threshold `ε_v`, m per step.
    pub slip: f64,
}

#[inline]
pub(crate) fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

impl FrictionAnchor {
    #[inline]
    fn tangent_slip(&self, x: DVec3) -> DVec3 {
        let u = x - self.anchor;
        u - self.normal * u.dot(self.normal)
    }

    /// `μλ f₀(|u|)`.
    pub fn energy(&self, x: DVec3) -> f64 {
        let s = self.tangent_slip(x).length();
        let e = self.slip;
        let f0 = if s < e {
            -s * s * s / (3.0 * e * e) + s * s / e + e / 3.0
        } else {
            s
        };
        self.scale * f0
    }

    /// `μλ f₁(s) û`, `f₁(s) = −s²/ε_v² + 2s/ε_v` (1 beyond ε_v).
    pub fn gradient(&self, x: DVec3) -> DVec3 {
        let u = self.tangent_slip(x);
        let s = u.length();
        let e = self.slip;
        // f₁(s)/s, finite as s → 0 (→ 2/ε_v).
        let f1_over_s = if s < e {
            -s / (e * e) + 2.0 / e
        } else {
            1.0 / s
        };
        self.scale * f1_over_s * u
    }

    /// `μλ [f₀''(s) ûûᵀ + f₁(s)/s (T − ûûᵀ)]` (PSD).
    pub fn hessian(&self, x: DVec3) -> DMat3 {
        let u = self.tangent_slip(x);
        let s = u.length();
        let e = self.slip;
        let tangent = DMat3::IDENTITY - outer(self.normal, self.normal);
        let (f2, f1_over_s) = if s < e {
            (-2.0 * s / (e * e) + 2.0 / e, -s / (e * e) + 2.0 / e)
        } else {
            (0.0, 1.0 / s)
        };
        if s <= 1e-14 {
            return tangent * (self.scale * f1_over_s);
        }
        let uu = outer(u / s, u / s);
        (uu * f2 + (tangent - uu) * f1_over_s) * self.scale
    }
}

/// HOOD's penetration metric (research note §4.5/§8.2): the fraction of `cloth` vertices whose
/// signed distance `d = (x − p)·n` to the closest point `p` on the body (face normal `n`) is
/// below `margin` (HOOD evaluates it with 1 mm).
pub fn penetration_fraction(
    cloth: &[DVec3],
    body_positions: &[DVec3],
    body_faces: &[[usize; 3]],
    margin: f64,
) -> f64 {
    if cloth.is_empty() {
        return 0.0;
    }
    let Ok(surface) = super::closest::BodySurface::new(body_positions, body_faces) else {
        return 0.0;
    };
    let hits = cloth
        .iter()
        .filter(|&&x| {
            surface
                .closest(x, f64::INFINITY)
                .is_some_and(|sp| (x - sp.point).dot(sp.normal) < margin)
        })
        .count();
    hits as f64 / cloth.len() as f64
}

/// A body vertex held against one cloth triangle for a step (the second contact term).
///
/// **Body-vertex → cloth-face collision** (research note §4.5; the cloth-vertex penalty above
/// cannot stop a sharp body feature from cutting through a cloth face between its vertices): a
/// body vertex `y` (at the step's end) is paired at the step's start with its closest cloth
/// triangle `f`, barycentrics `b` fixed, and the side `s` of the face it must stay on. With the
/// lagged oriented normal `m = s n_f` the signed distance is `d = (y − Σ_k b_k x_k)·m` and the
/// energy `E = w max(ε − d, 0)³`. Gradient `∂E/∂x_k = 3w(ε−d)² b_k m`; Hessian blocks
/// `∂²E/∂x_k∂x_l = 6w(ε−d) b_k b_l m mᵀ` (rank one, PSD).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceContact {
    /// Index of the cloth face in [`super::ClothModel::faces`].
    pub face: usize,
    /// The body vertex's position at the end of the step.
    pub body_point: DVec3,
    /// Barycentrics of the closest point on the face (at the step's start).
    pub barycentric: [f64; 3],
    /// `s n_f`: the unit face normal pointing from the cloth to the side the body must stay on.
    pub normal: DVec3,
}

impl FaceContact {
    /// `Σ_k b_k x_k` for the face's corners `x`.
    #[inline]
    pub fn cloth_point(&self, x: &[DVec3; 3]) -> DVec3 {
        x[0] * self.barycentric[0] + x[1] * self.barycentric[1] + x[2] * self.barycentric[2]
    }

    /// `d = (y − Σ_k b_k x_k)·m`.
    #[inline]
    pub fn distance(&self, x: &[DVec3; 3]) -> f64 {
        (self.body_point - self.cloth_point(x)).dot(self.normal)
    }
}

impl Penalty {
    /// `max(ε − d, 0)` of a face contact.
    #[inline]
    fn face_gap(&self, x: &[DVec3; 3], c: &FaceContact) -> f64 {
        (self.margin - c.distance(x)).max(0.0)
    }

    /// `w max(ε − d, 0)³` of a face contact.
    #[inline]
    pub fn face_energy(&self, x: &[DVec3; 3], c: &FaceContact) -> f64 {
        let s = self.face_gap(x, c);
        self.weight * s * s * s
    }

    /// `[3w(ε−d)² b_k m]_k`: the gradient with respect to the face's three corners.
    #[inline]
    pub fn face_gradient(&self, x: &[DVec3; 3], c: &FaceContact) -> [DVec3; 3] {
        let s = self.face_gap(x, c);
        let g = 3.0 * self.weight * s * s * c.normal;
        c.barycentric.map(|b| g * b)
    }

    /// `6w(ε−d) m mᵀ`; block `(k, l)` of the Hessian is this times `b_k b_l`.
    #[inline]
    pub fn face_hessian_core(&self, x: &[DVec3; 3], c: &FaceContact) -> DMat3 {
        let s = self.face_gap(x, c);
        outer(c.normal, c.normal) * (6.0 * self.weight * s)
    }
}

/// Whether the offset `r = y − q` of a point `y` from its closest point `q` on a face with unit
/// normal `n` runs along the normal: its tangential part `|r − (r·n)n|` is at most `tolerance`.
/// False for points beside the surface (past a boundary edge, an opening) rather than over or
/// under it. (A slack growing with `|r·n|` was tried: on the skirt drape it paired thigh
/// vertices below the hem and doubled the Newton iterations.)
#[inline]
pub fn projects_into_face(r: DVec3, n: DVec3, tolerance: f64) -> bool {
    (r - n * r.dot(n)).length() <= tolerance
}

/// Area-weighted unit vertex normals of a mesh (outward for an outward-wound mesh; zero for
/// unused vertices).
pub fn vertex_normals(positions: &[DVec3], faces: &[[usize; 3]]) -> Vec<DVec3> {
    let mut n = vec![DVec3::ZERO; positions.len()];
    for f in faces {
        let a = (positions[f[1]] - positions[f[0]]).cross(positions[f[2]] - positions[f[0]]);
        for &v in f {
            n[v] += a;
        }
    }
    n.iter().map(|v| v.normalize_or_zero()).collect()
}

/// The face-based penetration metric: of the body vertices within `radius` of the cloth whose
/// closest cloth point lies over or under a face (offset within `tolerance` of the face normal,
/// [`projects_into_face`]) and whose outward vertex normal `n_b` clearly faces along or against
/// that face's normal `n_f` (|n_f·n_b| > ½), the fraction on the wrong side: the side the
/// body's outward normal points to, `((y − q)·n_f)(n_f·n_b) > 0`, i.e. where the cloth is inside
/// the body there — skin showing through. HOOD's vertex metric ([`penetration_fraction`])
/// cannot see a body feature cutting through a face between cloth vertices; this does.
/// Returns `(fraction, counted vertices)`; `(0, 0)` when no body vertex is near the cloth.
pub fn body_vertex_penetration_fraction(
    cloth: &[DVec3],
    cloth_faces: &[[usize; 3]],
    body: &[DVec3],
    body_faces: &[[usize; 3]],
    radius: f64,
    tolerance: f64,
) -> crate::Result<(f64, usize)> {
    let surface = super::closest::BodySurface::new(cloth, cloth_faces)?;
    let normals = vertex_normals(body, body_faces);
    let (mut counted, mut wrong) = (0usize, 0usize);
    for (y, n_b) in body.iter().zip(&normals) {
        let Some(sp) = surface.closest(*y, radius) else {
            continue;
        };
        let r = *y - sp.point;
        let along = sp.normal.dot(*n_b);
        if sp.normal == DVec3::ZERO
            || along.abs() <= 0.5
            || !projects_into_face(r, sp.normal, tolerance)
        {
            continue;
        }
        counted += 1;
        if r.dot(sp.normal) * along > 0.0 {
            wrong += 1;
        }
    }
    let fraction = if counted == 0 {
        0.0
    } else {
        wrong as f64 / counted as f64
    };
    Ok((fraction, counted))
}
