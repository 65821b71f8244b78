//! MakeHuman / MPFB2 rigs (`rigs/standard/rig.<name>.json`): bones, parents, and the strategies
//! that place each bone's head on the base mesh.
//!
//! A bone is `{"parent": name or "", "head": {"strategy": …}, "tail": …, "roll": …}` with the head
//! strategies `CUBE` (mean of the vertices of the `cube_name` joint-cube group), `VERTEX`
//! (`vertex_index`) and `MEAN` (mean of `vertex_indices`). `default_position` (Blender Z-up
//! metres) is MPFB's position for its own default character, not for the bare base mesh, so it
//! is read only for reference.

use crate::geometry::ObjMesh;
use crate::{Error, Result};
use glam::DVec3;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;

/// How a bone's head is placed on the base mesh.
#[derive(Debug, Clone, PartialEq)]
pub enum HeadStrategy {
    /// Mean of the vertices of the joint-cube group with this name.
    Cube(String),
    /// One vertex of the base mesh.
    Vertex(u32),
    /// Mean of these base-mesh vertices.
    Mean(Vec<u32>),
}

/// One bone: its name, parent (index into [`Rig::bones`], `None` for the root) and head rule.
#[derive(Debug, Clone)]
pub struct Bone {
    pub name: String,
    pub parent: Option<usize>,
    pub head: HeadStrategy,
    /// MPFB's `default_position` of the head converted to Y-up metres, for reference.
    pub default_head: Option<DVec3>,
}

/// A rig with its bones in topological order (root first, every parent before its children).
#[derive(Debug, Clone)]
pub struct Rig {
    pub bones: Vec<Bone>,
}

/// Blender Z-up `(x, y, z)` → pica Y-up `(x, z, −y)`.
pub fn blender_to_y_up(p: [f64; 3]) -> DVec3 {
    DVec3::new(p[0], p[2], -p[1])
}

