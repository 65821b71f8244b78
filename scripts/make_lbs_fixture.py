#!/usr/bin/env python3
"""Reference fixtures for pica's LBS: tiny random body models in the SMPL-X .npz layout, posed
by the `smplx` package's own `smplx.lbs.lbs` (the function `smplx.SMPLX.forward` calls).

Pinned environment (CPU is enough; the PyPI torch wheel pulls its CUDA libraries but runs on CPU):

    python3 -m venv /tmp/venv-lbs
    /tmp/venv-lbs/bin/pip install numpy==1.26.4 smplx==0.1.28 torch==2.5.1
    /tmp/venv-lbs/bin/python scripts/make_lbs_fixture.py tests/fixtures/body

Writes (all small, random, no licensed data):
  tiny_smplx.npz       model: V=20, J=55 (the SMPL-X kinematic tree), shapedirs (V,3,20) =
                       10 shape + 10 expression (SMPL-X v1.0 split), posedirs (V,3,486) float32,
                       other arrays float64, kintree_table uint32 with the 2^32-1 root sentinel.
  tiny_smplx_cases.npz pose (B,55,3), betas (B,10), expression (B,10), transl (B,3) and the
                       expected vertices (B,V,3), joints (B,55,3), rel_transforms (B,55,4,4).
  tiny_custom.npz      model: V=12, J=6 (branching custom tree), 3 betas, 2 expression
                       directions stored as `expressiondirs`, no posedirs.
  tiny_custom_cases.npz the same case arrays for the custom model.

SMPL-X conventions reproduced around `lbs`: shape components = [betas | expression] against
[shapedirs | expr_dirs]; full_pose = [global_orient | body | jaw | eyes | hands] (we store it
directly as (B, J, 3)); `transl` added to vertices and joints after LBS.
"""
import os
import sys

import numpy as np
import smplx
import torch
from smplx.lbs import batch_rigid_transform, batch_rodrigues, lbs

from importlib.metadata import version

assert version("smplx") == "0.1.28", version("smplx")
assert torch.__version__.startswith("2.5.1"), torch.__version__
assert np.__version__ == "1.26.4", np.__version__

# SMPL-X kinematic tree (parents of joints 0..54).
BODY = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]
FACE = [15, 15, 15]  # jaw, left eye, right eye


def hand(wrist, first):
    out = []
    for finger in range(5):
        base = first + 3 * finger
        out += [wrist, base, base + 1]
    return out


SMPLX_PARENTS = BODY + FACE + hand(20, 25) + hand(21, 40)
assert len(SMPLX_PARENTS) == 55


def random_model(rng, nv, parents, n_shape, n_expr, with_posedirs):
    nj = len(parents)
    v_template = rng.uniform(-0.5, 0.5, size=(nv, 3))
    v_template[:, 1] += 0.9
    shapedirs = rng.normal(0.0, 0.02, size=(nv, 3, n_shape + n_expr))
    posedirs = rng.normal(0.0, 0.01, size=(nv, 3, 9 * (nj - 1))).astype(np.float32)
    jreg = rng.uniform(0.0, 1.0, size=(nj, nv)) * (rng.uniform(size=(nj, nv)) < 0.3)
    jreg[np.arange(nj), rng.integers(0, nv, size=nj)] += 0.5  # no empty rows
    jreg /= jreg.sum(axis=1, keepdims=True)
    weights = np.zeros((nv, nj))
    for v in range(nv):
        js = rng.choice(nj, size=min(4, nj), replace=False)
        weights[v, js] = rng.uniform(0.1, 1.0, size=len(js))
    weights /= weights.sum(axis=1, keepdims=True)
    faces = np.array([rng.choice(nv, size=3, replace=False) for _ in range(2 * nv)], dtype=np.int32)
    return dict(v_template=v_template, shapedirs=shapedirs, posedirs=posedirs,
                J_regressor=jreg, weights=weights, f=faces, with_posedirs=with_posedirs,
                parents=np.array(parents), n_shape=n_shape, n_expr=n_expr)


