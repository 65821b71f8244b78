//! Small dense and block-sparse linear algebra for the Newton solver: symmetric eigenvalue
//! clamping (the SPD projection of element Hessians), a 3×3-block sparse matrix with a fixed
//! pattern, and block-Jacobi preconditioned conjugate gradients.

// Index loops mirror the element equations (vertex v, axis a, column k).
#![allow(clippy::needless_range_loop)]

use glam::{DMat3, DVec3};
use rayon::prelude::*;

/// Projects a symmetric `N×N` matrix onto the positive semi-definite cone: `M = Q Λ Qᵀ` by cyclic
/// Jacobi rotations, then `M ← Q max(Λ, 0) Qᵀ` (Teran et al. 2005; Smith et al. 2019).
/// Returns the number of eigenvalues that were clamped. A matrix that admits a Cholesky
/// factorisation (positive definite) is returned unchanged without the eigen-decomposition.
pub fn project_psd<const N: usize>(m: &mut [[f64; N]; N]) -> usize {
    if is_positive_definite(m) {
        return 0;
    }
    let (values, vectors) = symmetric_eigen(m);
    let clamped = values.iter().filter(|&&l| l < 0.0).count();
    if clamped == 0 {
        return 0;
    }
    for i in 0..N {
        for j in 0..N {
            let mut s = 0.0;
            for k in 0..N {
                if values[k] > 0.0 {
                    s += vectors[i][k] * values[k] * vectors[j][k];
                }
            }
            m[i][j] = s;
        }
    }
    clamped
}

