//! `.npz` archives (numpy `savez` / `savez_compressed`) with dtype-tolerant, shape-checked reads.
//!
//! Real model files come as f64 or f32 and with integer arrays of any width; readers here accept
//! all of them and convert, and every failure names the file and the array.

use crate::{Error, Result};
use ndarray::{ArrayD, IxDyn};
use ndarray_npy::{NpzReader, NpzWriter};
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

/// An open `.npz` archive for reading.
pub struct NpzArchive {
    path: PathBuf,
    reader: NpzReader<BufReader<File>>,
    names: Vec<String>,
    /// Prepended to every array name ([`Self::set_prefix`]).
    prefix: String,
}

impl NpzArchive {
    /// Opens `path`; a missing file or a corrupt/truncated zip is an error naming the file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = File::open(&path).map_err(|e| Error::io(&path, e))?;
        let mut reader = NpzReader::new(BufReader::new(file)).map_err(|e| {
            Error::format(&path, "archive", format!("a numpy .npz (zip) archive: {e}"))
        })?;
        let names = reader
            .names()
            .map_err(|e| Error::format(&path, "archive", format!("a readable .npz index: {e}")))?;
        Ok(Self {
            path,
            reader,
            names,
            prefix: String::new(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Reads the arrays named `prefix + name` from now on (one archive holding several objects,
    /// e.g. a portable avatar file's `body_model.*`); errors name the full key. `""` = none.
    pub fn set_prefix(&mut self, prefix: &str) {
        self.prefix = prefix.to_string();
    }

    /// The full key of `name` under the current prefix.
    pub fn key(&self, name: &str) -> String {
        format!("{}{name}", self.prefix)
    }

    /// The array names in the archive (without the `.npy` suffix), whatever the prefix.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Whether `name` (under the current prefix) is in the archive.
    pub fn has(&self, name: &str) -> bool {
        let key = self.key(name);
        self.names.contains(&key)
    }

    fn missing(&self, name: &str) -> Error {
        Error::format(
            &self.path,
            self.key(name),
            format!("a required array (archive has: {})", self.names.join(", ")),
        )
    }

    /// A floating-point array (f32 or f64 on disk) as f32; non-finite values are rejected.
    pub fn f32(&mut self, name: &str) -> Result<ArrayD<f32>> {
        if !self.has(name) {
            return Err(self.missing(name));
        }
        let name = &self.key(name);
        let a: ArrayD<f32> = match self.reader.by_name::<ndarray::OwnedRepr<f32>, IxDyn>(name) {
            Ok(a) => a,
            Err(_) => match self.reader.by_name::<ndarray::OwnedRepr<f64>, IxDyn>(name) {
                Ok(a) => a.mapv(|v| v as f32),
                Err(e) => {
                    return Err(Error::format(
                        &self.path,
                        name,
                        format!("a float32 or float64 array: {e}"),
                    ));
                }
            },
        };
        if let Some(i) = a.iter().position(|v| !v.is_finite()) {
            return Err(Error::format(
                &self.path,
                name,
                format!(
                    "finite values (element {i} is {})",
                    a.as_slice_memory_order().map_or(f32::NAN, |s| s[i])
                ),
            ));
        }
        Ok(a)
    }

    /// Like [`Self::f32`] but `None` when the array is absent.
    pub fn f32_opt(&mut self, name: &str) -> Result<Option<ArrayD<f32>>> {
        if self.has(name) {
            self.f32(name).map(Some)
        } else {
            Ok(None)
        }
    }

    /// An integer array of any width/signedness (or float with integral values) as i64.
    pub fn i64(&mut self, name: &str) -> Result<ArrayD<i64>> {
        if !self.has(name) {
            return Err(self.missing(name));
        }
        let name = &self.key(name);
        macro_rules! try_int {
            ($($t:ty),*) => {
                $(
                    if let Ok(a) = self.reader.by_name::<ndarray::OwnedRepr<$t>, IxDyn>(name) {
                        return Ok(a.mapv(|v| v as i64));
                    }
                )*
            };
        }
        try_int!(i64, i32, u32, u64, i16, u16, i8, u8);
        if let Ok(a) = self.reader.by_name::<ndarray::OwnedRepr<f64>, IxDyn>(name)
            && a.iter().all(|v| v.fract() == 0.0 && v.is_finite())
        {
            return Ok(a.mapv(|v| v as i64));
        }
        Err(Error::format(
            &self.path,
            name,
            "an integer array (int8..int64 or uint8..uint64)",
        ))
    }

    /// Like [`Self::i64`] but `None` when the array is absent.
    pub fn i64_opt(&mut self, name: &str) -> Result<Option<ArrayD<i64>>> {
        if self.has(name) {
            self.i64(name).map(Some)
        } else {
            Ok(None)
        }
    }

    /// A uint8 array decoded as UTF-8 text (how pica stores string lists without pickle).
    pub fn text(&mut self, name: &str) -> Result<String> {
        let bytes = self.bytes(name)?;
        String::from_utf8(bytes)
            .map_err(|_| Error::format(&self.path, self.key(name), "UTF-8 text stored as uint8"))
    }

    /// A one-dimensional uint8 array as bytes (how pica stores text and embedded records).
    pub fn bytes(&mut self, name: &str) -> Result<Vec<u8>> {
        if !self.has(name) {
            return Err(self.missing(name));
        }
        let key = self.key(name);
        let a = self
            .reader
            .by_name::<ndarray::OwnedRepr<u8>, ndarray::Ix1>(&key)
            .map_err(|e| Error::format(&self.path, &key, format!("a 1-d uint8 array: {e}")))?;
        Ok(a.into_raw_vec_and_offset().0)
    }

    /// Checks `a`'s shape against `expected` (`None` = any extent) and names the array on failure.
    pub fn check_shape<T>(
        &self,
        name: &str,
        a: &ArrayD<T>,
        expected: &[Option<usize>],
    ) -> Result<()> {
        check_shape(&self.path, &self.key(name), a.shape(), expected)
    }
}

/// Checks a shape against a pattern (`None` = any extent); the error names file and array.
pub fn check_shape(
    path: &Path,
    name: &str,
    shape: &[usize],
    expected: &[Option<usize>],
) -> Result<()> {
    let ok = shape.len() == expected.len()
        && shape
            .iter()
            .zip(expected)
            .all(|(s, e)| e.is_none_or(|e| e == *s));
    if ok {
        return Ok(());
    }
    let pat: Vec<String> = expected
        .iter()
        .map(|e| e.map_or("*".to_string(), |v| v.to_string()))
        .collect();
    Err(Error::format(
        path,
        name,
        format!("shape ({}), found {:?}", pat.join(", "), shape),
    ))
}

/// Builder of a `.npz` file, written atomically on [`NpzOut::finish`].
pub struct NpzOut {
    path: PathBuf,
    tmp: PathBuf,
    writer: Option<NpzWriter<File>>,
    /// Prepended to every array name ([`Self::set_prefix`]).
    prefix: String,
}

impl NpzOut {
    /// Starts a (deflate-compressed) archive at `path`.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        let tmp = path.with_file_name(format!(".{name}.tmp{}", std::process::id()));
        let file = File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        Ok(Self {
            path,
            tmp,
            writer: Some(NpzWriter::new_compressed(file)),
            prefix: String::new(),
        })
    }

    /// Names the arrays added from now on `prefix + name` (see [`NpzArchive::set_prefix`]).
    pub fn set_prefix(&mut self, prefix: &str) {
        self.prefix = prefix.to_string();
    }

    /// Adds one array (any ndarray of a numpy-writable element type).
    pub fn add<A, S, D>(&mut self, name: &str, array: &ndarray::ArrayBase<S, D>) -> Result<()>
    where
        A: ndarray_npy::WritableElement,
        S: ndarray::Data<Elem = A>,
        D: ndarray::Dimension,
    {
        let key = format!("{}{name}", self.prefix);
        let w = self.writer.as_mut().expect("NpzOut used after finish");
        w.add_array(key.as_str(), array)
            .map_err(|e| Error::format(&self.path, &key, format!("writable array: {e}")))
    }

    /// Adds UTF-8 text as a uint8 array (read back with [`NpzArchive::text`]).
    pub fn add_text(&mut self, name: &str, text: &str) -> Result<()> {
        let a = ndarray::Array1::from(text.as_bytes().to_vec());
        self.add(name, &a)
    }

    /// Finishes the archive and moves it into place.
    pub fn finish(mut self) -> Result<PathBuf> {
        let w = self.writer.take().expect("NpzOut finished twice");
        let file = w
            .finish()
            .map_err(|e| Error::format(&self.path, "archive", format!("finished zip: {e}")))?;
        file.sync_all().map_err(|e| Error::io(&self.tmp, e))?;
        std::fs::rename(&self.tmp, &self.path).map_err(|e| Error::io(&self.path, e))?;
        Ok(self.path.clone())
    }
}

impl Drop for NpzOut {
    fn drop(&mut self) {
        if self.writer.is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}
