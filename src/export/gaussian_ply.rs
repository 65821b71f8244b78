//! The standard 3DGS `.ply` (graphdeco-inria `GaussianModel.save_ply` / `load_ply`).
//!
//! Canonical layout, written by [`write_gaussian_ply`] (binary little endian, all `float`):
//!
//! ```text
//! x y z  nx ny nz  f_dc_0 f_dc_1 f_dc_2  f_rest_0 … f_rest_{3(K−1)−1}  opacity
//! scale_0 scale_1 scale_2  rot_0 rot_1 rot_2 rot_3
//! ```
//!
//! `opacity` is the pre-sigmoid logit, `scale_*` are log-scales, `rot_*` is `(w, x, y, z)`, and
//! `f_rest` is channel-major: `f_rest_{c·(K−1) + k−1}` is coefficient `k ≥ 1` of channel `c`
//! (`K = (l+1)²`), so the SH degree follows from the number of `f_rest_*` properties
//! (0, 9, 24, 45 → degree 0–3). The normals are written as zeros and ignored on read.
//!
//! [`read_gaussian_ply`] follows the header: `ascii`, `binary_little_endian` and
//! `binary_big_endian`; properties in any order and of any scalar type; extra properties,
//! list properties and other elements skipped. A missing required property is an error naming it.

use super::gaussian_cloud::GaussianCloud;
use crate::splat::sh::ShDegree;
use crate::{Error, Result};
use std::io::Write;
use std::path::Path;

/// The byte layout of a PLY body.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyFormat {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

