//! Compressed sparse rows: [`Csr`] for adjacency lists and [`CsrMatrix`] for sparse linear operators.

use crate::{Error, Result};
use glam::Vec3;

/// An adjacency structure in compressed-sparse-row form: row `i` is
/// `indices[offsets[i]..offsets[i + 1]]`. Invariant: `offsets` is non-decreasing, starts at 0 and
/// ends at `indices.len()`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Csr {
    offsets: Vec<u32>,
    indices: Vec<u32>,
}

impl Csr {
    /// Builds from `rows` rows given as `(row, value)` pairs; values keep their input order within
    /// a row (a stable counting sort). Errors on a row index `>= rows`.
    pub fn from_pairs(
        rows: usize,
        pairs: impl IntoIterator<Item = (u32, u32)> + Clone,
    ) -> Result<Self> {
        if let Some((r, v)) = pairs.clone().into_iter().find(|&(r, _)| r as usize >= rows) {
            return Err(Error::invalid(
                "CSR pair",
                format!("({r}, {v}) names row {r} of {rows}"),
            ));
        }
        Ok(Self::build(rows, pairs))
    }

    /// [`Self::from_pairs`] for pairs known to be in range.
    pub(crate) fn build(rows: usize, pairs: impl IntoIterator<Item = (u32, u32)> + Clone) -> Self {
        let mut counts = vec![0u32; rows + 1];
        for (r, _) in pairs.clone() {
            counts[r as usize + 1] += 1;
        }
        for i in 0..rows {
            counts[i + 1] += counts[i];
        }
        let offsets = counts.clone();
        let mut cursor = counts;
        let mut indices = vec![0u32; offsets[rows] as usize];
        for (r, v) in pairs {
            let slot = &mut cursor[r as usize];
            indices[*slot as usize] = v;
            *slot += 1;
        }
        Self { offsets, indices }
    }

    /// Builds from explicit offsets and indices, checking the CSR invariant.
    pub fn from_parts(offsets: Vec<u32>, indices: Vec<u32>) -> Result<Self> {
        let ok = offsets.first() == Some(&0)
            && offsets.last().map(|&l| l as usize) == Some(indices.len())
            && offsets.windows(2).all(|w| w[0] <= w[1]);
        if !ok {
            return Err(Error::invalid(
                "CSR offsets",
                "expected non-decreasing offsets from 0 to the index count",
            ));
        }
        Ok(Self { offsets, indices })
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// The entries of row `i`.
    #[inline]
    pub fn row(&self, i: usize) -> &[u32] {
        &self.indices[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }

    /// Number of entries in row `i`.
    #[inline]
    pub fn degree(&self, i: usize) -> usize {
        (self.offsets[i + 1] - self.offsets[i]) as usize
    }

    pub fn offsets(&self) -> &[u32] {
        &self.offsets
    }

    pub fn indices(&self) -> &[u32] {
        &self.indices
    }

    /// Iterates over rows.
    pub fn iter(&self) -> impl Iterator<Item = &[u32]> {
        (0..self.rows()).map(move |i| self.row(i))
    }
}

/// A sparse `rows × cols` matrix of f32 in CSR form with sorted, unique column indices per row.
#[derive(Debug, Clone, PartialEq)]
pub struct CsrMatrix {
    cols: usize,
    offsets: Vec<usize>,
    col_indices: Vec<u32>,
    values: Vec<f32>,
}

impl CsrMatrix {
    /// Assembles from triplets `(row, col, value)`; duplicates are summed (the usual finite-element
    /// assembly rule).
    pub fn from_triplets(
        rows: usize,
        cols: usize,
        triplets: impl IntoIterator<Item = (u32, u32, f32)>,
    ) -> Result<Self> {
        let mut t: Vec<(u32, u32, f32)> = triplets.into_iter().collect();
        if let Some(&(r, c, _)) = t
            .iter()
            .find(|&&(r, c, _)| r as usize >= rows || c as usize >= cols)
        {
            return Err(Error::invalid(
                "sparse matrix entry",
                format!("({r}, {c}) lies outside a {rows}×{cols} matrix"),
            ));
        }
        t.sort_unstable_by_key(|&(r, c, _)| (r, c));
        let mut offsets = vec![0usize; rows + 1];
        let mut col_indices = Vec::with_capacity(t.len());
        let mut values: Vec<f32> = Vec::with_capacity(t.len());
        let mut last: Option<(u32, u32)> = None;
        for (r, c, v) in t {
            if last == Some((r, c)) {
                *values.last_mut().expect("an entry was pushed") += v;
            } else {
                col_indices.push(c);
                values.push(v);
                offsets[r as usize + 1] += 1;
                last = Some((r, c));
            }
        }
        for i in 0..rows {
            offsets[i + 1] += offsets[i];
        }
        Ok(Self {
            cols,
            offsets,
            col_indices,
            values,
        })
    }

    pub fn rows(&self) -> usize {
        self.offsets.len() - 1
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.values.len()
    }

    /// Row `i` as (column indices, values).
    pub fn row(&self, i: usize) -> (&[u32], &[f32]) {
        let r = self.offsets[i]..self.offsets[i + 1];
        (&self.col_indices[r.clone()], &self.values[r])
    }

    /// The entry at `(i, j)`, zero when not stored.
    pub fn get(&self, i: usize, j: usize) -> f32 {
        let (c, v) = self.row(i);
        c.binary_search(&(j as u32)).map(|k| v[k]).unwrap_or(0.0)
    }

    /// `y = A x` for a scalar field.
    pub fn apply(&self, x: &[f32]) -> Result<Vec<f32>> {
        self.check_len(x.len())?;
        Ok((0..self.rows())
            .map(|i| {
                let (c, v) = self.row(i);
                c.iter().zip(v).map(|(&j, &a)| a * x[j as usize]).sum()
            })
            .collect())
    }

    /// `y = A x` applied to each coordinate of a vector field.
    pub fn apply_vec3(&self, x: &[Vec3]) -> Result<Vec<Vec3>> {
        self.check_len(x.len())?;
        Ok((0..self.rows())
            .map(|i| {
                let (c, v) = self.row(i);
                c.iter()
                    .zip(v)
                    .fold(Vec3::ZERO, |acc, (&j, &a)| acc + a * x[j as usize])
            })
            .collect())
    }

    fn check_len(&self, n: usize) -> Result<()> {
        if n != self.cols {
            return Err(Error::invalid(
                "sparse matrix operand",
                format!("expected {} entries, got {n}", self.cols),
            ));
        }
        Ok(())
    }
}
