//! PyTorch checkpoints (`torch.save` zip archives): the named float tensors of a state dict.
//!
//! [`StateDict`] is the form every importer of PyTorch weights consumes (HOOD's cloth GNN, LPIPS):
//! parameter name → [`PthTensor`], dense row-major `f32` in PyTorch's own layout (a Linear weight
//! is `[out, in]`; the consumer transposes).
//!
//! A `torch.save` file (PyTorch ≥ 1.6) is a zip archive: `<root>/data.pkl` is a pickle of the
//! saved object, in which every tensor is a call
//! `torch._utils._rebuild_tensor_v2(storage, offset, size, stride, …)` whose `storage` is a
//! persistent id `('storage', torch.FloatStorage, key, location, numel)`; the storage's raw
//! little-endian bytes are the entry `<root>/data/<key>` (`<root>` is named after the file that
//! was saved, so it varies). [`read_state_dict`] runs the pickle opcodes `torch.save` writes
//! (module `pickle`), rebuilds each tensor from its storage, offset, shape and strides (a transposed,
//! sliced or expanded view is gathered into C order; tensors sharing one storage each get their
//! own copy) and walks dicts, `OrderedDict`s, lists and tuples, naming each tensor by its dotted
//! path. Values that are not tensors (numbers, strings, a saved config, optimizer
//! hyper-parameters, Python objects it does not know) are skipped. The zip entries are read with
//! the `zip` crate `.npz` files already use; the pickle machine is our own, over the opcodes of
//! protocols 2–4. (Burn's `pytorch-reader` 0.22.1 reads these files too, but brings a second
//! zip major version and eight more crates for what is one small module here.)

mod pickle;

use crate::{Error, Result};
use pickle::{StorageRef, TensorRef, Value};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::Read;
use std::path::Path;

/// One tensor of a state dict: its shape and its values, row-major (C order), as `f32`.
#[derive(Debug, Clone, PartialEq)]
pub struct PthTensor {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

impl PthTensor {
    /// Number of elements the shape describes.
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }
}

/// Parameter name (PyTorch's dotted key, e.g. `model._learned_model.decoder.layers.0.weight`)
/// → tensor, in key order.
pub type StateDict = BTreeMap<String, PthTensor>;

/// Reads every tensor of the `torch.save` archive at `path` as `f32`.
///
/// With `top_level_key = Some(k)` only the value under key `k` of the saved dict is read
/// (HOOD's checkpoints are `{'training_module': state_dict, 'config': …, 'optimizer': …}`, so
/// `Some("training_module")` gives the model's parameters with their `model.` prefix); with
/// `None` the whole saved object is walked. Keys are the dotted paths below the selected value
/// (`model._learned_model.decoder.layers.0.weight`); a list element's index and an integer dict
/// key are path segments like any other.
///
/// Element types: f32 as stored; f64, f16 and bf16 are rounded to f32; integer and bool tensors
/// (e.g. an `int64` step counter) are converted by value (integers above 2²⁴ lose precision).
///
/// Errors (each names `path`): the file is missing or unreadable; it is not a zip archive or
/// has no `data.pkl`; the pickle is corrupt or uses an opcode `torch.save` does not write;
/// `top_level_key` is absent (the message lists the keys present) or does not hold a dict; a
/// tensor has an element type no `f32` can represent (complex, quantized); a storage entry is
/// missing or shorter than a tensor view of it needs; the archive says it is big-endian.
pub fn read_state_dict(path: &Path, top_level_key: Option<&str>) -> Result<StateDict> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let mut archive = zip::ZipArchive::new(file).map_err(|e| {
        Error::format(
            path,
            "archive",
            format!("a torch.save zip archive (<root>/data.pkl, <root>/data/N): {e}"),
        )
    })?;
    let root = archive_root(&archive).ok_or_else(|| {
        Error::format(
            path,
            "data.pkl",
            "an entry <root>/data.pkl (the pickle torch.save writes); the archive has none",
        )
    })?;
    if let Some(order) = read_entry(&mut archive, &format!("{root}/byteorder")) {
        let order = order.map_err(|e| Error::format(path, "byteorder", e))?;
        if order.trim_ascii() != b"little" {
            return Err(Error::format(
                path,
                "byteorder",
                format!(
                    "'little' (only little-endian files are supported), found '{}'",
                    String::from_utf8_lossy(order.trim_ascii())
                ),
            ));
        }
    }
    let pkl = read_entry(&mut archive, &format!("{root}/data.pkl"))
        .unwrap_or_else(|| Err("a readable data.pkl entry".to_string()))
        .map_err(|e| Error::format(path, "data.pkl", e))?;
    let saved = pickle::load(&pkl).map_err(|e| Error::format(path, "data.pkl", e))?;

    let selected = match top_level_key {
        None => saved,
        Some(key) => select_key(saved, key).map_err(|why| Error::format(path, key, why))?,
    };
    if !matches!(selected, Value::Dict(_)) {
        return Err(Error::format(
            path,
            top_level_key.unwrap_or("data.pkl"),
            format!("a dict of tensors, found {}", selected.type_name()),
        ));
    }
    let mut tensors = Vec::new();
    collect_tensors(selected, &mut String::new(), &mut tensors);

    let mut dict = StateDict::new();
    let mut storages: BTreeMap<String, (pickle::DType, Vec<u8>)> = BTreeMap::new();
    for (name, tensor) in tensors {
        let StorageRef { key, dtype } = &tensor.storage;
        let dtype = dtype.clone().map_err(|class| {
            Error::format(
                path,
                &name,
                format!("a tensor of a real element type, found storage class {class}"),
            )
        })?;
        if !storages.contains_key(key) {
            let entry = format!("{root}/data/{key}");
            let bytes = read_entry(&mut archive, &entry)
                .ok_or_else(|| {
                    Error::format(
                        path,
                        &name,
                        format!("a tensor whose storage entry {entry} exists; it is missing"),
                    )
                })?
                .map_err(|e| Error::format(path, &name, e))?;
            storages.insert(key.clone(), (dtype, bytes));
        }
        let (stored_dtype, bytes) = &storages[key];
        if *stored_dtype != dtype {
            return Err(Error::format(
                path,
                &name,
                format!("storage {key} read as {dtype:?} and as {stored_dtype:?}"),
            ));
        }
        let data = gather(&tensor, dtype, bytes).map_err(|why| Error::format(path, &name, why))?;
        dict.insert(
            name,
            PthTensor {
                shape: tensor.shape,
                data,
            },
        );
    }
    Ok(dict)
}

