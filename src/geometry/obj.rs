//! Wavefront OBJ reading and writing: `v`, `vt`, `f` (triangles, quads and n-gons, fan-triangulated
//! `(v0, v_i, v_{i+1})` like tobj), `g`/`o` groups kept as per-face group ids, texture coordinates
//! kept with their own per-face indices (UV seams do not split vertices). Vertex order is the
//! file's order, so vertex ids survive a round trip (tobj reorders vertices by first use and splits
//! them per group, which would break body and garment templates; the tests compare against tobj).
//! Normals (`vn`), materials, lines and points are ignored.

use super::Mesh;
use crate::{Error, Result};
use glam::{Vec2, Vec3};
use std::fmt::Write as _;
use std::path::Path;

/// Texture coordinates with their own indexing: `faces[f][k]` indexes `coords` for corner `k`
/// of mesh face `f`.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjUvs {
    pub coords: Vec<Vec2>,
    pub faces: Vec<[u32; 3]>,
}

/// A mesh read from (or to be written to) an OBJ file.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjMesh {
    pub mesh: Mesh,
    /// Present when every face has texture coordinates.
    pub uvs: Option<ObjUvs>,
    /// Group names (from `g` or `o` lines; `"default"` for faces before any group line).
    pub groups: Vec<String>,
    /// Group id per face, indexing `groups`.
    pub face_groups: Vec<u32>,
}

impl ObjMesh {
    /// A mesh in one group, without UVs.
    pub fn from_mesh(mesh: Mesh) -> Self {
        let n = mesh.face_count();
        Self {
            mesh,
            uvs: None,
            groups: vec!["default".to_string()],
            face_groups: vec![0; n],
        }
    }

    /// Faces belonging to the group called `name` (all its ranges), ascending.
    pub fn faces_in_group(&self, name: &str) -> Vec<usize> {
        match self.groups.iter().position(|g| g == name) {
            Some(gi) => self
                .face_groups
                .iter()
                .enumerate()
                .filter(|&(_, &g)| g as usize == gi)
                .map(|(f, _)| f)
                .collect(),
            None => Vec::new(),
        }
    }

    /// The sub-mesh of the named group, with vertices renumbered in ascending original order;
    /// also returns the original index of each kept vertex.
    pub fn group_mesh(&self, name: &str) -> Result<(Mesh, Vec<u32>)> {
        let faces = self.faces_in_group(name);
        if faces.is_empty() {
            return Err(Error::invalid(
                "OBJ group",
                format!("no faces in group {name:?}; groups are {:?}", self.groups),
            ));
        }
        let mut map = vec![u32::MAX; self.mesh.vertex_count()];
        for &f in &faces {
            for v in self.mesh.faces[f] {
                map[v as usize] = 0;
            }
        }
        let mut kept = Vec::new();
        for (v, m) in map.iter_mut().enumerate() {
            if *m == 0 {
                *m = kept.len() as u32;
                kept.push(v as u32);
            }
        }
        let positions = kept
            .iter()
            .map(|&v| self.mesh.positions[v as usize])
            .collect();
        let new_faces = faces
            .iter()
            .map(|&f| self.mesh.faces[f].map(|v| map[v as usize]))
            .collect();
        Ok((Mesh::new(positions, new_faces)?, kept))
    }

    fn check(&self) -> Result<()> {
        let n = self.mesh.face_count();
        if self.face_groups.len() != n {
            return Err(Error::invalid(
                "OBJ groups",
                format!("{} group ids for {n} faces", self.face_groups.len()),
            ));
        }
        if let Some(&g) = self
            .face_groups
            .iter()
            .find(|&&g| g as usize >= self.groups.len())
        {
            return Err(Error::invalid(
                "OBJ groups",
                format!("group id {g} past the {} groups", self.groups.len()),
            ));
        }
        if let Some(uv) = &self.uvs {
            let m = uv.coords.len();
            if uv.faces.len() != n || uv.faces.iter().flatten().any(|&i| i as usize >= m) {
                return Err(Error::invalid(
                    "OBJ texture coordinates",
                    format!("expected {n} uv faces indexing {m} coordinates"),
                ));
            }
        }
        Ok(())
    }
}