/// A PLY scalar type (`char`/`int8` … `double`/`float64`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ScalarType {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl ScalarType {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    /// Decodes one value from exactly `self.size()` bytes.
    fn decode(self, b: &[u8], little: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let a: [u8; $n] = b[..$n].try_into().expect("size checked by caller");
                if little {
                    <$t>::from_le_bytes(a) as f64
                } else {
                    <$t>::from_be_bytes(a) as f64
                }
            }};
        }
        match self {
            Self::I8 => b[0] as i8 as f64,
            Self::U8 => b[0] as f64,
            Self::I16 => get!(i16, 2),
            Self::U16 => get!(u16, 2),
            Self::I32 => get!(i32, 4),
            Self::U32 => get!(u32, 4),
            Self::F32 => get!(f32, 4),
            Self::F64 => get!(f64, 8),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PropertyKind {
    Scalar(ScalarType),
    List { count: ScalarType, item: ScalarType },
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    kind: PropertyKind,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

#[derive(Debug, Clone)]
struct Header {
    format: PlyFormat,
    elements: Vec<Element>,
    /// Byte offset of the body (just after the `end_header` line).
    body_start: usize,
}

/// Where a vertex property's value goes in the cloud.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Slot {
    Mean(usize),
    Dc(usize),
    Rest(usize),
    Opacity,
    LogScale(usize),
    Rotation(usize),
}

impl Slot {
    fn of(name: &str) -> Option<Self> {
        let indexed = |prefix: &str, n: usize| -> Option<usize> {
            name.strip_prefix(prefix)
                .and_then(|s| s.parse::<usize>().ok())
                .filter(|&i| i < n && name == format!("{prefix}{i}"))
        };
        Some(match name {
            "x" => Slot::Mean(0),
            "y" => Slot::Mean(1),
            "z" => Slot::Mean(2),
            "opacity" => Slot::Opacity,
            _ => {
                if let Some(i) = indexed("f_dc_", 3) {
                    Slot::Dc(i)
                } else if let Some(i) = indexed("f_rest_", usize::MAX) {
                    Slot::Rest(i)
                } else if let Some(i) = indexed("scale_", 3) {
                    Slot::LogScale(i)
                } else if let Some(i) = indexed("rot_", 4) {
                    Slot::Rotation(i)
                } else {
                    return None;
                }
            }
        })
    }
}

/// The required vertex properties besides `f_rest_*`, in canonical order.
const REQUIRED: [&str; 14] = [
    "x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2",
    "rot_0", "rot_1", "rot_2", "rot_3",
];

fn parse_header(path: &Path, bytes: &[u8]) -> Result<Header> {
    let bad = |field: &str, expected: String| Error::format(path, field, expected);
    if !bytes.starts_with(b"ply") {
        return Err(bad("magic", "a PLY file starting with `ply`".into()));
    }
    // The header is ASCII text up to and including the `end_header` line.
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut pos = 0usize;
    let mut line_no = 0usize;
    loop {
        let rest = &bytes[pos..];
        let Some(nl) = rest.iter().position(|&b| b == b'\n') else {
            return Err(bad(
                "header",
                "an `end_header` line; the file ends inside the header".into(),
            ));
        };
        line_no += 1;
        let raw = &rest[..nl];
        pos += nl + 1;
        let line = std::str::from_utf8(raw)
            .map_err(|_| bad(&format!("header line {line_no}"), "ASCII text".into()))?
            .trim();
        let mut words = line.split_whitespace();
        let keyword = words.next().unwrap_or("");
        let field = format!("header line {line_no}");
        match keyword {
            "ply" | "comment" | "obj_info" | "" => {}
            "format" => {
                format = Some(match (words.next(), words.next()) {
                    (Some("ascii"), Some("1.0")) => PlyFormat::Ascii,
                    (Some("binary_little_endian"), Some("1.0")) => PlyFormat::BinaryLittleEndian,
                    (Some("binary_big_endian"), Some("1.0")) => PlyFormat::BinaryBigEndian,
                    _ => {
                        return Err(bad(
                            &field,
                            format!(
                                "`format ascii|binary_little_endian|binary_big_endian 1.0`, got `{line}`"
                            ),
                        ));
                    }
                });
            }
            "element" => {
                let (Some(name), Some(count), None) = (words.next(), words.next(), words.next())
                else {
                    return Err(bad(&field, format!("`element NAME COUNT`, got `{line}`")));
                };
                let count = count.parse::<usize>().map_err(|_| {
                    bad(
                        &field,
                        format!("a whole-number element count, got `{count}`"),
                    )
                })?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            "property" => {
                let Some(element) = elements.last_mut() else {
                    return Err(bad(
                        &field,
                        "an `element` line before the first `property`".into(),
                    ));
                };
                let words: Vec<&str> = words.collect();
                let scalar = |t: &str| {
                    ScalarType::parse(t).ok_or_else(|| {
                        bad(
                            &field,
                            format!("a PLY scalar type (float, double, int, uchar, …), got `{t}`"),
                        )
                    })
                };
                let (kind, name) = match words.as_slice() {
                    ["list", count, item, name] => (
                        PropertyKind::List {
                            count: scalar(count)?,
                            item: scalar(item)?,
                        },
                        *name,
                    ),
                    [ty, name] if *ty != "list" => (PropertyKind::Scalar(scalar(ty)?), *name),
                    _ => {
                        return Err(bad(
                            &field,
                            format!(
                                "`property TYPE NAME` or `property list COUNT ITEM NAME`, got `{line}`"
                            ),
                        ));
                    }
                };
                element.properties.push(Property {
                    name: name.to_string(),
                    kind,
                });
            }
            "end_header" => break,
            other => {
                return Err(bad(&field, format!("a PLY header keyword, got `{other}`")));
            }
        }
    }
    let format = format.ok_or_else(|| bad("format", "a `format …` line in the header".into()))?;
    Ok(Header {
        format,
        elements,
        body_start: pos,
    })
}

/// Sequential reader of a PLY body in either encoding.
struct BodyReader<'a> {
    path: &'a Path,
    bytes: &'a [u8],
    pos: usize,
    format: PlyFormat,
}

impl BodyReader<'_> {
    fn truncated(&self, what: &str) -> Error {
        Error::format(
            self.path,
            what,
            format!("more data; the file ends at byte {}", self.bytes.len()),
        )
    }

    fn scalar(&mut self, ty: ScalarType, what: &dyn Fn() -> String) -> Result<f64> {
        match self.format {
            PlyFormat::Ascii => {
                let b = self.bytes;
                while self.pos < b.len() && b[self.pos].is_ascii_whitespace() {
                    self.pos += 1;
                }
                let start = self.pos;
                while self.pos < b.len() && !b[self.pos].is_ascii_whitespace() {
                    self.pos += 1;
                }
                if start == self.pos {
                    return Err(self.truncated(&what()));
                }
                let token = std::str::from_utf8(&b[start..self.pos]).unwrap_or("");
                token.parse::<f64>().map_err(|_| {
                    Error::format(self.path, what(), format!("a number, got `{token}`"))
                })
            }
            PlyFormat::BinaryLittleEndian | PlyFormat::BinaryBigEndian => {
                let n = ty.size();
                if self.pos + n > self.bytes.len() {
                    return Err(self.truncated(&what()));
                }
                let v = ty.decode(
                    &self.bytes[self.pos..self.pos + n],
                    self.format == PlyFormat::BinaryLittleEndian,
                );
                self.pos += n;
                Ok(v)
            }
        }
    }

    /// Reads (and discards) one property value of any kind.
    fn skip(&mut self, kind: PropertyKind, what: &dyn Fn() -> String) -> Result<()> {
        match kind {
            PropertyKind::Scalar(t) => self.scalar(t, what).map(|_| ()),
            PropertyKind::List { count, item } => {
                let n = self.scalar(count, what)?;
                if !(n >= 0.0 && n.fract() == 0.0) {
                    return Err(Error::format(
                        self.path,
                        what(),
                        format!("a list length, got {n}"),
                    ));
                }
                if self.format != PlyFormat::Ascii {
                    let bytes = n as usize * item.size();
                    if self.pos + bytes > self.bytes.len() {
                        return Err(self.truncated(&what()));
                    }
                    self.pos += bytes;
                    return Ok(());
                }
                for _ in 0..n as usize {
                    self.scalar(item, what)?;
                }
                Ok(())
            }
        }
    }
}

