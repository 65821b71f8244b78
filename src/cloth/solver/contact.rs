//! Body contact: the cubic collision penalty and lagged smooth friction, per cloth vertex.
//!
//! **Collision** (HOOD `collision_penalty.py`, research note §4.5, with the closest point on the
//! body surface instead of the nearest face centroid): at the start of a step each cloth vertex
//! is matched to the closest point `p` on the body at the step's end, with that face's outward
//! unit normal `n`; within the step the penalty is `E = w max(ε − d, 0)³`, `d = (x − p)·n`.
//! Gradient `−3w(ε−d)² n`, Hessian `6w(ε−d) n nᵀ` (PSD). Fixing `(p, n)` for the step is HOOD's
//! lagged correspondence, and keeps the energy smooth inside Newton.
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
