//! A Wavefront OBJ reader that keeps face groups (`g name`), as MakeHuman's `base.obj` needs:
//! one shared vertex array, faces tagged with their group, groups that may be reopened later in
//! the file, and per-corner texture coordinates.

use crate::{Error, Result};
use std::path::Path;

/// One polygon: per-corner vertex indices and (when present) texture-coordinate indices,
/// zero-based.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    pub vertices: Vec<u32>,
    pub uvs: Option<Vec<u32>>,
    /// Index into [`GroupedObj::groups`].
    pub group: usize,
}

/// The content of a grouped OBJ file, in the file's own units.
#[derive(Debug, Clone, Default)]
pub struct GroupedObj {
    pub positions: Vec<[f64; 3]>,
    pub uvs: Vec<[f64; 2]>,
    /// Group names, in order of first appearance (faces before any `g` are in `"default"`).
    pub groups: Vec<String>,
    pub polygons: Vec<Polygon>,
}

impl GroupedObj {
    /// Index of group `name`, if the file has it.
    pub fn group(&self, name: &str) -> Option<usize> {
        self.groups.iter().position(|g| g == name)
    }

    /// Polygons of group `group`.
    pub fn polygons_of(&self, group: usize) -> impl Iterator<Item = &Polygon> {
        self.polygons.iter().filter(move |p| p.group == group)
    }

    /// Sorted, deduplicated vertex indices used by the faces of `group`.
    pub fn vertices_of(&self, group: usize) -> Vec<u32> {
        let mut v: Vec<u32> = self
            .polygons_of(group)
            .flat_map(|p| p.vertices.iter().copied())
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    }

    /// Reads `path`. Polygons of any size are kept (triangulate with [`fan_triangles`]);
    /// `vn`, `s`, `o`, `usemtl`, `mtllib` lines are ignored.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Parses OBJ text; `path` names the source in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let mut obj = GroupedObj::default();
        let mut current: Option<usize> = None;
        for (ln, line) in text.lines().enumerate() {
            let line = line.trim();
            let field = || format!("line {}", ln + 1);
            let mut it = line.split_whitespace();
            match it.next() {
                Some("v") => {
                    let xyz = parse_floats::<3>(&mut it)
                        .ok_or_else(|| Error::format(path, field(), "`v x y z` with 3 numbers"))?;
                    obj.positions.push(xyz);
                }
                Some("vt") => {
                    let uv = parse_floats::<2>(&mut it)
                        .ok_or_else(|| Error::format(path, field(), "`vt u v` with 2 numbers"))?;
                    obj.uvs.push(uv);
                }
                Some("g") => {
                    let name = it.collect::<Vec<_>>().join(" ");
                    let name = if name.is_empty() {
                        "default".to_string()
                    } else {
                        name
                    };
                    current = Some(match obj.group(&name) {
                        Some(g) => g,
                        None => {
                            obj.groups.push(name);
                            obj.groups.len() - 1
                        }
                    });
                }
                Some("f") => {
                    let group = match current {
                        Some(g) => g,
                        None => {
                            obj.groups.push("default".into());
                            let g = obj.groups.len() - 1;
                            current = Some(g);
                            g
                        }
                    };
                    let mut vertices = Vec::new();
                    let mut uvs = Vec::new();
                    let mut all_uv = true;
                    for corner in it {
                        let mut parts = corner.split('/');
                        let v = parts
                            .next()
                            .and_then(|s| resolve_index(s, obj.positions.len()));
                        let Some(v) = v else {
                            return Err(Error::format(
                                path,
                                field(),
                                format!(
                                    "face corners `v[/vt[/vn]]` with v in 1..={} (or negative, relative), found `{corner}`",
                                    obj.positions.len()
                                ),
                            ));
                        };
                        vertices.push(v);
                        match parts.next().filter(|s| !s.is_empty()) {
                            Some(s) => match resolve_index(s, obj.uvs.len()) {
                                Some(t) => uvs.push(t),
                                None => {
                                    return Err(Error::format(
                                        path,
                                        field(),
                                        format!(
                                            "texture index in 1..={}, found `{corner}`",
                                            obj.uvs.len()
                                        ),
                                    ));
                                }
                            },
                            None => all_uv = false,
                        }
                    }
                    if vertices.len() < 3 {
                        return Err(Error::format(
                            path,
                            field(),
                            "a face with at least 3 corners",
                        ));
                    }
                    obj.polygons.push(Polygon {
                        vertices,
                        uvs: all_uv.then_some(uvs),
                        group,
                    });
                }
                _ => {}
            }
        }
        Ok(obj)
    }
}

fn parse_floats<'a, const N: usize>(it: &mut impl Iterator<Item = &'a str>) -> Option<[f64; N]> {
    let mut out = [0.0f64; N];
    for v in out.iter_mut() {
        *v = it.next()?.parse().ok()?;
        if !v.is_finite() {
            return None;
        }
    }
    Some(out)
}

/// OBJ indices are 1-based, or negative relative to the end of the list so far.
fn resolve_index(s: &str, len: usize) -> Option<u32> {
    let i: i64 = s.parse().ok()?;
    let z = if i > 0 { i - 1 } else { len as i64 + i };
    (z >= 0 && (z as usize) < len).then_some(z as u32)
}

/// Fan triangulation of a polygon's corners `(0, k, k+1)`; quads become `(0,1,2), (0,2,3)`.
pub fn fan_triangles<T: Copy>(corners: &[T]) -> impl Iterator<Item = [T; 3]> + '_ {
    (1..corners.len().saturating_sub(1)).map(move |k| [corners[0], corners[k], corners[k + 1]])
}
