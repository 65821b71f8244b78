//! Portable avatar files: a trained avatar in one `.npz`, without its capture or run folder, so
//! that it can be shipped, shared and worn (`pica tryon --garment FILE`), animated and rendered
//! anywhere. `pica avatar export --run RUN --out FILE.npz` writes one.
//!
//! An [`Avatar`] is rebuilt from its [`AvatarInit`] (body model, fitted training poses — they
//! fix the frame count and the PCA pose code — and the canonical clothing template), its
//! [`AvatarConfig`] and its Burn record, so the file holds exactly those, each under its own key
//! prefix of one (deflate-compressed) archive:
//!
//! | key | content |
//! |---|---|
//! | `format` | the text `pica-avatar/1` ([`FORMAT`]) |
//! | `info` | JSON [`AvatarFileInfo`] (source run, iterations, background, counts) |
//! | `avatar_config` | the `[avatar]` table as TOML |
//! | `body_model.*` | the body model, in pica's body-model layout ([`BodyModel::write_npz`]) |
//! | `poses.*` | the fitted training poses, in pica's motion layout ([`BodySequence::write_npz`]) |
//! | `clothing.vertices`, `clothing.faces` | the canonical clothing template `(V, 3)` f32, `(F, 3)` i64; absent for a single-layer avatar |
//! | `record` | the avatar's Burn record (burnpack bytes, as `avatar.bpk` in a checkpoint) |
//!
//! Reading checks each part as its own loader does, then the record against the avatar the
//! parts rebuild; every error names the file and the key.

use super::{Avatar, AvatarConfig, AvatarInit};
use crate::body::{BodyModel, BodySequence};
use crate::geometry::Mesh;
use crate::io::npz::{NpzArchive, NpzOut};
use crate::{Error, Result};
use burn::module::Module;
use burn::tensor::Device;
use glam::Vec3;
use ndarray::{Array1, Array2, Ix2};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The `format` entry of a portable avatar file.
pub const FORMAT: &str = "pica-avatar/1";

/// What a portable avatar file says about itself (the `info` entry).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AvatarFileInfo {
    /// The run it was exported from, as given to the exporter.
    pub source: String,
    /// Training iterations of the exported checkpoint.
    pub iterations: usize,
    /// The training config's `data.background` (composited behind renders).
    pub background: [f32; 3],
    /// Gaussians of the body and the clothing layer.
    pub body_gaussians: usize,
    pub clothing_gaussians: usize,
    /// The pica version that wrote the file.
    pub version: String,
}

/// A portable avatar file, read back.
#[derive(Debug, Clone)]
pub struct AvatarFile {
    pub info: AvatarFileInfo,
    /// The avatar in evaluation mode (no autodiff), as [`crate::train::run::load_run`] gives it.
    pub avatar: Avatar,
    /// The body model it was trained on (the wearer's skinning weights come from it in try-on).
    pub body_model: BodyModel,
    /// The file.
    pub path: PathBuf,
}

/// Writes `avatar`, trained from `init` (the run's body model, poses and clothing template), to
/// `path` atomically. `info`'s Gaussian counts are filled in from the avatar.
pub fn save_avatar_file(
    path: &Path,
    init: &AvatarInit,
    avatar: &Avatar,
    info: &AvatarFileInfo,
) -> Result<()> {
    if avatar.frame_count() != init.poses.frame_count() {
        return Err(Error::invalid(
            "avatar export",
            format!(
                "an init with the avatar's {} training frames, got {}",
                avatar.frame_count(),
                init.poses.frame_count()
            ),
        ));
    }
    let info = AvatarFileInfo {
        body_gaussians: avatar.body.gaussian_count(),
        clothing_gaussians: avatar.clothing.as_ref().map_or(0, |c| c.gaussian_count()),
        ..info.clone()
    };
    let config = toml::to_string(avatar.config())
        .map_err(|e| Error::invalid("avatar config", format!("cannot serialise: {e}")))?;
    let info_json = serde_json::to_string_pretty(&info)
        .map_err(|e| Error::invalid("avatar file info", format!("cannot serialise: {e}")))?;
    let record = avatar.record_bytes()?;
    let mut out = NpzOut::create(path)?;
    out.add_text("format", FORMAT)?;
    out.add_text("info", &info_json)?;
    out.add_text("avatar_config", &config)?;
    out.set_prefix("body_model.");
    init.body.write_npz(&mut out)?;
    out.set_prefix("poses.");
    init.poses.write_npz(&mut out)?;
    out.set_prefix("");
    if let Some(c) = &init.clothing {
        let v = Array2::from_shape_fn((c.vertex_count(), 3), |(i, k)| c.positions[i][k]);
        let f = Array2::from_shape_fn((c.faces.len(), 3), |(i, k)| c.faces[i][k] as i64);
        out.add("clothing.vertices", &v)?;
        out.add("clothing.faces", &f)?;
    }
    out.add("record", &Array1::from(record))?;
    out.finish()?;
    Ok(())
}

