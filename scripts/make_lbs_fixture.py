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

Second use, an end-to-end check of `pica body pose` on a real AMASS file (user-supplied, never
committed; e.g. smplx's `transfer_data/support_data/github_data/amass_sample.npz`, SMPL-H 120 fps):

    pica body pose --model tests/fixtures/body/tiny_smplx.npz --params AMASS.npz --frame K --out k.obj
    python scripts/make_lbs_fixture.py --check-amass AMASS.npz tests/fixtures/body/tiny_smplx.npz k.obj K

recomputes frame K independently (stride to 30 fps, SMPL-H → SMPL-X joints, Rx(-90) with
trans' = R(trans + J0) - J0, smplx `lbs`) and prints the largest vertex difference.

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


def axis_angle_to_matrix(a):
    th = np.linalg.norm(a)
    if th < 1e-12:
        return np.eye(3)
    k = a / th
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * kx + (1 - np.cos(th)) * kx @ kx


def matrix_to_axis_angle(m):
    th = np.arccos(np.clip((np.trace(m) - 1) / 2, -1, 1))
    if th < 1e-12:
        return np.zeros(3)
    w = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]]) / (2 * np.sin(th))
    return w * th


def check_amass(amass_path, model_path, obj_path, k):
    m = np.load(model_path)
    d = np.load(amass_path)
    fps = float(d["mocap_framerate"] if "mocap_framerate" in d.files else d["mocap_frame_rate"])
    stride = int(round(fps / 30.0))
    assert abs(fps / 30.0 - stride) < 1e-6, "this check covers integer strides only"
    p = d["poses"][k * stride]
    full = np.zeros((55, 3))
    if p.shape[0] == 156:  # SMPL-H: no jaw/eyes
        full[:22] = p[:66].reshape(22, 3)
        full[25:] = p[66:].reshape(30, 3)
    else:
        full[:] = p.reshape(55, 3)
    vt, sd, jr = m["v_template"], m["shapedirs"], m["J_regressor"]
    n_shape = 10  # tiny_smplx: 10 shape + 10 expression directions
    betas = np.zeros(sd.shape[2])
    nb = min(n_shape, d["betas"].shape[0])
    betas[:nb] = d["betas"][:nb]
    j0 = jr[0] @ (vt + sd @ betas)
    r = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=np.float64)
    full[0] = matrix_to_axis_angle(r @ axis_angle_to_matrix(full[0]))
    trans = r @ (d["trans"][k * stride] + j0) - j0
    nv = vt.shape[0]
    parents = m["kintree_table"][0].astype(np.int64)
    parents[0] = -1
    t = lambda a: torch.tensor(np.asarray(a, dtype=np.float64))
    posedirs = t(m["posedirs"]).reshape(nv * 3, -1).T
    v, _ = lbs(t(betas)[None], t(full.reshape(1, -1)), t(vt), t(sd), posedirs, t(jr),
               torch.tensor(parents), t(m["weights"]))
    v = v[0].numpy() + trans
    got = np.array([[float(x) for x in line.split()[1:4]]
                    for line in open(obj_path) if line.startswith("v ")])
    print(f"max |pica - reference| = {np.abs(got - v).max():.3e} over {nv} vertices")


def main():
    if len(sys.argv) == 6 and sys.argv[1] == "--check-amass":
        check_amass(sys.argv[2], sys.argv[3], sys.argv[4], int(sys.argv[5]))
        return
    out_dir = sys.argv[1] if len(sys.argv) > 1 else "tests/fixtures/body"
    os.makedirs(out_dir, exist_ok=True)
    rng = np.random.default_rng(20261213)
    write(out_dir, "tiny_smplx", random_model(rng, 20, SMPLX_PARENTS, 10, 10, True), True, rng)
    custom_parents = [-1, 0, 1, 1, 0, 4]
    write(out_dir, "tiny_custom", random_model(rng, 12, custom_parents, 3, 2, False), False, rng)


if __name__ == "__main__":
    main()
