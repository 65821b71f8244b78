//! Ablations (PICA Table 2): one base config, named variants as `--set` overrides, each trained
//! and evaluated on the same capture; one Markdown/JSON table in the paper's shape.
//!
//! Spec file (`configs/ablation.toml`):
//! ```toml
//! base = "demo.toml"                      # relative to the spec file
//! set = ["eval.held_out_of = 40"]          # optional: overrides for every variant
//! [[variant]]
//! name = "Single-layer representation"
//! set = ['data.clothing = "none"']
//! ```
//! Each variant runs in `OUT/<slug>/`; a variant whose `eval/eval.json` exists is not rerun, and
//! an interrupted one resumes from its newest checkpoint.

use super::config::TrainConfig;
use super::run::{EvalOptions, RunEvaluation, evaluate_run, load_run};
use super::trainer::Trainer;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One row of the ablation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    pub name: String,
    #[serde(default)]
    pub set: Vec<String>,
}

/// The spec file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AblationSpec {
    /// The base training config, relative to the spec file.
    pub base: PathBuf,
    /// Overrides shared by every variant (applied before the variant's own).
    #[serde(default)]
    pub set: Vec<String>,
    pub variant: Vec<Variant>,
}

impl AblationSpec {
    /// Reads a spec; errors name the file and key.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let spec: AblationSpec = toml::from_str(&text).map_err(|e| {
            Error::format(
                path,
                "ablation spec",
                format!("base = \"…\" and [[variant]] tables with name and set ({e})"),
            )
        })?;
        if spec.variant.is_empty() {
            return Err(Error::format(path, "variant", "at least one [[variant]]"));
        }
        Ok(spec)
    }

    /// The base config path resolved against the spec's folder.
    pub fn base_path(&self, spec_path: &Path) -> PathBuf {
        spec_path
            .parent()
            .unwrap_or(Path::new("."))
            .join(&self.base)
    }
}

/// A file-name-safe version of a variant name.
pub fn slug(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    s.split('-')
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join("-")
}

/// One finished row.
#[derive(Debug, Clone, Serialize)]
pub struct AblationRow {
    pub name: String,
    pub run: PathBuf,
    pub evaluation: RunEvaluation,
}

/// Trains and evaluates every variant (extra `overrides` apply to all of them, after the
/// variant's own); returns the rows and writes `OUT/ablation.{md,json}`.
pub fn run_ablation(
    spec_path: &Path,
    capture: &Path,
    out: &Path,
    overrides: &[String],
) -> Result<Vec<AblationRow>> {
    let spec = AblationSpec::load(spec_path)?;
    let base = spec.base_path(spec_path);
    // Validate every variant's config before spending time on the first one.
    let mut configs = Vec::new();
    for v in &spec.variant {
        let mut sets = spec.set.clone();
        sets.extend_from_slice(&v.set);
        sets.extend_from_slice(overrides);
        let cfg: TrainConfig = crate::config::load_config(&base, &sets)
            .map_err(|e| Error::invalid(format!("ablation variant {:?}", v.name), e.to_string()))?;
        configs.push(cfg);
    }
    let mut rows = Vec::new();
    for (v, cfg) in spec.variant.iter().zip(configs) {
        let run = out.join(slug(&v.name));
        let eval_json = run.join("eval").join("eval.json");
        if !eval_json.exists() {
            eprintln!("ablation: {} → {}", v.name, run.display());
            let resume = super::checkpoint::latest(&run)?.is_some();
            let mut trainer = Trainer::new(cfg, capture, &run, resume)?;
            trainer.run(true)?;
        }
        // A finished variant's scores are read back; a missing or unreadable eval.json is redone.
        let previous = std::fs::read(&eval_json)
            .ok()
            .and_then(|b| serde_json::from_slice::<RunEvaluation>(&b).ok());
        let evaluation = match previous {
            Some(e) => e,
            None => {
                let loaded = load_run(&run, Some(capture))?;
                evaluate_run(&run, &loaded, &EvalOptions::default())?
            }
        };
        rows.push(AblationRow {
            name: v.name.clone(),
            run,
            evaluation,
        });
        write_tables(out, &rows)?;
    }
    Ok(rows)
}

/// `ablation.md`: PICA Table 2's columns (novel-view PSNR, SSIM, LPIPS) plus novel-pose PSNR,
/// label IoU and clothing-inside-body; `ablation.json`: the rows.
pub fn write_tables(out: &Path, rows: &[AblationRow]) -> Result<()> {
    let mut md = String::from(
        "| Variant | PSNR/dB ↑ | SSIM ↑ | LPIPS ↓ | novel-pose PSNR ↑ | label IoU ↑ | cloth inside body ↓ |\n|---|---|---|---|---|---|---|\n",
    );
    let f = |v: Option<f64>, d: usize| v.map(|v| format!("{v:.d$}")).unwrap_or_else(|| "–".into());
    for r in rows {
        let e = &r.evaluation;
        md.push_str(&format!(
            "| {} | {:.2} | {:.4} | {} | {} | {} | {} |\n",
            r.name,
            e.novel_view.mean.psnr,
            e.novel_view.mean.ssim,
            f(e.novel_view.mean.lpips, 4),
            f(e.novel_pose.as_ref().map(|p| p.mean.psnr), 2),
            f(e.novel_view.mean.label_iou, 3),
            e.cloth_inside_body
                .map(|c| format!("{:.2}%", 100.0 * c))
                .unwrap_or_else(|| "–".into()),
        ));
    }
    crate::io::write_atomic(&out.join("ablation.md"), md.as_bytes())?;
    let json = serde_json::to_vec_pretty(rows)
        .map_err(|e| Error::invalid("ablation.json", e.to_string()))?;
    crate::io::write_atomic(&out.join("ablation.json"), &json)
}