/// Reads a 3DGS `.ply`. Errors name the file and the property or header line at fault.
pub fn read_gaussian_ply(path: impl AsRef<Path>) -> Result<GaussianCloud> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_gaussian_ply(path, &bytes)
}

/// Parses the bytes of a 3DGS `.ply`; `path` is used in error messages only.
pub fn parse_gaussian_ply(path: &Path, bytes: &[u8]) -> Result<GaussianCloud> {
    let header = parse_header(path, bytes)?;
    let vertex_index = header
        .elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| {
            Error::format(
                path,
                "element vertex",
                "an `element vertex N` in the header",
            )
        })?;
    let vertex = &header.elements[vertex_index];

    // Map each vertex property to its slot; check the required set.
    let slots: Vec<Option<Slot>> = vertex
        .properties
        .iter()
        .map(|p| Slot::of(&p.name))
        .collect();
    for (p, slot) in vertex.properties.iter().zip(&slots) {
        if slot.is_some() && matches!(p.kind, PropertyKind::List { .. }) {
            return Err(Error::format(
                path,
                format!("property {}", p.name),
                "a scalar property (float), got a list",
            ));
        }
    }
    let has = |name: &str| vertex.properties.iter().any(|p| p.name == name);
    if has("packed_position") && !has("x") {
        return Err(Error::format(
            path,
            "property packed_position",
            "an uncompressed 3DGS PLY; this is a compressed (SuperSplat/PlayCanvas chunked) PLY, \
             decompress it first (e.g. SuperSplat's export to .ply)",
        ));
    }
    for name in REQUIRED {
        if !has(name) {
            return Err(Error::format(
                path,
                format!("property {name}"),
                "a `property float` of `element vertex` (standard 3DGS layout: x y z f_dc_0..2 \
                 f_rest_* opacity scale_0..2 rot_0..3)",
            ));
        }
    }
    for (i, p) in vertex.properties.iter().enumerate() {
        if vertex.properties[..i].iter().any(|q| q.name == p.name) && slots[i].is_some() {
            return Err(Error::format(
                path,
                format!("property {}", p.name),
                "to appear once, got it twice",
            ));
        }
    }
    let rest_count = slots
        .iter()
        .filter(|s| matches!(s, Some(Slot::Rest(_))))
        .count();
    let degree = ShDegree::from_rest_count(rest_count).ok_or_else(|| {
        Error::format(
            path,
            "f_rest_* properties",
            format!("0, 9, 24 or 45 of them (SH degree 0–3), got {rest_count}"),
        )
    })?;
    if let Some(j) = slots.iter().find_map(|s| match s {
        Some(Slot::Rest(j)) if *j >= rest_count => Some(*j),
        _ => None,
    }) {
        return Err(Error::format(
            path,
            format!("property f_rest_{j}"),
            format!(
                "f_rest_0 … f_rest_{} without gaps ({rest_count} values)",
                rest_count - 1
            ),
        ));
    }

    let mut reader = BodyReader {
        path,
        bytes,
        pos: header.body_start,
        format: header.format,
    };
    // Skip the elements stored before the vertices.
    for element in &header.elements[..vertex_index] {
        for item in 0..element.count {
            for p in &element.properties {
                let what = || format!("element {} item {item} property {}", element.name, p.name);
                reader.skip(p.kind, &what)?;
            }
        }
    }

    let n = vertex.count;
    // Refuse counts the remaining bytes cannot hold before allocating for them (a corrupt or
    // hostile header must not exhaust memory): every value takes at least its binary size, or
    // one character plus a separator in ASCII.
    let min_vertex_bytes: usize = vertex
        .properties
        .iter()
        .map(|p| match (header.format, p.kind) {
            (PlyFormat::Ascii, _) => 2,
            (_, PropertyKind::Scalar(t)) => t.size(),
            (_, PropertyKind::List { count, .. }) => count.size(),
        })
        .sum();
    let remaining = bytes.len().saturating_sub(reader.pos) + 1;
    if n.saturating_mul(min_vertex_bytes) > remaining {
        return Err(Error::format(
            path,
            "element vertex",
            format!(
                "{n} vertices of at least {min_vertex_bytes} bytes each, but only {} bytes follow the header",
                remaining - 1
            ),
        ));
    }
    let k = degree.num_coeffs();
    let mut means = vec![[0.0f32; 3]; n];
    let mut log_scales = vec![[0.0f32; 3]; n];
    let mut rotations = vec![[0.0f32; 4]; n];
    let mut logits = vec![0.0f32; n];
    let mut sh = vec![0.0f32; n * k * 3];
    let mut all = Columns {
        means: &mut means,
        log_scales: &mut log_scales,
        rotations: &mut rotations,
        logits: &mut logits,
        sh: &mut sh,
        k,
    };
    let fixed_record = vertex
        .properties
        .iter()
        .try_fold(0usize, |size, p| match p.kind {
            PropertyKind::Scalar(t) => Some(size + t.size()),
            PropertyKind::List { .. } => None,
        });
    match (header.format, fixed_record) {
        (PlyFormat::BinaryLittleEndian | PlyFormat::BinaryBigEndian, Some(record)) => {
            read_fixed_records(&reader, vertex, &slots, record, &mut all)?
        }
        _ => {
            for i in 0..n {
                for (p, slot) in vertex.properties.iter().zip(&slots) {
                    let what = || format!("vertex {i} property {}", p.name);
                    let (Some(slot), PropertyKind::Scalar(ty)) = (slot, p.kind) else {
                        reader.skip(p.kind, &what)?;
                        continue;
                    };
                    all.store(i, *slot, reader.scalar(ty, &what)? as f32);
                }
            }
        }
    }
    // A NaN or infinite value would render as garbage or poison a whole image: refuse it.
    let first_bad = |name: &str, per_vertex: usize, values: &[f32]| {
        values.iter().position(|v| !v.is_finite()).map(|j| {
            Error::format(
                path,
                format!("vertex {} property {name}", j / per_vertex),
                format!("a finite number, got {}", values[j]),
            )
        })
    };
    let checks = [
        first_bad("x/y/z", 3, means.as_flattened()),
        first_bad("scale_*", 3, log_scales.as_flattened()),
        first_bad("rot_*", 4, rotations.as_flattened()),
        first_bad("opacity", 1, &logits),
        first_bad("f_dc_*/f_rest_*", 3 * k, &sh),
    ];
    if let Some(e) = checks.into_iter().flatten().next() {
        return Err(e);
    }
    GaussianCloud::new(means, log_scales, rotations, logits, degree, sh)
}