/// The `<root>` of `<root>/data.pkl`, the archive's top-level folder.
fn archive_root(archive: &zip::ZipArchive<File>) -> Option<String> {
    archive.file_names().find_map(|name| {
        let root = name.strip_suffix("/data.pkl")?;
        (!root.contains('/')).then(|| root.to_string())
    })
}

/// The bytes of entry `name`, `None` when the archive has no such entry.
fn read_entry(
    archive: &mut zip::ZipArchive<File>,
    name: &str,
) -> Option<std::result::Result<Vec<u8>, String>> {
    let mut entry = match archive.by_name(name) {
        Ok(entry) => entry,
        Err(zip::result::ZipError::FileNotFound) => return None,
        Err(e) => return Some(Err(format!("a readable zip entry {name}: {e}"))),
    };
    let mut bytes = Vec::with_capacity(entry.size() as usize);
    Some(
        entry
            .read_to_end(&mut bytes)
            .map(|_| bytes)
            .map_err(|e| format!("a readable zip entry {name}: {e}")),
    )
}

/// `saved[key]` of the saved dict, or why not.
fn select_key(saved: Value, key: &str) -> std::result::Result<Value, String> {
    let Value::Dict(entries) = saved else {
        return Err(format!(
            "a top-level key of the saved dict, but the file holds a {}",
            saved.type_name()
        ));
    };
    let mut present = Vec::new();
    for (k, v) in entries {
        match k.as_key() {
            Some(name) if name == key => return Ok(v),
            Some(name) => present.push(name),
            None => {}
        }
    }
    Err(format!(
        "a top-level key of the saved dict; keys present: {}",
        present.join(", ")
    ))
}

/// Every tensor below `value`, named by its dotted path from the walk's start.
fn collect_tensors(value: Value, path: &mut String, out: &mut Vec<(String, TensorRef)>) {
    let mut child = |segment: String, value: Value, path: &mut String| {
        let len = path.len();
        if !path.is_empty() {
            path.push('.');
        }
        path.push_str(&segment);
        collect_tensors(value, path, out);
        path.truncate(len);
    };
    match value {
        Value::Tensor(t) => out.push((path.clone(), *t)),
        Value::Dict(entries) => {
            for (k, v) in entries {
                if let Some(segment) = k.as_key() {
                    child(segment, v, path);
                }
            }
        }
        Value::List(items) | Value::Tuple(items) => {
            for (i, v) in items.into_iter().enumerate() {
                child(i.to_string(), v, path);
            }
        }
        _ => {}
    }
}

/// The tensor's elements in C order, read from its storage's bytes through offset and strides.
fn gather(
    t: &TensorRef,
    dtype: pickle::DType,
    bytes: &[u8],
) -> std::result::Result<Vec<f32>, String> {
    let size = dtype.size();
    let available = bytes.len() / size;
    let numel: usize = t.shape.iter().product();
    if numel == 0 {
        return Ok(Vec::new());
    }
    // The largest element offset the view touches (strides are non-negative in torch.save).
    let last = t.offset
        + t.shape
            .iter()
            .zip(&t.stride)
            .map(|(&n, &s)| (n - 1) * s)
            .sum::<usize>();
    if last >= available {
        return Err(format!(
            "a storage of at least {} elements for shape {:?}, offset {}, strides {:?}; storage {} holds {available}",
            last + 1,
            t.shape,
            t.offset,
            t.stride,
            t.storage.key
        ));
    }
    let mut out = Vec::with_capacity(numel);
    let mut index = vec![0usize; t.shape.len()];
    for _ in 0..numel {
        let at = t.offset
            + index
                .iter()
                .zip(&t.stride)
                .map(|(i, s)| i * s)
                .sum::<usize>();
        out.push(dtype.to_f32(&bytes[at * size..(at + 1) * size]));
        for d in (0..index.len()).rev() {
            index[d] += 1;
            if index[d] < t.shape[d] {
                break;
            }
            index[d] = 0;
        }
    }
    Ok(out)
}
