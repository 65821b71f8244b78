//! The HTML report of a run (`RUN/report/index.html`): the evaluation tables, loss and PSNR
//! curves (PNG plots), the last snapshot and the evaluation images. Self-contained folder;
//! images are referenced relatively.

use super::log::{read_records, series};
use super::plot::{Series, line_plot};
use super::run::RunEvaluation;
use crate::{Error, Result};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn save_png(img: &image::RgbImage, path: &Path) -> Result<()> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| Error::invalid("PNG encoding", e.to_string()))?;
    crate::io::write_atomic(path, &bytes)
}

fn copy(from: &Path, to: &Path) -> Result<()> {
    let bytes = std::fs::read(from).map_err(|e| Error::io(from, e))?;
    crate::io::write_atomic(to, &bytes)
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Markdown table rows (`| a | b |`) to an HTML table; other lines to paragraphs.
fn markdown_to_html(md: &str) -> String {
    let mut out = String::new();
    let mut in_table = false;
    for line in md.lines() {
        let l = line.trim();
        if l.starts_with('|') {
            if l.contains("---") {
                continue;
            }
            if !in_table {
                out.push_str("<table>\n");
                in_table = true;
            }
            out.push_str("<tr>");
            for cell in l.trim_matches('|').split('|') {
                let _ = write!(out, "<td>{}</td>", esc(cell.trim()));
            }
            out.push_str("</tr>\n");
        } else {
            if in_table {
                out.push_str("</table>\n");
                in_table = false;
            }
            if let Some(h) = l.strip_prefix("# ") {
                let _ = writeln!(out, "<h2>{}</h2>", esc(h));
            } else if !l.is_empty() {
                let _ = writeln!(out, "<p>{}</p>", esc(l));
            }
        }
    }
    if in_table {
        out.push_str("</table>\n");
    }
    out
}

fn pngs(dir: &Path, limit: usize) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|r| {
            r.filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "png"))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v.truncate(limit);
    v
}

/// Writes `RUN/report/index.html` (+ plots and copied images); returns its path.
pub fn write_report(
    run: &Path,
    evaluation: Option<&RunEvaluation>,
    extra_html: &str,
) -> Result<PathBuf> {
    let dir = run.join("report");
    crate::io::create_dir(&dir)?;
    let mut html = String::from(
        "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>pica run report</title>\n\
         <style>body{font-family:sans-serif;max-width:1100px;margin:2em auto}table{border-collapse:collapse}\
         td{border:1px solid #ccc;padding:4px 8px}img{image-rendering:pixelated;max-width:100%}</style>\n\
         </head><body>\n<h1>pica: double-layer avatar</h1>\n",
    );
    html.push_str(extra_html);
    if let Some(e) = evaluation {
        html.push_str(&markdown_to_html(&super::run::markdown(e)));
    }
    let metrics = run.join("metrics.jsonl");
    if metrics.exists() {
        let recs = read_records(&metrics)?;
        let loss = series(&recs, "loss");
        let mse = series(&recs, "mse");
        let psnr = series(&recs, "psnr");
        save_png(
            &line_plot(
                &[
                    Series {
                        points: &loss,
                        color: [200, 30, 30],
                    },
                    Series {
                        points: &mse,
                        color: [30, 30, 200],
                    },
                ],
                640,
                240,
                true,
            ),
            &dir.join("loss.png"),
        )?;
        save_png(
            &line_plot(
                &[Series {
                    points: &psnr,
                    color: [20, 140, 20],
                }],
                640,
                240,
                false,
            ),
            &dir.join("psnr.png"),
        )?;
        let last = recs.last();
        let _ = writeln!(
            html,
            "<h2>Training curves</h2><p>Total loss (red) and MSE (blue), log scale; {} logged iterations.</p>\
             <img src=\"loss.png\"><p>Training-view PSNR (dB), range {:.2}–{:.2}.</p><img src=\"psnr.png\">",
            recs.len(),
            psnr.iter().map(|p| p.1).fold(f64::MAX, f64::min),
            psnr.iter().map(|p| p.1).fold(f64::MIN, f64::max),
        );
        if let Some(l) = last {
            let _ = writeln!(
                html,
                "<p>Last record: <code>{}</code></p>",
                esc(&serde_json::to_string(l).unwrap_or_default())
            );
        }
    }
    let evals = run.join("eval.jsonl");
    if evals.exists() {
        let recs = read_records(&evals)?;
        let p = series(&recs, "psnr");
        save_png(
            &line_plot(
                &[Series {
                    points: &p,
                    color: [120, 20, 160],
                }],
                640,
                240,
                false,
            ),
            &dir.join("heldout_psnr.png"),
        )?;
        html.push_str("<h2>Held-out PSNR during training</h2><img src=\"heldout_psnr.png\">\n");
    }
    if let Some(last) = pngs(&run.join("snapshots"), usize::MAX).last() {
        copy(last, &dir.join("snapshot.png"))?;
        html.push_str(
            "<h2>Last snapshot</h2><p>ground truth | render</p><img src=\"snapshot.png\">\n",
        );
    }
    for (title, sub) in [
        ("Novel views", "novel_view"),
        ("Novel poses", "novel_pose"),
        (
            "Novel poses, clothing by the implicit solver",
            "novel_pose_solver",
        ),
        ("Novel poses, clothing by the cloth GNN", "novel_pose_gnn"),
    ] {
        let imgs = pngs(&run.join("eval").join(sub), 8);
        if imgs.is_empty() {
            continue;
        }
        let _ = writeln!(
            html,
            "<h2>{title}</h2><p>ground truth | render | error ×4</p>"
        );
        let gif = run.join("eval").join(sub).join("motion.gif");
        if gif.exists() {
            let name = format!("{sub}_motion.gif");
            copy(&gif, &dir.join(&name))?;
            let _ = writeln!(
                html,
                "<p>The whole held-out motion from the first held-out camera:</p><img src=\"{name}\"><br>"
            );
        }
        for (i, p) in imgs.iter().enumerate() {
            let name = format!("{sub}_{i}.png");
            copy(p, &dir.join(&name))?;
            let _ = writeln!(html, "<img src=\"{name}\"><br>");
        }
    }
    html.push_str("</body></html>\n");
    let path = dir.join("index.html");
    crate::io::write_atomic(&path, html.as_bytes())?;
    Ok(path)
}
