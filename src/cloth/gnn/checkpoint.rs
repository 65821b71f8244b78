//! pica's own cloth-GNN files (`.bpk`): a short header, then the Burn burnpack record of the
//! [`GnnNetwork`], so a file alone rebuilds the model:
//!
//! ```text
//! b"PICAGNN1" | u32 LE n | n bytes: the GnnConfig as TOML | u32 LE m | m bytes: the normaliser
//! statistics as JSON | the burnpack record (Module::into_record().into_bytes())
//! ```
//! [`load_model`] also reads HOOD `.pth` checkpoints.

use super::config::GnnConfig;
use super::hood::{from_hood_state_dict, infer_hood_config};
use super::normalizer::Normalizers;
use super::{ClothGnn, GnnNetwork};
use crate::{Error, Result};
use burn::module::Module;
use burn::tensor::{Bytes, Device};
use std::path::Path;

/// First bytes of a pica cloth-GNN file.
pub const MAGIC: &[u8; 8] = b"PICAGNN1";
/// Name of the config section in errors.
pub const CONFIG_KEY: &str = "config";
/// Name of the normaliser section in errors.
pub const NORMALIZERS_KEY: &str = "normalizers";

/// Splits `n` bytes off the front of `rest` after a u32 length.
fn section<'a>(rest: &mut &'a [u8], source: &Path, what: &str) -> Result<&'a [u8]> {
    if rest.len() < 4 {
        return Err(Error::format(
            source,
            what,
            "a length-prefixed section (file truncated)",
        ));
    }
    let n = u32::from_le_bytes([rest[0], rest[1], rest[2], rest[3]]) as usize;
    if rest.len() < 4 + n {
        return Err(Error::format(
            source,
            what,
            format!("{n} bytes (file truncated at {})", rest.len() - 4),
        ));
    }
    let s = &rest[4..4 + n];
    *rest = &rest[4 + n..];
    Ok(s)
}

impl ClothGnn {
    /// The model as `.bpk` bytes (see the module doc).
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let record = self
            .network
            .clone()
            .into_record()
            .into_bytes()
            .map_err(|e| Error::invalid("GNN record", format!("cannot serialise: {e:?}")))?;
        let config = toml::to_string(self.config())
            .map_err(|e| Error::invalid("GNN config", format!("cannot serialise: {e}")))?;
        let norms = serde_json::to_string(&self.normalizers)
            .map_err(|e| Error::invalid("GNN normalisers", format!("cannot serialise: {e}")))?;
        let mut out = Vec::with_capacity(record.len() + config.len() + norms.len() + 16);
        out.extend_from_slice(MAGIC);
        for part in [config.as_bytes(), norms.as_bytes()] {
            out.extend_from_slice(&(part.len() as u32).to_le_bytes());
            out.extend_from_slice(part);
        }
        out.extend_from_slice(&record);
        Ok(out)
    }

    /// Writes [`Self::to_bytes`] to `path` atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::io::write_atomic(path, &self.to_bytes()?)
    }

    /// A model from `.bpk` bytes read from `source` (named in errors). A record whose tensors do
    /// not match the stored config (other widths, depth, schedule) is an error.
    pub fn from_bytes(bytes: Vec<u8>, source: &Path, device: &Device) -> Result<Self> {
        if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
            return Err(Error::format(
                source,
                "header",
                "a pica cloth-GNN file (starting with PICAGNN1)",
            ));
        }
        let mut rest = &bytes[MAGIC.len()..];
        let text = std::str::from_utf8(section(&mut rest, source, CONFIG_KEY)?)
            .map_err(|_| Error::format(source, CONFIG_KEY, "UTF-8 TOML"))?;
        let config: GnnConfig = crate::config::parse_config(source, text, &[])?;
        let norms: Normalizers =
            serde_json::from_slice(section(&mut rest, source, NORMALIZERS_KEY)?).map_err(|e| {
                Error::format(
                    source,
                    NORMALIZERS_KEY,
                    format!("normaliser statistics ({e})"),
                )
            })?;
        let record_bytes = rest.to_vec();
        for (name, n) in norms.named() {
            let want = Normalizers::default();
            let size = want
                .named()
                .iter()
                .find(|(k, _)| *k == name)
                .map_or(0, |(_, w)| w.size());
            if n.size() != size || n.acc_sum_squared.len() != size {
                return Err(Error::format(
                    source,
                    format!("{NORMALIZERS_KEY}.{name}"),
                    format!("{size} columns, found {}", n.size()),
                ));
            }
        }
        let schedule = config.schedule()?;
        let fresh = GnnNetwork::from_config(&config, &schedule, device);
        let record = burn::store::ModuleRecord::from_bytes(Bytes::from_bytes_vec(record_bytes))
            .map_err(|e| {
                Error::format(source, "record", format!("a burnpack GNN record ({e:?})"))
            })?;
        let network = fresh.try_load_record(record).map_err(|e| {
            Error::format(
                source,
                "record",
                format!(
                    "parameters of a model of width {} with {} hidden layers, {} coarse levels and {} blocks, as its config says ({e:?})",
                    config.latent_size,
                    config.mlp_hidden_layers,
                    config.coarse_levels,
                    schedule.blocks.len()
                ),
            )
        })?;
        ClothGnn::from_parts(config, network, norms, device)
    }

    /// Reads a `.bpk` written by [`Self::save`].
    pub fn load(path: &Path, device: &Device) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Self::from_bytes(bytes, path, device)
    }
}

/// A model from a pica `.bpk`, or from a HOOD `.pth` checkpoint (`training_module` entry) with
/// `config` (default: widths inferred from the tensors, HOOD postcvpr's schedule).
pub fn load_model(path: &Path, config: Option<GnnConfig>, device: &Device) -> Result<ClothGnn> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or_default()
        .to_ascii_lowercase();
    match ext.as_str() {
        "pth" | "pt" => {
            let sd = read_hood_pth(path)?;
            let config = match config {
                Some(c) => c,
                None => infer_hood_config(&sd, path)?,
            };
            from_hood_state_dict(&sd, config, path, device)
        }
        _ => {
            let gnn = ClothGnn::load(path, device)?;
            if let Some(c) = config
                && &c != gnn.config()
            {
                return Err(Error::format(
                    path,
                    CONFIG_KEY,
                    format!(
                        "the given config ({c:?}); the file holds {:?}",
                        gnn.config()
                    ),
                ));
            }
            Ok(gnn)
        }
    }
}

/// HOOD's state dict from a `.pth` file (its `training_module` entry).
fn read_hood_pth(path: &Path) -> Result<crate::io::pth::StateDict> {
    crate::io::pth::read_state_dict(path, Some("training_module"))
}
