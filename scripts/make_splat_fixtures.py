#!/usr/bin/env python3
"""Reference fixtures for pica's Gaussian rasterizer (tests/suite/splat.rs), from gsplat 1.5.3.

Pinned environment (CPU only; gsplat's CUDA backend is not needed):
    python3 -m venv venv && venv/bin/pip install torch==2.15.0 gsplat==1.5.3 numpy==2.4.6 packaging
    venv/bin/python scripts/make_splat_fixtures.py tests/fixtures/splat

Projection and tile intersection are gsplat's own pure-PyTorch reference functions
(`gsplat.cuda._torch_impl._quat_scale_to_covar_preci`, `_fully_fused_projection`,
`_isect_tiles`, `_isect_offset_encode`). gsplat's `_rasterize_to_pixels` needs CUDA, so
compositing is the small per-tile torch compositor below with the semantics of gsplat 1.5.3's
`RasterizeToPixels3DGSFwd.cu` (alpha = min(0.999, o*exp(-sigma)), skip sigma < 0 or
alpha < 1/255, stop when T <= 1e-4 excluding that Gaussian, background * T). Everything runs
in float64; gradients come from torch autograd of L = sum(render * v_render) + sum(alpha * v_alpha).

Each scene is written as <name>.npz (inputs float64, outputs and cotangents float32). Four
scenes give the shapes as quaternions + scales; `covariance_rgb` gives them as covariance upper
triangles [N,6] and `rotation_aa_c2` as rotation matrices [N,3,3] + scales, each with the
gradient of its own leaves. The random draws are the same for every shape, so adding a scene
leaves the earlier ones unchanged (torch 2.15.0 reproduces the committed four within 2e-13).
"""
import sys
from pathlib import Path

import numpy as np
import torch
from gsplat.cuda._torch_impl import (
    _fully_fused_projection,
    _isect_offset_encode,
    _isect_tiles,
    _quat_scale_to_covar_preci,
)

TILE = 16
MAX_ALPHA = 0.999
ALPHA_THRESHOLD = 1.0 / 255.0
T_THRESHOLD = 1e-4


def look_at(eye, target, up):
    """World-to-camera R, t (OpenCV: x right, y down, z forward), as pica's Camera::look_at."""
    f = target - eye
    f = f / np.linalg.norm(f)
    r = np.cross(f, up)
    r = r / np.linalg.norm(r)
    d = np.cross(f, r)
    R = np.stack([r, d, f], axis=0)
    t = -R @ eye
    return R, t


STATS = {"stopped_pixels": 0, "clamped": 0}


def composite(means2d, conics, opacities, colors, background, tile_offsets, flatten_ids, W, H):
    """Per-tile front-to-back compositing with gsplat 1.5.3 classic semantics (differentiable)."""
    tiles_x = (W + TILE - 1) // TILE
    tiles_y = (H + TILE - 1) // TILE
    C = colors.shape[-1]
    out = torch.zeros(H, W, C, dtype=colors.dtype)
    out_alpha = torch.zeros(H, W, dtype=colors.dtype)
    offsets = tile_offsets.flatten().tolist() + [flatten_ids.numel()]
    rows = []
    for ty in range(tiles_y):
        row = []
        for tx in range(tiles_x):
            t = ty * tiles_x + tx
            ids = flatten_ids[offsets[t]:offsets[t + 1]].long()
            x0, y0 = tx * TILE, ty * TILE
            x1, y1 = min(x0 + TILE, W), min(y0 + TILE, H)
            ys, xs = torch.meshgrid(
                torch.arange(y0, y1, dtype=colors.dtype) + 0.5,
                torch.arange(x0, x1, dtype=colors.dtype) + 0.5,
                indexing="ij",
            )
            px = xs.reshape(-1, 1)
            py = ys.reshape(-1, 1)
            if ids.numel() == 0:
                T_final = torch.ones(px.shape[0], dtype=colors.dtype)
                rgb = torch.zeros(px.shape[0], C, dtype=colors.dtype)
            else:
                m = means2d[ids]
                cn = conics[ids]
                dx = m[None, :, 0] - px
                dy = m[None, :, 1] - py
                sigma = 0.5 * (cn[None, :, 0] * dx * dx + cn[None, :, 2] * dy * dy) + cn[None, :, 1] * dx * dy
                raw = opacities[ids][None, :] * torch.exp(-sigma)
                alpha = torch.clamp(raw, max=MAX_ALPHA)
                keep = (sigma >= 0) & (alpha >= ALPHA_THRESHOLD)
                alpha = torch.where(keep, alpha, torch.zeros_like(alpha))
                T_after = torch.cumprod(1.0 - alpha, dim=1)
                STATS["stopped_pixels"] += int((T_after <= T_THRESHOLD).any(dim=1).sum())
                STATS["clamped"] += int(((raw > MAX_ALPHA) & keep).sum())
                alpha = torch.where(T_after > T_THRESHOLD, alpha, torch.zeros_like(alpha))
                T_after = torch.cumprod(1.0 - alpha, dim=1)
                T_before = torch.cat([torch.ones_like(T_after[:, :1]), T_after[:, :-1]], dim=1)
                w = alpha * T_before
                rgb = w @ colors[ids]
                T_final = T_after[:, -1]
            rgb = rgb + T_final[:, None] * background[None, :]
            row.append((rgb.reshape(y1 - y0, x1 - x0, C), (1.0 - T_final).reshape(y1 - y0, x1 - x0)))
        rows.append(row)
    img = torch.cat([torch.cat([r[0] for r in row], dim=1) for row in rows], dim=0)
    alp = torch.cat([torch.cat([r[1] for r in row], dim=1) for row in rows], dim=0)
    return img, alp