impl Rig {
    /// Reads a rig JSON file.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let value: Value = serde_json::from_str(&text)
            .map_err(|e| Error::format(path, "JSON", format!("valid JSON: {e}")))?;
        Self::from_json(&value, path)
    }

    /// Parses the rig and orders the bones depth-first from the single root, children by name.
    pub fn from_json(value: &Value, path: &Path) -> Result<Self> {
        let obj = value
            .as_object()
            .ok_or_else(|| Error::format(path, "top level", "an object {bone name: bone}"))?;
        struct Raw {
            parent: String,
            head: HeadStrategy,
            default_head: Option<DVec3>,
        }
        let mut raw: BTreeMap<String, Raw> = BTreeMap::new();
        for (name, bone) in obj {
            let field = |f: &str| format!("{name}.{f}");
            let parent = bone
                .get("parent")
                .and_then(Value::as_str)
                .ok_or_else(|| {
                    Error::format(path, field("parent"), "a string (\"\" for the root)")
                })?
                .to_string();
            let head = bone
                .get("head")
                .ok_or_else(|| Error::format(path, field("head"), "an object"))?;
            let strategy = head.get("strategy").and_then(Value::as_str).unwrap_or("");
            let index = |v: &Value| {
                v.as_u64()
                    .filter(|&i| i <= u32::MAX as u64)
                    .map(|i| i as u32)
            };
            let head_strategy = match strategy {
                "CUBE" => HeadStrategy::Cube(
                    head.get("cube_name")
                        .and_then(Value::as_str)
                        .ok_or_else(|| {
                            Error::format(path, field("head.cube_name"), "a joint-cube group name")
                        })?
                        .to_string(),
                ),
                "VERTEX" => {
                    HeadStrategy::Vertex(head.get("vertex_index").and_then(index).ok_or_else(
                        || Error::format(path, field("head.vertex_index"), "a vertex index"),
                    )?)
                }
                "MEAN" => {
                    let list = head
                        .get("vertex_indices")
                        .and_then(Value::as_array)
                        .and_then(|a| a.iter().map(index).collect::<Option<Vec<u32>>>())
                        .filter(|v| !v.is_empty())
                        .ok_or_else(|| {
                            Error::format(
                                path,
                                field("head.vertex_indices"),
                                "a non-empty list of vertex indices",
                            )
                        })?;
                    HeadStrategy::Mean(list)
                }
                other => {
                    return Err(Error::format(
                        path,
                        field("head.strategy"),
                        format!("one of CUBE, VERTEX, MEAN, found {other:?}"),
                    ));
                }
            };
            let default_head = head
                .get("default_position")
                .and_then(Value::as_array)
                .and_then(|a| {
                    let v: Option<Vec<f64>> = a.iter().map(Value::as_f64).collect();
                    v.filter(|v| v.len() == 3)
                })
                .map(|v| blender_to_y_up([v[0], v[1], v[2]]));
            raw.insert(
                name.clone(),
                Raw {
                    parent,
                    head: head_strategy,
                    default_head,
                },
            );
        }
        let roots: Vec<&String> = raw
            .iter()
            .filter(|(_, b)| b.parent.is_empty())
            .map(|(n, _)| n)
            .collect();
        if roots.len() != 1 {
            return Err(Error::format(
                path,
                "parent",
                format!(
                    "exactly one root bone (parent \"\"), found {}: {roots:?}",
                    roots.len()
                ),
            ));
        }
        for (name, b) in &raw {
            if !b.parent.is_empty() && !raw.contains_key(&b.parent) {
                return Err(Error::format(
                    path,
                    format!("{name}.parent"),
                    format!("the name of a bone in the rig, found {:?}", b.parent),
                ));
            }
        }
        // Depth-first pre-order from the root; BTreeMap iteration gives children in name order.
        let mut order: Vec<String> = Vec::with_capacity(raw.len());
        let mut stack = vec![roots[0].clone()];
        while let Some(n) = stack.pop() {
            let mut children: Vec<&String> = raw
                .iter()
                .filter(|(_, b)| b.parent == n)
                .map(|(c, _)| c)
                .collect();
            children.reverse();
            stack.extend(children.into_iter().cloned());
            order.push(n);
        }
        if order.len() != raw.len() {
            let missing: Vec<&String> = raw.keys().filter(|k| !order.contains(k)).collect();
            return Err(Error::format(
                path,
                "parent",
                format!(
                    "a tree reaching every bone from the root; unreachable (cycle): {missing:?}"
                ),
            ));
        }
        let index_of: BTreeMap<&str, usize> = order
            .iter()
            .enumerate()
            .map(|(i, n)| (n.as_str(), i))
            .collect();
        let bones = order
            .iter()
            .map(|n| {
                let b = raw.remove(n).expect("ordered from raw");
                Bone {
                    name: n.clone(),
                    parent: (!b.parent.is_empty()).then(|| index_of[b.parent.as_str()]),
                    head: b.head,
                    default_head: b.default_head,
                }
            })
            .collect();
        Ok(Rig { bones })
    }

    /// Parent indices in the `BodyModel` convention (−1 for the root).
    pub fn parents(&self) -> Vec<i32> {
        self.bones
            .iter()
            .map(|b| b.parent.map_or(-1, |p| p as i32))
            .collect()
    }

    pub fn names(&self) -> Vec<String> {
        self.bones.iter().map(|b| b.name.clone()).collect()
    }

    /// Head positions in the OBJ's own units and axes, by each bone's strategy.
    /// `source` names the OBJ in errors.
    pub fn head_positions(&self, obj: &ObjMesh, source: &Path) -> Result<Vec<DVec3>> {
        let nv = obj.mesh.vertex_count();
        let mean = |idx: &[u32], what: &str| -> Result<DVec3> {
            if let Some(&bad) = idx.iter().find(|&&i| i as usize >= nv) {
                return Err(Error::format(
                    source,
                    what,
                    format!("vertex indices < {nv} (the rig refers to vertex {bad})"),
                ));
            }
            let sum: DVec3 = idx
                .iter()
                .map(|&i| obj.mesh.positions[i as usize].as_dvec3())
                .sum();
            Ok(sum / idx.len() as f64)
        };
        self.bones
            .iter()
            .map(|b| match &b.head {
                HeadStrategy::Cube(group) => {
                    let faces = obj.faces_in_group(group);
                    if faces.is_empty() {
                        return Err(Error::format(
                            source,
                            format!("g {group}"),
                            format!("the joint-cube group that bone {} is placed by", b.name),
                        ));
                    }
                    let mut vs: Vec<u32> = faces.iter().flat_map(|&f| obj.mesh.faces[f]).collect();
                    vs.sort_unstable();
                    vs.dedup();
                    mean(&vs, &format!("g {group}"))
                }
                HeadStrategy::Vertex(v) => mean(&[*v], &format!("bone {} head", b.name)),
                HeadStrategy::Mean(v) => mean(v, &format!("bone {} head", b.name)),
            })
            .collect()
    }
}