/// Mutable views of the cloud's arrays for a run of vertices starting at index 0 of each slice.
struct Columns<'a> {
    means: &'a mut [[f32; 3]],
    log_scales: &'a mut [[f32; 3]],
    rotations: &'a mut [[f32; 4]],
    logits: &'a mut [f32],
    sh: &'a mut [f32],
    /// SH coefficients per channel, `(l+1)²`.
    k: usize,
}

impl Columns<'_> {
    #[inline]
    fn store(&mut self, i: usize, slot: Slot, v: f32) {
        let k = self.k;
        match slot {
            Slot::Mean(c) => self.means[i][c] = v,
            Slot::LogScale(c) => self.log_scales[i][c] = v,
            Slot::Rotation(c) => self.rotations[i][c] = v,
            Slot::Opacity => self.logits[i] = v,
            Slot::Dc(c) => self.sh[i * k * 3 + c] = v,
            Slot::Rest(j) => {
                // Channel-major on disk: f_rest_{c·(K−1) + kk−1}.
                let (c, kk) = (j / (k - 1), 1 + j % (k - 1));
                self.sh[(i * k + kk) * 3 + c] = v;
            }
        }
    }
}

/// Binary vertices whose properties are all scalars: fixed-size records, decoded in parallel.
fn read_fixed_records(
    reader: &BodyReader<'_>,
    vertex: &Element,
    slots: &[Option<Slot>],
    record: usize,
    out: &mut Columns<'_>,
) -> Result<()> {
    let n = vertex.count;
    let body = &reader.bytes[reader.pos..];
    // The caller's size check allows a byte of slack (ASCII separators); binary records must
    // fit exactly (a file one byte short was a panic the fuzz test found).
    if body.len() < n.saturating_mul(record) {
        return Err(Error::format(
            reader.path,
            "element vertex",
            format!(
                "{n} vertices of {record} bytes ({} bytes), but only {} bytes follow the header",
                n.saturating_mul(record),
                body.len()
            ),
        ));
    }
    let little = reader.format == PlyFormat::BinaryLittleEndian;
    let mut fields = Vec::new();
    let mut offset = 0;
    for (p, slot) in vertex.properties.iter().zip(slots) {
        let PropertyKind::Scalar(t) = p.kind else {
            unreachable!("fixed records only")
        };
        if let Some(slot) = slot {
            fields.push((offset, t, *slot));
        }
        offset += t.size();
    }
    use rayon::prelude::*;
    const CHUNK: usize = 4096;
    let k = out.k;
    out.means
        .par_chunks_mut(CHUNK)
        .zip(out.log_scales.par_chunks_mut(CHUNK))
        .zip(out.rotations.par_chunks_mut(CHUNK))
        .zip(out.logits.par_chunks_mut(CHUNK))
        .zip(out.sh.par_chunks_mut(CHUNK * k * 3))
        .enumerate()
        .for_each(
            |(chunk, ((((means, log_scales), rotations), logits), sh))| {
                let mut cols = Columns {
                    means,
                    log_scales,
                    rotations,
                    logits,
                    sh,
                    k,
                };
                let first = chunk * CHUNK;
                for local in 0..cols.logits.len() {
                    let rec = &body[(first + local) * record..(first + local + 1) * record];
                    for &(off, t, slot) in &fields {
                        cols.store(
                            local,
                            slot,
                            t.decode(&rec[off..off + t.size()], little) as f32,
                        );
                    }
                }
            },
        );
    Ok(())
}