def random_cases(rng, nj, n_shape, n_expr):
    b = 5
    pose = np.zeros((b, nj, 3))
    pose[1] = rng.normal(0.0, 1e-4, size=(nj, 3))                 # tiny angles
    pose[2] = rng.normal(0.0, 0.5, size=(nj, 3))                  # typical
    d = rng.normal(size=(nj, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pose[3] = d * rng.uniform(2.8, 3.1, size=(nj, 1))             # near pi
    pose[4] = rng.normal(0.0, 0.8, size=(nj, 3))
    pose[4, ::3] = 0.0                                            # exact zeros mixed in
    betas = rng.normal(0.0, 1.0, size=(b, n_shape))
    betas[0] = 0.0                                                # frame 0: exact rest pose
    expression = rng.normal(0.0, 1.0, size=(b, n_expr))
    expression[0] = 0.0
    transl = rng.normal(0.0, 0.5, size=(b, 3))
    transl[0] = 0.0
    return pose, betas, expression, transl


def run_smplx(m, pose, betas, expression, transl):
    t = lambda a: torch.tensor(np.asarray(a, dtype=np.float64))
    nv, nj = m["v_template"].shape[0], len(m["parents"])
    shape_components = torch.cat([t(betas), t(expression)], dim=-1)
    shapedirs = t(m["shapedirs"])
    if m["with_posedirs"]:
        posedirs = t(m["posedirs"].astype(np.float64)).reshape(nv * 3, -1).T
    else:
        posedirs = torch.zeros(9 * (nj - 1), nv * 3, dtype=torch.float64)
    parents = torch.tensor(m["parents"], dtype=torch.long)
    full_pose = t(pose).reshape(pose.shape[0], -1)
    verts, joints = lbs(shape_components, full_pose, t(m["v_template"]), shapedirs, posedirs,
                        t(m["J_regressor"]), parents, t(m["weights"]), pose2rot=True)
    verts = verts + t(transl).unsqueeze(1)
    joints = joints + t(transl).unsqueeze(1)
    # The per-joint skinning transforms, from the same smplx functions.
    v_shaped = t(m["v_template"]) + torch.einsum("bl,mkl->bmk", shape_components, shapedirs)
    jrest = torch.einsum("bik,ji->bjk", v_shaped, t(m["J_regressor"]))
    rot = batch_rodrigues(full_pose.reshape(-1, 3)).reshape(pose.shape[0], -1, 3, 3)
    _, rel = batch_rigid_transform(rot, jrest, parents)
    return verts.numpy(), joints.numpy(), rel.numpy(), rot.numpy()


def write(out_dir, name, m, smplx_layout, rng):
    nj = len(m["parents"])
    model = dict(v_template=m["v_template"], f=m["f"], J_regressor=m["J_regressor"],
                 weights=m["weights"])
    if smplx_layout:
        kin = np.zeros((2, nj), dtype=np.uint32)
        kin[0] = np.where(m["parents"] < 0, 2**32 - 1, m["parents"]).astype(np.uint32)
        kin[1] = np.arange(nj)
        model["kintree_table"] = kin
        model["shapedirs"] = m["shapedirs"]                       # 10 + 10 in one array
    else:
        kin = np.stack([m["parents"], np.arange(nj)]).astype(np.int64)
        model["kintree_table"] = kin
        model["shapedirs"] = m["shapedirs"][:, :, : m["n_shape"]].astype(np.float32)
        model["expressiondirs"] = m["shapedirs"][:, :, m["n_shape"]:].astype(np.float32)
        # Reference must see exactly what Rust reads (float32 values).
        m["shapedirs"] = np.concatenate(
            [model["shapedirs"], model["expressiondirs"]], axis=2).astype(np.float64)
    if m["with_posedirs"]:
        model["posedirs"] = m["posedirs"]
    np.savez_compressed(os.path.join(out_dir, f"{name}.npz"), **model)
    pose, betas, expression, transl = random_cases(rng, nj, m["n_shape"], m["n_expr"])
    verts, joints, rel, rot = run_smplx(m, pose, betas, expression, transl)
    np.savez_compressed(os.path.join(out_dir, f"{name}_cases.npz"), pose=pose, betas=betas,
                        expression=expression, transl=transl, vertices=verts, joints=joints,
                        rel_transforms=rel, rot_mats=rot)
    print(f"{name}: V={m['v_template'].shape[0]} J={nj} cases={pose.shape[0]} "
          f"|v|max={np.abs(verts).max():.3f}")


def main():
    out_dir = sys.argv[1] if len(sys.argv) > 1 else "tests/fixtures/body"
    os.makedirs(out_dir, exist_ok=True)
    rng = np.random.default_rng(20261213)
    write(out_dir, "tiny_smplx", random_model(rng, 20, SMPLX_PARENTS, 10, 10, True), True, rng)
    custom_parents = [-1, 0, 1, 1, 0, 4]
    write(out_dir, "tiny_custom", random_model(rng, 12, custom_parents, 3, 2, False), False, rng)


if __name__ == "__main__":
    main()