def rotation_matrices(quats):
    """Rotation matrices [N,3,3] of quaternions (w, x, y, z), normalised first."""
    q = quats / np.linalg.norm(quats, axis=1, keepdims=True)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], 1)


UPPER = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]


def make_scene(name, seed, n, W, H, channels, mode, depth, out_dir, spread=1.0, opaque=False,
               shape="quat"):
    """One scene. `shape` picks the Gaussians' shape input, as the leaf gradients are taken for:
    "quat" (quats [N,4] + scales [N,3]), "covariance" (the upper triangle [N,6] of each world
    covariance, xx xy xz yy yz zz; an off-diagonal entry stands for both of its symmetric
    elements) or "rotation" (rotation matrices [N,3,3] + scales, covariance R diag(s)^2 R^T)."""
    STATS["stopped_pixels"] = STATS["clamped"] = 0
    rng = np.random.default_rng(seed)
    eye = np.array([0.3, -0.2, -3.0])
    R, t = look_at(eye, np.array([0.0, 0.0, 0.0]), np.array([0.0, -1.0, 0.0]))
    fov_y = 0.8
    f = 0.5 * H / np.tan(0.5 * fov_y)
    fx, fy, cx, cy = f * 1.05, f, 0.5 * W + 1.3, 0.5 * H - 0.7
    means = rng.uniform(-1.0, 1.0, (n, 3)) * np.array([1.3, 1.0, 0.8]) * spread
    quats = rng.normal(size=(n, 4)) * rng.uniform(0.5, 2.0, (n, 1))  # not unit: tests normalisation
    scales = np.exp(rng.uniform(np.log(0.03), np.log(0.3), (n, 3)))
    if opaque:
        opac = rng.uniform(0.6, 0.99, n)
        opac[:12] = 1.0  # alpha hits the MAX_ALPHA clamp near these centres
    else:
        opac = rng.uniform(0.05, 0.95, n)
    feats = rng.uniform(0.0, 1.0, (n, channels))
    bg = rng.uniform(0.0, 1.0, channels)
    near, far = 0.01, 100.0

    td = lambda a: torch.tensor(a, dtype=torch.float64, requires_grad=True)
    tm, tq, ts, to, tf, tb = map(td, (means, quats, scales, opac, feats, bg))
    rotations = rotation_matrices(quats)
    sigma = (rotations * scales[:, None, :] ** 2) @ rotations.transpose(0, 2, 1)
    upper = sigma[:, [i for i, _ in UPPER], [j for _, j in UPPER]]
    tr, tc = td(rotations), td(upper)
    viewmat = torch.eye(4, dtype=torch.float64)
    viewmat[:3, :3] = torch.tensor(R)
    viewmat[:3, 3] = torch.tensor(t)
    K = torch.tensor([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], dtype=torch.float64)

    if shape == "quat":
        covars, _ = _quat_scale_to_covar_preci(tq, ts, compute_covar=True, compute_preci=False)
    elif shape == "rotation":
        covars = (tr * (ts * ts)[:, None, :]) @ tr.transpose(1, 2)
    elif shape == "covariance":
        rows = [[tc[:, UPPER.index((min(i, j), max(i, j)))] for j in range(3)] for i in range(3)]
        covars = torch.stack([torch.stack(r, dim=-1) for r in rows], dim=-2)
    else:
        raise ValueError(shape)
    radii, means2d, depths, conics, comps = _fully_fused_projection(
        tm, covars, viewmat[None], K[None], W, H, eps2d=0.3, near_plane=near, far_plane=far,
        calc_compensations=(mode == "antialiased"),
    )
    radii, means2d, depths, conics = radii[0], means2d[0], depths[0], conics[0]
    op = to * comps[0] if mode == "antialiased" else to
    tiles_x, tiles_y = (W + TILE - 1) // TILE, (H + TILE - 1) // TILE
    _, isect_ids, flatten_ids = _isect_tiles(means2d[None], radii[None], depths[None], TILE, tiles_x, tiles_y)
    offsets = _isect_offset_encode(isect_ids, 1, tiles_x, tiles_y)
    colors = torch.cat([tf, depths[:, None]], dim=-1) if depth else tf
    background = torch.cat([tb, torch.zeros(1, dtype=torch.float64)]) if depth else tb
    img, alpha = composite(means2d, conics, op, colors, background, offsets, flatten_ids, W, H)

    # Cotangents are float32-representable so the Rust side uses exactly the same loss.
    v_render = rng.normal(size=img.shape).astype(np.float32).astype(np.float64)
    v_alpha = rng.normal(size=alpha.shape).astype(np.float32).astype(np.float64)
    loss = (img * torch.tensor(v_render)).sum() + (alpha * torch.tensor(v_alpha)).sum()
    loss.backward()

    shape_arrays = {
        "quat": lambda: dict(quats=quats, scales=scales, grad_quats=tq.grad.numpy(),
                             grad_scales=ts.grad.numpy()),
        "rotation": lambda: dict(rotations=rotations, scales=scales,
                                 grad_rotations=tr.grad.numpy(), grad_scales=ts.grad.numpy()),
        "covariance": lambda: dict(covars=upper, grad_covars=tc.grad.numpy()),
    }[shape]()
    arrays = dict(
        **shape_arrays, means=means, opacities=opac, features=feats, background=bg,
        rotation=R, translation=t, intrinsics=np.array([fx, fy, cx, cy]),
        size=np.array([W, H], dtype=np.int64), clip=np.array([near, far]),
        antialiased=np.array([1 if mode == "antialiased" else 0], dtype=np.int64),
        depth=np.array([1 if depth else 0], dtype=np.int64),
        render=img.detach().numpy().astype(np.float32), alpha=alpha.detach().numpy().astype(np.float32),
        v_render=v_render.astype(np.float32), v_alpha=v_alpha.astype(np.float32),
        grad_means=tm.grad.numpy(), grad_opacities=to.grad.numpy(), grad_features=tf.grad.numpy(), grad_background=tb.grad.numpy(),
        visible=(radii > 0).all(dim=-1).numpy().astype(np.int64),
    )
    path = out_dir / f"{name}.npz"
    np.savez_compressed(path, **arrays)
    print(f"{path}: {STATS['stopped_pixels']} pixels stop at T <= 1e-4, "
          f"{STATS['clamped']} clamped alphas; {n} Gaussians ({shape}), {W}x{H}, C={channels}, mode={mode}, "
          f"depth={depth}, "
          f"{flatten_ids.numel()} intersections, {(radii > 0).all(dim=-1).sum().item()} visible, "
          f"{path.stat().st_size} bytes")


def main():
    out_dir = Path(sys.argv[1] if len(sys.argv) > 1 else "tests/fixtures/splat")
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(0)
    make_scene("classic_rgb", 1, 40, 64, 48, 3, "classic", False, out_dir)
    make_scene("antialiased_c4_depth", 2, 40, 56, 40, 4, "antialiased", True, out_dir)
    make_scene("dense_opaque", 3, 160, 48, 48, 3, "classic", False, out_dir, spread=0.5, opaque=True)
    make_scene("wide_c1", 4, 60, 72, 40, 1, "classic", True, out_dir, spread=2.2)
    make_scene("covariance_rgb", 5, 50, 64, 48, 3, "classic", True, out_dir, shape="covariance")
    make_scene("rotation_aa_c2", 6, 50, 56, 48, 2, "antialiased", False, out_dir, spread=0.8,
               opaque=True, shape="rotation")


if __name__ == "__main__":
    main()
