//! MakeHuman morph targets (`*.target.gz`: gzip text, one `index dx dy dz` per line, `#` comments,
//! offsets in the base mesh's units and axes) and the macro shape directions built from them.

use crate::{Error, Result};
use std::io::Read;
use std::path::Path;

/// A sparse morph target: `(base-mesh vertex, offset)` in the file's units.
pub type Target = Vec<(u32, [f64; 3])>;

/// Reads a `.target.gz` (or plain-text `.target`) file; `vertex_count` bounds the indices.
pub fn read_target(path: &Path, vertex_count: usize) -> Result<Target> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let text = if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut s = String::new();
        flate2::read::GzDecoder::new(&bytes[..])
            .read_to_string(&mut s)
            .map_err(|e| {
                Error::format(path, "gzip stream", format!("gzip-compressed text: {e}"))
            })?;
        s
    } else {
        String::from_utf8(bytes)
            .map_err(|_| Error::format(path, "content", "UTF-8 text or gzip-compressed text"))?
    };
    let mut out = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let bad = || {
            Error::format(
                path,
                format!("line {}", ln + 1),
                format!("`index dx dy dz` with index < {vertex_count}, found `{line}`"),
            )
        };
        let mut it = line.split_whitespace();
        let i: u32 = it.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
        if i as usize >= vertex_count {
            return Err(bad());
        }
        let mut d = [0.0; 3];
        for x in d.iter_mut() {
            *x = it
                .next()
                .and_then(|s| s.parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .ok_or_else(bad)?;
        }
        out.push((i, d));
    }
    Ok(out)
}

/// One linear shape direction: `½ (mean(plus) − mean(minus))`, paths relative to `targets/`.
/// With β = ±1 the body reaches (approximately, the macros are not exactly symmetric) the mean
/// of the `plus` / `minus` targets.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeDirection {
    pub name: &'static str,
    pub plus: &'static [&'static str],
    pub minus: &'static [&'static str],
}

/// The shipped shape space: four MakeHuman macro axes around the base mesh (a young adult of
/// average muscle and weight, half male half female), each averaged over the genders (or, for
/// gender, over the three ethnic targets).
pub const MACRO_SHAPES: &[ShapeDirection] = &[
    ShapeDirection {
        name: "gender (+ male, − female)",
        plus: &[
            "macrodetails/african-male-young.target.gz",
            "macrodetails/asian-male-young.target.gz",
            "macrodetails/caucasian-male-young.target.gz",
        ],
        minus: &[
            "macrodetails/african-female-young.target.gz",
            "macrodetails/asian-female-young.target.gz",
            "macrodetails/caucasian-female-young.target.gz",
        ],
    },
    ShapeDirection {
        name: "weight (+ max, − min)",
        plus: &[
            "macrodetails/universal-female-young-averagemuscle-maxweight.target.gz",
            "macrodetails/universal-male-young-averagemuscle-maxweight.target.gz",
        ],
        minus: &[
            "macrodetails/universal-female-young-averagemuscle-minweight.target.gz",
            "macrodetails/universal-male-young-averagemuscle-minweight.target.gz",
        ],
    },
    ShapeDirection {
        name: "muscle (+ max, − min)",
        plus: &[
            "macrodetails/universal-female-young-maxmuscle-averageweight.target.gz",
            "macrodetails/universal-male-young-maxmuscle-averageweight.target.gz",
        ],
        minus: &[
            "macrodetails/universal-female-young-minmuscle-averageweight.target.gz",
            "macrodetails/universal-male-young-minmuscle-averageweight.target.gz",
        ],
    },
    ShapeDirection {
        name: "height (+ max, − min)",
        plus: &[
            "macrodetails/height/female-young-averagemuscle-averageweight-maxheight.target.gz",
            "macrodetails/height/male-young-averagemuscle-averageweight-maxheight.target.gz",
        ],
        minus: &[
            "macrodetails/height/female-young-averagemuscle-averageweight-minheight.target.gz",
            "macrodetails/height/male-young-averagemuscle-averageweight-minheight.target.gz",
        ],
    },
];

/// Dense offsets `(vertex_count × 3)` of one direction, in the files' units, for the whole
/// base mesh.
pub fn direction_offsets(
    targets_dir: &Path,
    dir: &ShapeDirection,
    vertex_count: usize,
) -> Result<Vec<[f64; 3]>> {
    let mut out = vec![[0.0; 3]; vertex_count];
    for (files, sign) in [(dir.plus, 0.5), (dir.minus, -0.5)] {
        let w = sign / files.len() as f64;
        for f in files {
            let path = targets_dir.join(f);
            for (i, d) in read_target(&path, vertex_count)? {
                for k in 0..3 {
                    out[i as usize][k] += w * d[k];
                }
            }
        }
    }
    Ok(out)
}