/// Reads a file written by [`save_avatar_file`], on `device`.
pub fn load_avatar_file(path: &Path, device: &Device) -> Result<AvatarFile> {
    let mut npz = NpzArchive::open(path)?;
    if !npz.has("format") {
        return Err(Error::format(
            path,
            "format",
            format!(
                "a pica portable avatar file (an .npz with a `format` entry \"{FORMAT}\", written by \
                 `pica avatar export`)"
            ),
        ));
    }
    let format = npz.text("format")?;
    if format != FORMAT {
        return Err(Error::format(
            path,
            "format",
            format!("\"{FORMAT}\", found {format:?}"),
        ));
    }
    let info: AvatarFileInfo = serde_json::from_str(&npz.text("info")?)
        .map_err(|e| Error::format(path, "info", format!("the avatar file's JSON info ({e})")))?;
    let config: AvatarConfig = crate::config::parse_config(
        &path.join("avatar_config"),
        &npz.text("avatar_config")?,
        &[],
    )?;
    npz.set_prefix("body_model.");
    let body = BodyModel::read_npz(&mut npz)?;
    npz.set_prefix("poses.");
    let poses = BodySequence::read_npz(&mut npz)?;
    npz.set_prefix("");
    let clothing = match (npz.has("clothing.vertices"), npz.has("clothing.faces")) {
        (false, false) => None,
        (true, true) => Some(read_mesh(&mut npz, "clothing.")?),
        _ => {
            return Err(Error::format(
                path,
                "clothing",
                "both clothing.vertices and clothing.faces, or neither",
            ));
        }
    };
    let record = npz.bytes("record")?;
    let init = AvatarInit {
        body,
        poses,
        clothing,
    };
    let avatar = Avatar::from_record_bytes(&init, &config, device, record, path)?.valid();
    Ok(AvatarFile {
        info,
        avatar,
        body_model: init.body,
        path: path.to_path_buf(),
    })
}

fn read_mesh(npz: &mut NpzArchive, prefix: &str) -> Result<Mesh> {
    let path = npz.path().to_path_buf();
    npz.set_prefix(prefix);
    let v = npz.f32("vertices")?;
    npz.check_shape("vertices", &v, &[None, Some(3)])?;
    let f = npz.i64("faces")?;
    npz.check_shape("faces", &f, &[None, Some(3)])?;
    let v = v.into_dimensionality::<Ix2>().expect("checked");
    let nv = v.nrows() as i64;
    let mut faces = Vec::with_capacity(f.shape()[0]);
    for row in f.rows() {
        if row.iter().any(|&x| x < 0 || x >= nv) {
            return Err(Error::format(
                &path,
                npz.key("faces"),
                format!("vertex indices in [0, {nv}), found {:?}", row.to_vec()),
            ));
        }
        faces.push([row[0] as u32, row[1] as u32, row[2] as u32]);
    }
    let key = npz.key("vertices");
    npz.set_prefix("");
    let positions = v
        .rows()
        .into_iter()
        .map(|r| Vec3::new(r[0], r[1], r[2]))
        .collect();
    Mesh::new(positions, faces)
        .map_err(|e| Error::format(&path, key, format!("a clothing mesh ({e})")))
}