/// Reads an OBJ file.
pub fn read_obj(path: &Path) -> Result<ObjMesh> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_obj(&text, path)
}

/// Parses OBJ text; `path` names the source in error messages (which give the line number).
pub fn parse_obj(text: &str, path: &Path) -> Result<ObjMesh> {
    let mut positions: Vec<Vec3> = Vec::new();
    let mut coords: Vec<Vec2> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut uv_faces: Vec<[u32; 3]> = Vec::new();
    let mut face_has_uv: Option<(bool, usize)> = None;
    let mut groups: Vec<String> = Vec::new();
    let mut face_groups: Vec<u32> = Vec::new();
    let mut current_group: Option<u32> = None;
    let mut corners: Vec<(u32, Option<u32>)> = Vec::new();

    for (ln, raw) in text.lines().enumerate() {
        let line_no = ln + 1;
        let line = raw.split('#').next().unwrap_or("").trim();
        let mut parts = line.split_whitespace();
        let Some(key) = parts.next() else { continue };
        let err =
            |expected: String| Error::format(path, format!("line {line_no} ({key})"), expected);
        match key {
            "v" => {
                let xyz = parse_floats::<3>(&mut parts)
                    .ok_or_else(|| err(format!("three finite coordinates, found {line:?}")))?;
                positions.push(Vec3::from_array(xyz));
            }
            "vt" => {
                let uv = parse_floats::<2>(&mut parts).or_else(|| {
                    // A lone `vt u` is legal; v defaults to 0.
                    line.split_whitespace()
                        .nth(1)
                        .and_then(|s| s.parse::<f32>().ok())
                        .filter(|u| u.is_finite())
                        .map(|u| [u, 0.0])
                });
                let uv = uv.ok_or_else(|| err(format!("finite u [v], found {line:?}")))?;
                coords.push(Vec2::from_array(uv));
            }
            "f" => {
                corners.clear();
                for tok in parts {
                    let mut fields = tok.split('/');
                    let v = fields.next().unwrap_or("");
                    let vi = resolve_index(v, positions.len()).ok_or_else(|| {
                        err(format!(
                            "vertex index in 1..={} (or negative, relative), found {tok:?}",
                            positions.len()
                        ))
                    })?;
                    let ti = match fields.next() {
                        Some(t) if !t.is_empty() => {
                            Some(resolve_index(t, coords.len()).ok_or_else(|| {
                                err(format!(
                                    "texture index in 1..={}, found {tok:?}",
                                    coords.len()
                                ))
                            })?)
                        }
                        _ => None,
                    };
                    corners.push((vi, ti));
                }
                if corners.len() < 3 {
                    return Err(err(format!(
                        "a face with at least 3 corners, found {}",
                        corners.len()
                    )));
                }
                let has_uv = corners[0].1.is_some();
                if corners.iter().any(|c| c.1.is_some() != has_uv) {
                    return Err(err("texture indices on all corners or none".to_string()));
                }
                match face_has_uv {
                    None => face_has_uv = Some((has_uv, line_no)),
                    Some((h, first)) if h != has_uv => {
                        return Err(err(format!(
                            "texture indices on every face or none (line {first} {} them)",
                            if h { "has" } else { "lacks" }
                        )));
                    }
                    _ => {}
                }
                let g = *current_group.get_or_insert_with(|| intern(&mut groups, "default"));
                for i in 1..corners.len() - 1 {
                    let (a, b, c) = (corners[0], corners[i], corners[i + 1]);
                    faces.push([a.0, b.0, c.0]);
                    if has_uv {
                        uv_faces.push([a.1, b.1, c.1].map(|t| t.expect("checked above")));
                    }
                    face_groups.push(g);
                }
            }
            "g" | "o" => {
                let name: Vec<&str> = parts.collect();
                let name = if name.is_empty() {
                    "default".to_string()
                } else {
                    name.join(" ")
                };
                current_group = Some(intern(&mut groups, &name));
            }
            _ => {}
        }
    }
    let n_faces = faces.len();
    let mesh =
        Mesh::new(positions, faces).map_err(|e| Error::format(path, "mesh", e.to_string()))?;
    // Drop group names that received no faces (e.g. an `o` line followed by a `g` line).
    let mut used = vec![false; groups.len()];
    for &g in &face_groups {
        used[g as usize] = true;
    }
    let mut remap = vec![0u32; groups.len()];
    let mut kept = Vec::new();
    for (i, name) in groups.into_iter().enumerate() {
        if used[i] {
            remap[i] = kept.len() as u32;
            kept.push(name);
        }
    }
    let face_groups = face_groups.iter().map(|&g| remap[g as usize]).collect();
    let uvs = match face_has_uv {
        Some((true, _)) => Some(ObjUvs {
            coords,
            faces: uv_faces,
        }),
        _ => None,
    };
    debug_assert!(uvs.as_ref().is_none_or(|u| u.faces.len() == n_faces));
    Ok(ObjMesh {
        mesh,
        uvs,
        groups: kept,
        face_groups,
    })
}