/// The canonical vertex property names for SH `degree`, in file order.
pub fn canonical_properties(degree: ShDegree) -> Vec<String> {
    let mut names: Vec<String> = [
        "x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2",
    ]
    .map(String::from)
    .into();
    names.extend((0..degree.num_rest_values()).map(|j| format!("f_rest_{j}")));
    names.extend(
        [
            "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3",
        ]
        .map(String::from),
    );
    names
}

/// Writes `cloud` as a binary little-endian 3DGS `.ply` in the canonical layout, atomically.
pub fn write_gaussian_ply(path: impl AsRef<Path>, cloud: &GaussianCloud) -> Result<()> {
    crate::io::write_atomic_with(path.as_ref(), |w| write_gaussian_ply_to(w, cloud))
}

/// Writes the canonical binary little-endian `.ply` of `cloud` to `w`.
pub fn write_gaussian_ply_to(w: &mut impl Write, cloud: &GaussianCloud) -> std::io::Result<()> {
    let degree = cloud.sh_degree();
    let mut header = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\n",
        cloud.len()
    );
    for name in canonical_properties(degree) {
        header.push_str(&format!("property float {name}\n"));
    }
    header.push_str("end_header\n");
    w.write_all(header.as_bytes())?;

    let k = degree.num_coeffs();
    let mut record: Vec<f32> = Vec::with_capacity(canonical_properties(degree).len());
    let mut buf: Vec<u8> = Vec::new();
    for i in 0..cloud.len() {
        record.clear();
        record.extend_from_slice(&cloud.means()[i]);
        record.extend_from_slice(&[0.0; 3]);
        let coeffs = cloud.sh_of(i);
        record.extend_from_slice(&coeffs[0]);
        for c in 0..3 {
            record.extend(coeffs[1..k].iter().map(|rgb| rgb[c]));
        }
        record.push(cloud.opacity_logits()[i]);
        record.extend_from_slice(&cloud.log_scales()[i]);
        record.extend_from_slice(&cloud.rotations()[i]);
        buf.clear();
        buf.extend(record.iter().flat_map(|v| v.to_le_bytes()));
        w.write_all(&buf)?;
    }
    Ok(())
}
