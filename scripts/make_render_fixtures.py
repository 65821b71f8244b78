#!/usr/bin/env python3
"""Reference 3DGS PLY files and SH colours for tests/suite/render.rs, written by an independent writer.

Pinned environment (run once; the outputs are committed under tests/fixtures/render/):
    python3 -m venv /work/venv-render
    /work/venv-render/bin/pip install numpy==2.2.6 plyfile==1.1.2
    /work/venv-render/bin/python scripts/make_render_fixtures.py

What it writes:
  * plyfile_deg3.ply — binary little endian, the graphdeco-inria `GaussianModel.save_ply` layout
    (x y z nx ny nz f_dc_* f_rest_* opacity scale_* rot_*), with f_rest built as
    `features_rest.transpose(1, 2).reshape(N, -1)` exactly as save_ply does.
  * plyfile_deg1_ascii.ply — ASCII, SH degree 1, properties shuffled, plus an extra uchar and a
    double property, and a face element after the vertices.
  * expected.json — the raw values per file (means, log-scales, rotations, opacity logits,
    SH as [N, K, 3]) and, for an eye point, the colour max(0, 0.5 + sum_k c_k Y_k(d)) computed in
    float64 with the Cartesian SH of graphdeco-inria utils/sh_utils.py (d = mean - eye, normalised).
"""
import json
import os

import numpy as np
from plyfile import PlyData, PlyElement

C0 = 0.28209479177387814
C1 = 0.4886025119029199
C2 = [1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396]
C3 = [-0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154,
      -0.4570457994644658, 1.445305721320277, -0.5900435899266435]

OUT = os.path.join(os.path.dirname(__file__), "..", "tests", "fixtures", "render")
EYE = np.array([0.3, -0.2, -4.0])


def eval_sh(deg, sh, dirs):
    """sh: [N, K, 3], dirs: [N, 3] unit. Returns [N, 3] (before the +0.5 offset)."""
    res = C0 * sh[:, 0]
    if deg > 0:
        x, y, z = dirs[:, 0:1], dirs[:, 1:2], dirs[:, 2:3]
        res = res - C1 * y * sh[:, 1] + C1 * z * sh[:, 2] - C1 * x * sh[:, 3]
        if deg > 1:
            xx, yy, zz = x * x, y * y, z * z
            xy, yz, xz = x * y, y * z, x * z
            res = (res + C2[0] * xy * sh[:, 4] + C2[1] * yz * sh[:, 5]
                   + C2[2] * (2 * zz - xx - yy) * sh[:, 6] + C2[3] * xz * sh[:, 7]
                   + C2[4] * (xx - yy) * sh[:, 8])
            if deg > 2:
                res = (res + C3[0] * y * (3 * xx - yy) * sh[:, 9] + C3[1] * xy * z * sh[:, 10]
                       + C3[2] * y * (4 * zz - xx - yy) * sh[:, 11]
                       + C3[3] * z * (2 * zz - 3 * xx - 3 * yy) * sh[:, 12]
                       + C3[4] * x * (4 * zz - xx - yy) * sh[:, 13]
                       + C3[5] * z * (xx - yy) * sh[:, 14] + C3[6] * x * (xx - 3 * yy) * sh[:, 15])
    return res


def cloud(rng, n, deg):
    k = (deg + 1) ** 2
    f32 = lambda a: np.asarray(a, dtype=np.float32)
    return dict(
        means=f32(rng.uniform(-1, 1, (n, 3))),
        log_scales=f32(rng.uniform(-5, -1, (n, 3))),
        rotations=f32(rng.uniform(-1, 1, (n, 4))),
        opacity_logits=f32(rng.uniform(-3, 3, (n,))),
        sh=f32(np.concatenate([rng.uniform(-1, 1, (n, 1, 3)), 0.3 * rng.uniform(-1, 1, (n, k - 1, 3))], axis=1)),
        degree=deg,
    )


def attributes(c):
    """(name, column) pairs in the save_ply order."""
    n = c["means"].shape[0]
    f_dc = c["sh"][:, :1].transpose(0, 2, 1).reshape(n, -1)
    f_rest = c["sh"][:, 1:].transpose(0, 2, 1).reshape(n, -1)  # channel-major, as save_ply
    cols = [("x", c["means"][:, 0]), ("y", c["means"][:, 1]), ("z", c["means"][:, 2])]
    cols += [(a, np.zeros(n, np.float32)) for a in ("nx", "ny", "nz")]
    cols += [(f"f_dc_{i}", f_dc[:, i]) for i in range(f_dc.shape[1])]
    cols += [(f"f_rest_{i}", f_rest[:, i]) for i in range(f_rest.shape[1])]
    cols += [("opacity", c["opacity_logits"])]
    cols += [(f"scale_{i}", c["log_scales"][:, i]) for i in range(3)]
    cols += [(f"rot_{i}", c["rotations"][:, i]) for i in range(4)]
    return cols


def write(path, cols, text, extra_elements=()):
    n = len(cols[0][1])
    dtype = [(name, "f8" if name == "junk" else ("u1" if name == "red" else "f4")) for name, _ in cols]
    arr = np.empty(n, dtype=dtype)
    for name, col in cols:
        arr[name] = col
    elements = [PlyElement.describe(arr, "vertex")] + list(extra_elements)
    PlyData(elements, text=text, byte_order="<").write(path)


def expected(c):
    dirs = c["means"].astype(np.float64) - EYE
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    rgb = np.maximum(eval_sh(c["degree"], c["sh"].astype(np.float64), dirs) + 0.5, 0.0)
    return dict(
        degree=c["degree"],
        means=c["means"].tolist(),
        log_scales=c["log_scales"].tolist(),
        rotations=c["rotations"].tolist(),
        opacity_logits=c["opacity_logits"].tolist(),
        sh=c["sh"].tolist(),
        eye=EYE.tolist(),
        rgb=rgb.tolist(),
    )


def main():
    os.makedirs(OUT, exist_ok=True)
    rng = np.random.default_rng(2025)
    deg3 = cloud(rng, 5, 3)
    write(os.path.join(OUT, "plyfile_deg3.ply"), attributes(deg3), text=False)

    deg1 = cloud(rng, 4, 1)
    cols = attributes(deg1)
    cols = [cols[i] for i in rng.permutation(len(cols))]
    n = len(cols[0][1])
    cols.insert(3, ("red", np.full(n, 200)))
    cols.append(("junk", np.full(n, -7.5)))
    faces = np.array([([0, 1, 2],)], dtype=[("vertex_indices", "i4", (3,))])
    write(os.path.join(OUT, "plyfile_deg1_ascii.ply"), cols, text=True,
          extra_elements=[PlyElement.describe(faces, "face")])

    with open(os.path.join(OUT, "expected.json"), "w") as f:
        json.dump({"plyfile_deg3.ply": expected(deg3), "plyfile_deg1_ascii.ply": expected(deg1)}, f, indent=1)


if __name__ == "__main__":
    main()