fn intern(groups: &mut Vec<String>, name: &str) -> u32 {
    match groups.iter().position(|g| g == name) {
        Some(i) => i as u32,
        None => {
            groups.push(name.to_string());
            (groups.len() - 1) as u32
        }
    }
}

fn parse_floats<'a, const N: usize>(parts: &mut impl Iterator<Item = &'a str>) -> Option<[f32; N]> {
    let mut out = [0.0f32; N];
    for o in &mut out {
        *o = parts
            .next()?
            .parse::<f32>()
            .ok()
            .filter(|x| x.is_finite())?;
    }
    Some(out)
}

/// OBJ index: 1-based, or negative relative to the `count` elements read so far.
fn resolve_index(s: &str, count: usize) -> Option<u32> {
    let i: i64 = s.parse().ok()?;
    let idx = if i > 0 {
        i - 1
    } else if i < 0 {
        count as i64 + i
    } else {
        return None;
    };
    (0..count as i64).contains(&idx).then_some(idx as u32)
}

/// The OBJ text of `obj`: `v` lines, `vt` lines when UVs exist, and `f` lines (1-based, `v/vt`
/// when UVs exist) with a `g` line wherever the group changes. Floats use Rust's shortest
/// round-trip formatting, so reading the text back gives bit-identical positions.
pub fn obj_string(obj: &ObjMesh) -> Result<String> {
    obj.check()?;
    let mut s = String::with_capacity(obj.mesh.vertex_count() * 32 + obj.mesh.face_count() * 24);
    s.push_str("# written by pica\n");
    for p in &obj.mesh.positions {
        let _ = writeln!(s, "v {} {} {}", p.x, p.y, p.z);
    }
    if let Some(uv) = &obj.uvs {
        for t in &uv.coords {
            let _ = writeln!(s, "vt {} {}", t.x, t.y);
        }
    }
    let mut last_group = None;
    for (f, face) in obj.mesh.faces.iter().enumerate() {
        let g = obj.face_groups[f];
        if last_group != Some(g) {
            let _ = writeln!(s, "g {}", obj.groups[g as usize]);
            last_group = Some(g);
        }
        match &obj.uvs {
            Some(uv) => {
                let t = uv.faces[f];
                let _ = writeln!(
                    s,
                    "f {}/{} {}/{} {}/{}",
                    face[0] + 1,
                    t[0] + 1,
                    face[1] + 1,
                    t[1] + 1,
                    face[2] + 1,
                    t[2] + 1
                );
            }
            None => {
                let _ = writeln!(s, "f {} {} {}", face[0] + 1, face[1] + 1, face[2] + 1);
            }
        }
    }
    Ok(s)
}

/// Writes `obj` to `path` atomically.
pub fn write_obj(path: &Path, obj: &ObjMesh) -> Result<()> {
    let s = obj_string(obj)?;
    crate::io::write_atomic(path, s.as_bytes())
}

/// Writes a plain mesh (one group, no UVs) to `path` atomically.
pub fn write_mesh_obj(path: &Path, mesh: &Mesh) -> Result<()> {
    write_obj(path, &ObjMesh::from_mesh(mesh.clone()))
}
