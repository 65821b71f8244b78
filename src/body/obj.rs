//! A minimal Wavefront OBJ writer for posed bodies (`v` and `f` lines only). Written through
//! [`crate::io::write_atomic_with`], so a failed write never leaves a partial file.

use crate::Result;
use crate::geometry::Mesh;
use std::io::Write;
use std::path::Path;

/// Writes `mesh` as OBJ (1-based indices, positions with 6 decimals, metres).
pub fn write_obj(path: &Path, mesh: &Mesh) -> Result<()> {
    crate::io::write_atomic_with(path, |w| {
        writeln!(
            w,
            "# pica body: {} vertices, {} faces",
            mesh.vertex_count(),
            mesh.face_count()
        )?;
        for p in &mesh.positions {
            writeln!(w, "v {:.6} {:.6} {:.6}", p.x, p.y, p.z)?;
        }
        for f in &mesh.faces {
            writeln!(w, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1)?;
        }
        Ok(())
    })
}