/// Whether the symmetric matrix `m` is positive definite (its Cholesky factorisation exists).
pub fn is_positive_definite<const N: usize>(m: &[[f64; N]; N]) -> bool {
    let mut l = [[0.0; N]; N];
    for j in 0..N {
        let mut d = m[j][j];
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        l[j][j] = d;
        for i in (j + 1)..N {
            let mut s = m[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s / d;
        }
    }
    true
}

/// Eigen-decomposition of a symmetric matrix by cyclic Jacobi rotations: returns the eigenvalues
/// and the matrix whose column `k` is the eigenvector of eigenvalue `k`.
pub fn symmetric_eigen<const N: usize>(m: &[[f64; N]; N]) -> ([f64; N], [[f64; N]; N]) {
    let mut a = *m;
    let mut v = [[0.0; N]; N];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let scale: f64 = a.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
    if scale == 0.0 {
        return ([0.0; N], v);
    }
    for _sweep in 0..50 {
        let off: f64 = (0..N)
            .flat_map(|i| (0..N).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum::<f64>()
            .sqrt();
        if off <= 1e-13 * scale {
            break;
        }
        for p in 0..N {
            for q in (p + 1)..N {
                let apq = a[p][q];
                if apq.abs() <= 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..N {
                    let akp = a[k][p];
                    let akq = a[k][q];
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..N {
                    let apk = a[p][k];
                    let aqk = a[q][k];
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let vkp = row[p];
                    let vkq = row[q];
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut values = [0.0; N];
    for (i, l) in values.iter_mut().enumerate() {
        *l = a[i][i];
    }
    (values, v)
}

/// The 3×3 block `(a, b)` of a dense `3n × 3n` element matrix.
#[inline]
pub fn block_of<const N: usize>(m: &[[f64; N]; N], a: usize, b: usize) -> DMat3 {
    let r = 3 * a;
    let c = 3 * b;
    // glam matrices are column-major: x_axis is column 0.
    DMat3::from_cols(
        DVec3::new(m[r][c], m[r + 1][c], m[r + 2][c]),
        DVec3::new(m[r][c + 1], m[r + 1][c + 1], m[r + 2][c + 1]),
        DVec3::new(m[r][c + 2], m[r + 1][c + 2], m[r + 2][c + 2]),
    )
}

/// A symmetric matrix stored as 3×3 blocks in compressed sparse rows, with a pattern fixed at
/// construction (the vertex adjacency of the cloth's elements). Both triangles are stored.
#[derive(Debug, Clone)]
pub struct BlockSparse {
    row_start: Vec<usize>,
    cols: Vec<usize>,
    blocks: Vec<DMat3>,
    diagonal: Vec<usize>,
}

impl BlockSparse {
    /// The pattern holding every `(i, j)` pair in `pairs` (both orders) and the diagonal.
    pub fn with_pattern(n: usize, pairs: impl IntoIterator<Item = (usize, usize)>) -> Self {
        let mut rows: Vec<Vec<usize>> = (0..n).map(|i| vec![i]).collect();
        for (i, j) in pairs {
            rows[i].push(j);
            rows[j].push(i);
        }
        let mut row_start = Vec::with_capacity(n + 1);
        let mut cols = Vec::new();
        let mut diagonal = Vec::with_capacity(n);
        row_start.push(0);
        for (i, mut r) in rows.into_iter().enumerate() {
            r.sort_unstable();
            r.dedup();
            let base = cols.len();
            diagonal.push(base + r.iter().position(|&c| c == i).unwrap_or(0));
            cols.extend(r);
            row_start.push(cols.len());
        }
        let nnz = cols.len();
        Self {
            row_start,
            cols,
            blocks: vec![DMat3::ZERO; nnz],
            diagonal,
        }
    }

    /// Number of block rows.
    pub fn size(&self) -> usize {
        self.diagonal.len()
    }

    /// Number of stored blocks.
    pub fn block_count(&self) -> usize {
        self.cols.len()
    }

    /// The storage slot of block `(i, j)`, `None` when outside the pattern.
    pub fn slot(&self, i: usize, j: usize) -> Option<usize> {
        let r = &self.cols[self.row_start[i]..self.row_start[i + 1]];
        r.binary_search(&j).ok().map(|k| self.row_start[i] + k)
    }

    /// Zeroes every block, keeping the pattern.
    pub fn clear(&mut self) {
        self.blocks.iter_mut().for_each(|b| *b = DMat3::ZERO);
    }

    /// Adds `m` to the block in `slot`.
    #[inline]
    pub fn add_at(&mut self, slot: usize, m: DMat3) {
        self.blocks[slot] += m;
    }

    /// Adds `m` to the diagonal block of row `i`.
    #[inline]
    pub fn add_diagonal(&mut self, i: usize, m: DMat3) {
        self.blocks[self.diagonal[i]] += m;
    }

    /// The diagonal block of row `i`.
    pub fn diagonal_block(&self, i: usize) -> DMat3 {
        self.blocks[self.diagonal[i]]
    }

    /// The block `(i, j)` (zero outside the pattern).
    pub fn get(&self, i: usize, j: usize) -> DMat3 {
        self.slot(i, j).map_or(DMat3::ZERO, |s| self.blocks[s])
    }

    /// `y = A x` restricted to the free rows and columns (`free[i] == false` rows give 0 and
    /// their columns are skipped): the reduced system of the pinned vertices' hard constraints.
    pub fn mul_free(&self, x: &[DVec3], free: &[bool], y: &mut [DVec3]) {
        for i in 0..self.size() {
            if !free[i] {
                y[i] = DVec3::ZERO;
                continue;
            }
            let mut s = DVec3::ZERO;
            for k in self.row_start[i]..self.row_start[i + 1] {
                let j = self.cols[k];
                if free[j] {
                    s += self.blocks[k] * x[j];
                }
            }
            y[i] = s;
        }
    }

    /// `y = A x` on the free rows (pinned rows give 0) for an `x` that is already zero on the
    /// pinned entries, as every CG vector is; rows in parallel chunks for large systems.
    fn mul_free_rows(&self, x: &[DVec3], free: &[bool], y: &mut [DVec3]) {
        const CHUNK: usize = 512;
        let row = |i: usize| -> DVec3 {
            if !free[i] {
                return DVec3::ZERO;
            }
            let (a, b) = (self.row_start[i], self.row_start[i + 1]);
            self.blocks[a..b]
                .iter()
                .zip(&self.cols[a..b])
                .fold(DVec3::ZERO, |s, (m, &j)| s + *m * x[j])
        };
        if y.len() < 4 * CHUNK {
            for (i, yi) in y.iter_mut().enumerate() {
                *yi = row(i);
            }
        } else {
            y.par_chunks_mut(CHUNK).enumerate().for_each(|(c, ys)| {
                for (k, yi) in ys.iter_mut().enumerate() {
                    *yi = row(c * CHUNK + k);
                }
            });
        }
    }
}

/// Outcome of a conjugate-gradient solve.
#[derive(Debug, Clone, Copy)]
pub struct CgOutcome {
    pub iterations: usize,
    /// ‖r‖ / ‖b‖ at exit.
    pub relative_residual: f64,
    /// Whether a direction of non-positive curvature was met (the solve stopped there).
    pub hit_negative_curvature: bool,
}

/// Solves `A x = b` on the free rows by conjugate gradients preconditioned with the inverse
/// diagonal 3×3 blocks (block Jacobi), from `x = 0`, until `‖r‖ ≤ rel_tol ‖b‖` or `max_iter`.
pub fn pcg(
    a: &BlockSparse,
    b: &[DVec3],
    free: &[bool],
    rel_tol: f64,
    max_iter: usize,
    x: &mut [DVec3],
) -> CgOutcome {
    let n = a.size();
    let precond: Vec<DMat3> = (0..n)
        .map(|i| {
            let d = a.diagonal_block(i);
            if free[i] && d.determinant().abs() > 1e-300 {
                d.inverse()
            } else {
                DMat3::ZERO
            }
        })
        .collect();
    let dot = |u: &[DVec3], v: &[DVec3]| -> f64 { u.iter().zip(v).map(|(p, q)| p.dot(*q)).sum() };
    x.iter_mut().for_each(|v| *v = DVec3::ZERO);
    let mut r: Vec<DVec3> = b
        .iter()
        .zip(free)
        .map(|(v, &f)| if f { *v } else { DVec3::ZERO })
        .collect();
    let b_norm = dot(&r, &r).sqrt();
    if b_norm == 0.0 {
        return CgOutcome {
            iterations: 0,
            relative_residual: 0.0,
            hit_negative_curvature: false,
        };
    }
    let mut z: Vec<DVec3> = r.iter().zip(&precond).map(|(v, p)| *p * *v).collect();
    let mut p = z.clone();
    let mut ap = vec![DVec3::ZERO; n];
    let mut rz = dot(&r, &z);
    let mut rel = 1.0;
    for it in 0..max_iter {
        a.mul_free_rows(&p, free, &mut ap);
        let pap = dot(&p, &ap);
        if pap <= 0.0 {
            if it == 0 {
                // Fall back to the preconditioned steepest-descent direction.
                x.copy_from_slice(&p);
            }
            return CgOutcome {
                iterations: it,
                relative_residual: rel,
                hit_negative_curvature: true,
            };
        }
        let alpha = rz / pap;
        for i in 0..n {
            x[i] += alpha * p[i];
            r[i] -= alpha * ap[i];
        }
        rel = dot(&r, &r).sqrt() / b_norm;
        if rel <= rel_tol {
            return CgOutcome {
                iterations: it + 1,
                relative_residual: rel,
                hit_negative_curvature: false,
            };
        }
        for i in 0..n {
            z[i] = precond[i] * r[i];
        }
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        for i in 0..n {
            p[i] = z[i] + beta * p[i];
        }
    }
    CgOutcome {
        iterations: max_iter,
        relative_residual: rel,
        hit_negative_curvature: false,
    }
}
