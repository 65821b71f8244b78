//! Nearest-vertex queries over a point set with a kiddo kd-tree (exact, squared-Euclidean).

use crate::{Error, Result};
use glam::Vec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use std::num::NonZeroUsize;

/// A neighbour found by a query: the point's index and its Euclidean distance to the query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    pub index: u32,
    pub distance: f32,
}

/// A kd-tree over a fixed set of points (for instance mesh vertices).
pub struct PointTree {
    tree: ImmutableKdTree<f32, 3>,
    len: usize,
}

impl std::fmt::Debug for PointTree {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PointTree").field("len", &self.len).finish()
    }
}

impl PointTree {
    /// Builds the tree. Errors on an empty set, non-finite points or more than `u32::MAX` points.
    pub fn new(points: &[Vec3]) -> Result<Self> {
        if points.is_empty() {
            return Err(Error::invalid("kd-tree points", "the point set is empty"));
        }
        if let Some(i) = points.iter().position(|p| !p.is_finite()) {
            return Err(Error::invalid(
                "kd-tree points",
                format!("point {i} is not finite: {:?}", points[i]),
            ));
        }
        let arr: Vec<[f32; 3]> = points.iter().map(|p| p.to_array()).collect();
        let tree = ImmutableKdTree::new_from_slice(&arr)
            .map_err(|e| Error::invalid("kd-tree points", format!("{e:?}")))?;
        Ok(Self {
            tree,
            len: points.len(),
        })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: the tree holds at least one point.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The nearest point to `q`; `None` only when `q` is not finite.
    pub fn nearest(&self, q: Vec3) -> Option<Neighbour> {
        if !q.is_finite() {
            return None;
        }
        let r = self
            .tree
            .query(&q.to_array())
            .nearest_one::<SquaredEuclidean<f32>>()
            .execute();
        Some(Neighbour {
            index: r.item,
            distance: r.distance.sqrt(),
        })
    }

    /// The `k` nearest points to `q`, nearest first (fewer if the set is smaller; none for a
    /// non-finite `q`).
    pub fn nearest_k(&self, q: Vec3, k: usize) -> Vec<Neighbour> {
        let Some(k) = NonZeroUsize::new(k.min(self.len)).filter(|_| q.is_finite()) else {
            return Vec::new();
        };
        self.tree
            .query(&q.to_array())
            .nearest_n::<SquaredEuclidean<f32>>(k)
            .execute()
            .into_iter()
            .map(|r| Neighbour {
                index: r.item,
                distance: r.distance.sqrt(),
            })
            .collect()
    }

    /// All points within `radius` of `q` (inclusive), nearest first (none for a non-finite `q`).
    pub fn within(&self, q: Vec3, radius: f32) -> Vec<Neighbour> {
        if !q.is_finite() {
            return Vec::new();
        }
        self.tree
            .query(&q.to_array())
            .within::<SquaredEuclidean<f32>>(radius * radius)
            .execute()
            .into_iter()
            .map(|r| Neighbour {
                index: r.item,
                distance: r.distance.sqrt(),
            })
            .collect()
    }

    /// [`Self::nearest`] for many queries in parallel; errors naming the first non-finite query.
    pub fn nearest_batch(&self, queries: &[Vec3]) -> Result<Vec<Neighbour>> {
        if let Some(i) = queries.iter().position(|q| !q.is_finite()) {
            return Err(Error::invalid(
                "nearest-vertex queries",
                format!("query {i} is not finite: {}", queries[i]),
            ));
        }
        Ok(queries
            .par_iter()
            .with_min_len(256)
            .map(|&q| self.nearest(q).expect("finite query"))
            .collect())
    }

    /// [`Self::within`] for many queries in parallel (e.g. HOOD's body edges: every body vertex
    /// within a radius of each cloth vertex); errors naming the first non-finite query.
    pub fn within_batch(&self, queries: &[Vec3], radius: f32) -> Result<Vec<Vec<Neighbour>>> {
        if let Some(i) = queries.iter().position(|q| !q.is_finite()) {
            return Err(Error::invalid(
                "radius queries",
                format!("query {i} is not finite: {}", queries[i]),
            ));
        }
        Ok(queries
            .par_iter()
            .with_min_len(64)
            .map(|&q| self.within(q, radius))
            .collect())
    }
}
