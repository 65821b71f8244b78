#!/usr/bin/env python3
"""One step of HOOD's own postcvpr GNN on a small skirt around a capsule body: the parity fixture
for pica's port (tests/fixtures/cloth/hood_gnn/, issue 12).

HOOD is not vendored: the script imports a checkout of https://github.com/Dolorousrtur/HOOD
pinned at commit 9bc1076195979ac6c027fdd729c6e960cad62f2a (branch main, 2025-05-20; MIT).
Make the checkout from a bare mirror with `git --git-dir=MIRROR archive 9bc1076 | tar -x -C DIR`.

Pinned environment (HOOD's hood.yml is Python 3.10; its dataclass configs do not import on 3.11):
    python3.10 -m venv /tmp/hoodvenv310
    /tmp/hoodvenv310/bin/pip install torch==2.5.1 numpy==1.26.4 torch_geometric==2.3.0 \
        einops==0.8.2 omegaconf==2.3.0 scipy==1.15.3 scikit-learn==1.6.1 pandas==2.2.3 \
        munch==4.0.0 huepy==1.2.1 tqdm==4.67.1 smplx==0.1.28 trimesh==4.6.8 networkx==3.4.2
    /tmp/hoodvenv310/bin/python scripts/make_hood_gnn_fixture.py /tmp/hood \
        tests/fixtures/cloth/hood_gnn [--latent 16] [--seed 0]
(torch_geometric must be 2.3.0: later releases removed `MessagePassing.inspector.keys`,
which HOOD's `models/core/base.py` calls. CPU only; CUDA is never touched.)

What runs is HOOD's own code, end to end, with only these replacements:
* `pytorch3d` is not installed (it needs a CUDA build). A stub package is put on sys.path:
  `pytorch3d.io` empty (HOOD imports it only for OBJ I/O), and `pytorch3d.ops.knn_points`
  a brute-force torch version with pytorch3d's semantics (squared distances, ascending, `.knn`
  with return_nn). HOOD calls it in the step-0 collision pre-solve
  (`runners/utils/collision.py`) and in loss terms that this script does not evaluate.
* SMPL (licensed data) is replaced by a rigid body: a fake `smpl_model` whose `__call__`
  rotates the capsule's vertices by `global_orient` (axis-angle) and adds `transl`, and a fake
  `GarmentSMPL` whose `make_vertices` moves the skirt the same way (what LBS gives a garment
  skinned to a rigid body). Everything from there on is HOOD's: `datasets/postcvpr.py`
  (`Loader`, `SequenceLoader`, `GarmentBuilder`, `BodyBuilder`, `Dataset`, wholeseq mode as in
  validation: noise 0, pinned vertices on), `utils/dataloader.py` (the PyG DataLoader batch),
  `utils/mesh_creation.py::add_coarse_edges` (graph centres, `utils/coarse.py` BFS-parity
  levels), `runners/postcvpr.py::Runner` (material with overrides, `ClothMatAug` masses,
  `collect_sample_wholeseq`, the collision pre-solve at step 0), and `models/postcvpr.py` +
  `models/core/postcvpr.py` from `configs/postcvpr.yaml` (architecture string, 3 coarse
  levels, radius 3 cm, k = 1) with `latent_size` overridden.

The run (`Runner._rollout`'s loop, written out so the training flag can be set per step):
  steps 0 .. K-1 (K = 4) call `model(state, is_training=True)` under no_grad: they only
  accumulate HOOD's five running normalisers (no optimiser); step K calls
  `model(state, is_training=False)` and is what the fixture records. Weights are PyTorch's
  default random init (seeded), with every LayerNorm's weight/bias perturbed
  (1 + 0.1 N(0,1), 0.1 N(0,1)) so that a port that drops LayerNorm's affine part fails.

Scene (metres, y up, 30 fps): a capsule body (radius 0.12, axis y, y in [-0.12, 0.62], 20
segments around; some vertices of one sector typed OBSTACLE_OMIT = 2, the rest OBSTACLE = 1)
and a flared cylinder skirt (24 around x 8 rings, waist radius 0.13 at y = 0.45, hem radius
0.17 at y = 0.17), its top ring HANDLE = 3 (pinned), the rest NORMAL = 0. The body and the
"LBS" skirt move rigidly: rotation vector (0.03 sin t, 0.06 t, 0) and translation
(0.01 t, 0.004 t, 0) at frame t. Material (HOOD's override path, as in validation):
density 0.25 kg/m^2, mu 30000 Pa, lambda 50000 Pa, bending 2e-5 N m; HOOD normalises them
into its network inputs with the postcvpr.yaml ranges.

Outputs
  weights.pth  HOOD's checkpoint layout (utils/common.py::save_checkpoint): a dict
               {'training_module': Runner.state_dict()} (keys 'model.…'; the five normalisers'
               accumulated statistics included), plus 'config' (the resolved OmegaConf config as
               a plain dict) so the file has non-tensor entries as real checkpoints do.
  step.npz     (np.savez_compressed; float32 unless stated; V cloth vertices, W body vertices,
               F / G faces, E directed mesh edges, C_i directed coarse edges of level i, B body
               edges, A active body nodes). Frames: HOOD's step K sees the cloth at t-1 ("prev")
               and t ("pos"), the body at t-1, t and t+1 ("next" = HOOD's target_pos), and
               predicts the cloth at t+1.
  inputs, as the state enters `model(state)` (before HOOD's own replace_pinned_verts):
    cloth_rest [V,3]     canonical garment (HOOD rest_pos), used by mesh/coarse edge features
    cloth_faces [F,3]    int64
    cloth_prev [V,3]     cloth at t-1 (HOOD prev_pos)
    cloth_pos [V,3]      cloth at t (HOOD pos; = the previous step's pred_pos)
    cloth_target [V,3]   LBS cloth at t+1 (HOOD target_pos; used only for pinned vertices)
    cloth_velocity [V,3] HOOD's cloth 'velocity' = the previous step's pred_velocity; equals
                         cloth_pos - cloth_prev here (checked); 0 on pinned vertices
    node_type [V]        int64, 0 NORMAL / 3 HANDLE
    v_mass [V]           HOOD's lumped vertex mass, density * sum(adjacent rest areas)/3
    body_prev [W,3], body_pos [W,3], body_next [W,3]  body at t-1, t, t+1
    body_faces [G,3]     int64
    body_vertex_type [W] int64, 1 OBSTACLE / 2 OBSTACLE_OMIT (never linked by body edges)
    material [4]         [density kg/m^2, mu Pa, lambda Pa, bending N m]
    material_input [3]   HOOD's network inputs [bending_coeff_input, lame_mu_input,
                         lame_lambda_input] (log / log / linear normalised to the yaml ranges)
    timestep [1]         dt in seconds (1/30 at this step)
  graph, as HOOD built it (edge arrays are [2, n], row 0 = sender (PyG source j), row 1 =
  receiver (PyG target i); features are sender minus receiver):
    mesh_edges [2,E]     int64, triangles_to_edges order (unique undirected pairs sorted by
                         (max, min), then all (max->min) followed by all (min->max))
    coarse_edges_0..2 [2,C_i] int64, level i as HOOD stores it (undirected nx edges, then the
                         same reversed)
    center [1]           int64, the graph centre HOOD drew for the coarsening
    vertex_level [V]     int64, deepest coarse level + 1 touching each vertex (0 = fine only)
    world_edges [2,B]    int64, cloth -> body pairs (row 0 cloth index, row 1 body index): the
                         nearest body vertex of each cloth vertex, kept when <= 3 cm and not
                         OMIT; HOOD also stores the reversed (body -> cloth) set
    active_body [A]      int64, body nodes with at least one body edge (ascending)
  intermediates (for debugging a port):
    node_features_raw [V+A,24]  HOOD's node features before normalisation, rows = cloth nodes
                         then active body nodes (in active_body order): [velocity 3,
                         type embedding 9, level embedding 4, normals 3, timestep 1,
                         log mass 1 (body -1), bend_in, mu_in, lambda_in (body -1)]
    node_features [V+A,24]      the same after the node normaliser (first 21 columns)
    mesh_edge_features_raw [E,12], mesh_edge_features [E,12]   [x_s-x_r 3, |.|, X_s-X_r 3
                         (rest), |.|, timestep] + [bend_in, mu_in, lambda_in], raw / with the
                         first 9 normalised (one normaliser shared with the coarse levels)
    coarse_edge_features_raw_i [C_i,12], coarse_edge_features_i [C_i,12]   the same per level
    world_edge_features_raw [2B,9], world_edge_features [2B,9]   rows 0..B-1 the direct
                         features of world_edges (cloth c -> body b: [x_c-y_b(t) 3, |.|,
                         x_c-y_b(t+1) 3, |.|, timestep]), rows B..2B-1 the inverse ones
                         (vectors negated, used by the body -> cloth edge set)
    cloth_latent_encoded [V,L]  cloth node latents after the encoder
    cloth_latent_levels [5,V,L] cloth node latents after the last block of each of the five
                         levels of the schedule (blocks 3, 6, 9, 12, 15 of 15)
    decoder_output [V,3]        decoder output before de-normalisation
  outputs:
    acceleration [V,3]   decoder_output * std_out + mean_out (m/frame^2), every cloth vertex
    pred_pos [V,3]       cloth at t+1: pos + velocity + acceleration; pinned = cloth_target
    pred_velocity [V,3]  velocity + acceleration; pinned = cloth_target - pos (pinned pos
                         already replaced by target, so 0)
"""
import argparse
import os
import pickle
import sys
import tempfile
import types
from collections import namedtuple

import numpy as np

HOOD_COMMIT = "9bc1076195979ac6c027fdd729c6e960cad62f2a"
K_TRAIN = 4  # training-mode steps that accumulate the normalisers before the recorded step
LEVEL_ENDS = [2, 5, 8, 11, 14]  # last block of each level of postcvpr's 15-block schedule


def install_pytorch3d_stub():
    """A `pytorch3d` with `io` empty and `ops.knn_points` in plain torch (pytorch3d's semantics)."""
    import torch

    knn = namedtuple("KNN", ["dists", "idx", "knn"])

    def knn_points(p1, p2, lengths1=None, lengths2=None, K=1, return_nn=False, **_):
        d2 = ((p1[:, :, None, :] - p2[:, None, :, :]) ** 2).sum(-1)  # [B, N, M], squared
        dists, idx = d2.topk(K, dim=-1, largest=False, sorted=True)
        nn = None
        if return_nn:
            b = torch.arange(p2.shape[0])[:, None, None]
            nn = p2[b, idx]  # [B, N, K, 3]
        return knn(dists, idx, nn)

    pkg = types.ModuleType("pytorch3d")
    io = types.ModuleType("pytorch3d.io")
    ops = types.ModuleType("pytorch3d.ops")
    ops.knn_points = knn_points
    pkg.io, pkg.ops = io, ops
    sys.modules.update({"pytorch3d": pkg, "pytorch3d.io": io, "pytorch3d.ops": ops})


# ------------------------------------------------------------------------------- geometry


def capsule(radius=0.12, y0=0.0, y1=0.5, n_around=20, n_cap=3, dy=0.03):
    """Closed capsule about the y axis: pole, cap rings, cylinder rings, cap rings, pole."""
    rings = []  # (y, r) per ring
    for k in range(1, n_cap + 1):  # bottom cap, from the pole upwards
        a = -np.pi / 2 + k * (np.pi / 2) / (n_cap + 1)
        rings.append((y0 + radius * np.sin(a), radius * np.cos(a)))
    n_cyl = int(round((y1 - y0) / dy))
    for k in range(n_cyl + 1):
        rings.append((y0 + k * (y1 - y0) / n_cyl, radius))
    for k in range(n_cap, 0, -1):  # top cap
        a = np.pi / 2 - k * (np.pi / 2) / (n_cap + 1)
        rings.append((y1 + radius * np.sin(a), radius * np.cos(a)))
    verts = [[0.0, y0 - radius, 0.0]]
    for y, r in rings:
        for j in range(n_around):
            t = 2 * np.pi * j / n_around
            verts.append([r * np.cos(t), y, r * np.sin(t)])
    verts.append([0.0, y1 + radius, 0.0])
    verts = np.array(verts, dtype=np.float32)
    n_r = len(rings)
    ring = lambda i, j: 1 + i * n_around + (j % n_around)
    faces = []
    for j in range(n_around):  # bottom fan, outward normals
        faces.append([0, ring(0, j), ring(0, j + 1)])
    for i in range(n_r - 1):
        for j in range(n_around):
            a, b, c, d = ring(i, j), ring(i, j + 1), ring(i + 1, j), ring(i + 1, j + 1)
            faces += [[a, c, b], [b, c, d]]
    top = len(verts) - 1
    for j in range(n_around):
        faces.append([top, ring(n_r - 1, j + 1), ring(n_r - 1, j)])
    return verts, np.array(faces, dtype=np.int64)


def skirt(n_around=24, n_rings=8, y_top=0.45, y_bottom=0.17, r_top=0.13, r_bottom=0.17):
    """Flared open cylinder; ring 0 is the waist. Returns vertices, faces, node_type [V,1]."""
    verts = []
    for i in range(n_rings):
        s = i / (n_rings - 1)
        y = y_top + s * (y_bottom - y_top)
        r = r_top + s * (r_bottom - r_top)
        for j in range(n_around):
            t = 2 * np.pi * (j + 0.5 * (i % 2)) / n_around
            verts.append([r * np.cos(t), y, r * np.sin(t)])
    verts = np.array(verts, dtype=np.float32)
    idx = lambda i, j: i * n_around + (j % n_around)
    faces = []
    for i in range(n_rings - 1):
        for j in range(n_around):
            a, b, c, d = idx(i, j), idx(i, j + 1), idx(i + 1, j), idx(i + 1, j + 1)
            faces += [[a, b, c], [b, d, c]]
    node_type = np.zeros((len(verts), 1), dtype=np.int64)
    node_type[:n_around] = 3  # NodeType.HANDLE
    return verts, np.array(faces, dtype=np.int64), node_type


def rigid_motion(n_frames):
    """SMPL-style per-frame global_orient (axis-angle) and transl of the rigid body."""
    t = np.arange(n_frames, dtype=np.float64)
    orient = np.stack([0.03 * np.sin(t), 0.06 * t, 0 * t], axis=-1)
    transl = np.stack([0.01 * t, 0.004 * t, 0 * t], axis=-1)
    return orient.astype(np.float32), transl.astype(np.float32)


def pose_rigid(rest, global_orient, transl):
    """[N,V,3]: rest rotated by each axis-angle and translated (what the fake SMPL/LBS return)."""
    import torch
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(np.asarray(global_orient, dtype=np.float64)).as_matrix()
    out = np.einsum("nij,vj->nvi", R, rest.astype(np.float64)) + np.asarray(transl)[:, None, :]
    return torch.tensor(out.astype(np.float32))


class FakeSMPL:
    """Stands in for smplx.SMPL: a rigid capsule posed by global_orient and transl."""

    def __init__(self, verts, faces):
        self.rest, self.faces = verts, faces

    def __call__(self, betas=None, body_pose=None, transl=None, global_orient=None):
        return types.SimpleNamespace(vertices=pose_rigid(self.rest, global_orient.numpy(), transl.numpy()))


class FakeGarmentSMPL:
    """Stands in for utils.garment_smpl.GarmentSMPL: the skirt skinned rigidly to the body."""

    def __init__(self, rest):
        self.rest = rest

    def make_vertices(self, betas, full_pose, transl):
        return pose_rigid(self.rest, full_pose[:, :3].numpy(), transl.numpy())


# ----------------------------------------------------------------------------- the run


class Recorder:
    """Forward hooks on HOOD's normalisers and processor blocks (inputs/outputs in call order)."""

    def __init__(self, model):
        self.calls = {}
        self.blocks = []
        self.handles = []
        for name in ["_node_normalizer", "_mesh_edge_normalizer", "_world_edge_normalizer"]:
            self.handles.append(getattr(model, name).register_forward_hook(self._norm_hook(name)))
        core = model._learned_model
        for level in core.levels:
            for block in level:
                self.handles.append(block.register_forward_hook(self._block_hook))
        self.handles.append(core.node_encoder.register_forward_hook(self._encoder_hook))
        self.encoded = None
        self.n_cloth = None

    def _norm_hook(self, name):
        def hook(module, args, output):
            self.calls.setdefault(name, []).append((args[0].detach().clone(), output.detach().clone()))

        return hook

    def _block_hook(self, module, args, output):
        self.blocks.append(output["cloth"].node_features.detach().clone())

    def _encoder_hook(self, module, args, output):
        self.encoded = output.detach().clone()

    def clear(self):
        self.calls, self.blocks, self.encoded = {}, [], None


def perturb_layer_norms(model, gen):
    import torch

    for m in model.modules():
        if isinstance(m, torch.nn.LayerNorm):
            with torch.no_grad():
                m.weight.copy_(1 + 0.1 * torch.randn(m.weight.shape, generator=gen))
                m.bias.copy_(0.1 * torch.randn(m.bias.shape, generator=gen))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("hood", help="HOOD checkout at commit " + HOOD_COMMIT)
    ap.add_argument("out", help="output folder (weights.pth, step.npz)")
    ap.add_argument("--latent", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    hood = os.path.abspath(args.hood)
    data_dir = tempfile.mkdtemp(prefix="hood_data_")
    os.environ["HOOD_PROJECT"] = hood
    os.environ["HOOD_DATA"] = data_dir
    sys.path.insert(0, hood)
    install_pytorch3d_stub()

    import torch

    torch.set_num_threads(1)
    from omegaconf import OmegaConf

    from datasets import postcvpr as dataset_module
    from utils.arguments import create_runner, load_params
    from utils.common import NodeType, add_field_to_pyg_batch, set_manual_seed
    from utils.dataloader import DataloaderModule
    from utils.mesh_creation import add_coarse_edges

    set_manual_seed(args.seed)

    # HOOD's config, as its validation entry points prepare it (utils/validation.py).
    modules, conf = load_params("postcvpr", config_dir=os.path.join(hood, "configs"))
    conf.device = "cpu"
    conf.model.postcvpr.latent_size = args.latent
    conf.dataloader.num_workers = 0
    conf.dataloader.batch_size = 1
    ds = conf.dataloader.dataset.postcvpr
    ds.data_root = data_dir
    ds.wholeseq = True
    ds.noise_scale = 0
    ds.random_betas = False
    ds.pinned_verts = True
    mat = conf.runner.postcvpr.material
    material = dict(density=0.25, lame_mu=30000.0, lame_lambda=50000.0, bending_coeff=2e-5)
    mat.density_override = material["density"]
    mat.lame_mu_override = material["lame_mu"]
    mat.lame_lambda_override = material["lame_lambda"]
    mat.bending_coeff_override = material["bending_coeff"]
    conf = OmegaConf.create(OmegaConf.to_container(conf))

    _, runner, _ = create_runner(modules, conf, create_aux_modules=False)
    runner.eval()
    gen = torch.Generator().manual_seed(args.seed + 1)
    perturb_layer_norms(runner.model, gen)

    # Scene through HOOD's dataset code.
    body_v, body_f = capsule()
    body_type = np.ones((len(body_v), 1), dtype=np.int64)
    ang = np.arctan2(body_v[:, 2], body_v[:, 0])
    omit = (ang > 0.3) & (ang < 1.3) & (body_v[:, 1] > 0.2) & (body_v[:, 1] < 0.45)
    body_type[omit] = NodeType.OBSTACLE_OMIT
    cloth_v, cloth_f, node_type = skirt()
    garment = {"rest_pos": cloth_v.copy(), "faces": cloth_f, "node_type": node_type}
    garment = add_coarse_edges(garment, n_levels=ds.n_coarse_levels)
    garments_dict = {"skirt": garment}

    n_frames = K_TRAIN + 1 + 2
    orient, transl = rigid_motion(n_frames)
    seq = {
        "body_pose": np.zeros((n_frames, 69), dtype=np.float32),
        "global_orient": orient,
        "transl": transl,
        "betas": np.zeros(10, dtype=np.float32),
    }
    with open(os.path.join(data_dir, "seq.pkl"), "wb") as f:
        pickle.dump(seq, f)

    loader = dataset_module.Loader(
        ds, garments_dict, FakeSMPL(body_v, body_f), {"skirt": FakeGarmentSMPL(cloth_v)},
        obstacle_dict={"vertex_type": body_type},
    )
    import pandas as pd

    split = pd.DataFrame({"id": ["seq"], "garment": ["skirt"], "length": [str(n_frames)]})
    dataset = dataset_module.Dataset(loader, split, wholeseq=True)
    dataloader = DataloaderModule(dataset, conf.dataloader).create_dataloader(is_eval=True)
    sequence = next(iter(dataloader))

    # Which centre HOOD drew (np.random.choice in GarmentBuilder.add_coarse).
    c0 = sequence["cloth", "coarse_edge0", "cloth"].edge_index.numpy()
    center = [
        c for c in garment["center"]
        if np.array_equal(np.concatenate([garment["coarse_edges"][c][0], garment["coarse_edges"][c][0][:, [1, 0]]]).T, c0)
    ]
    assert len(center) >= 1, "could not identify the coarsening centre"

    # Runner.valid_rollout, with the training flag per step.
    sequence = add_field_to_pyg_batch(sequence, "iter", [0], "cloth", reference_key=None)
    sequence = runner.add_cloth_obj(sequence)
    model = runner.model
    rec = Recorder(model)
    prev = None
    for i in range(K_TRAIN + 1):
        state = runner.collect_sample_wholeseq(sequence, i, prev)
        if i == 0:
            state = runner.collision_solver.solve(state)
        if i == K_TRAIN:
            inputs = {
                "cloth_prev": state["cloth"].prev_pos.clone(),
                "cloth_pos": state["cloth"].pos.clone(),
                "cloth_target": state["cloth"].target_pos.clone(),
                "cloth_velocity": state["cloth"].velocity.clone(),
                "body_prev": state["obstacle"].prev_pos.clone(),
                "body_pos": state["obstacle"].pos.clone(),
                "body_next": state["obstacle"].target_pos.clone(),
            }
            rec.clear()
        with torch.no_grad():
            state = model(state, is_training=i < K_TRAIN)
        prev = state.clone()

    assert torch.allclose(inputs["cloth_velocity"], inputs["cloth_pos"] - inputs["cloth_prev"], atol=1e-6)
    out = {k: v.numpy().astype(np.float32) for k, v in inputs.items()}
    cloth, body = state["cloth"], state["obstacle"]
    V = cloth.pos.shape[0]
    out["cloth_rest"] = cloth.rest_pos.numpy()
    out["cloth_faces"] = cloth.faces_batch.T.numpy().astype(np.int64)
    out["node_type"] = cloth.vertex_type[:, 0].numpy().astype(np.int64)
    out["v_mass"] = cloth.v_mass[:, 0].numpy()
    out["body_faces"] = body.faces_batch.T.numpy().astype(np.int64)
    out["body_vertex_type"] = body.vertex_type[:, 0].numpy().astype(np.int64)
    out["material"] = np.array(
        [material["density"], material["lame_mu"], material["lame_lambda"], material["bending_coeff"]],
        dtype=np.float32,
    )
    out["material_input"] = np.array(
        [cloth.bending_coeff_input.item(), cloth.lame_mu_input.item(), cloth.lame_lambda_input.item()],
        dtype=np.float32,
    )
    out["timestep"] = np.array([cloth.timestep.item()], dtype=np.float32)
    out["mesh_edges"] = state["cloth", "mesh_edge", "cloth"].edge_index.numpy().astype(np.int64)
    for i in range(3):
        out[f"coarse_edges_{i}"] = state["cloth", f"coarse_edge{i}", "cloth"].edge_index.numpy().astype(np.int64)
    out["center"] = np.array([center[0]], dtype=np.int64)
    out["vertex_level"] = cloth.vertex_level[:, 0].numpy().astype(np.int64)
    world = state["cloth", "world_edge", "obstacle"].edge_index.numpy().astype(np.int64)
    out["world_edges"] = world
    active = np.nonzero(body.active_mask[:, 0].numpy())[0].astype(np.int64)
    out["active_body"] = active
    assert np.array_equal(np.unique(world[1]), active)

    (node_in, node_out), = rec.calls["_node_normalizer"]
    node_nonorm = node_out.new_tensor(np.concatenate([
        np.repeat(out["material_input"][None], V, 0),
        -np.ones((len(active), 3), dtype=np.float32),
    ]))
    out["node_features_raw"] = torch.cat([node_in, node_nonorm], -1).numpy()
    out["node_features"] = torch.cat([node_out, node_nonorm], -1).numpy()
    mesh_calls = rec.calls["_mesh_edge_normalizer"]
    assert len(mesh_calls) == 4
    for name, (e_in, e_out) in zip(["mesh"] + [f"coarse{i}" for i in range(3)], mesh_calls):
        mat_cols = np.repeat(out["material_input"][None], e_in.shape[0], 0)
        key = "mesh_edge_features" if name == "mesh" else f"coarse_edge_features_{name[-1]}"
        raw_key = "mesh_edge_features_raw" if name == "mesh" else f"coarse_edge_features_raw_{name[-1]}"
        out[raw_key] = np.concatenate([e_in.numpy(), mat_cols], -1)
        out[key] = np.concatenate([e_out.numpy(), mat_cols], -1)
    (w_in, w_out), = rec.calls["_world_edge_normalizer"]
    out["world_edge_features_raw"] = w_in.numpy()
    out["world_edge_features"] = w_out.numpy()
    out["cloth_latent_encoded"] = rec.encoded[:V].numpy()
    assert len(rec.blocks) == 15, len(rec.blocks)
    out["cloth_latent_levels"] = torch.stack([rec.blocks[i] for i in LEVEL_ENDS]).numpy()
    out["decoder_output"] = cloth.node_features.numpy()
    out["acceleration"] = cloth.pred_acceleration.numpy()
    out["pred_pos"] = cloth.pred_pos.numpy()
    out["pred_velocity"] = cloth.pred_velocity.numpy()

    for k, v in out.items():
        if v.dtype == np.float64:
            out[k] = v.astype(np.float32)
        assert np.all(np.isfinite(out[k])), k

    os.makedirs(args.out, exist_ok=True)
    ckpt = {"training_module": runner.state_dict(), "config": OmegaConf.to_container(conf)}
    torch.save(ckpt, os.path.join(args.out, "weights.pth"))
    np.savez_compressed(os.path.join(args.out, "step.npz"), **out)

    n_params = sum(p.numel() for p in runner.parameters())
    print(f"HOOD {HOOD_COMMIT[:7]} postcvpr latent {args.latent}: {n_params} parameters")
    print(f"cloth V={V} F={len(out['cloth_faces'])} E={out['mesh_edges'].shape[1]} "
          f"coarse={[out[f'coarse_edges_{i}'].shape[1] for i in range(3)]} centre={center} "
          f"body W={body.pos.shape[0]} body edges={world.shape[1]} active={len(active)} "
          f"omit={int((out['body_vertex_type'] == 2).sum())}")
    from utils.connectivity import compute_connectivity_np

    # HOOD links from the cloth positions after replace_pinned_verts (pinned vertices at target).
    pinned = (out["node_type"] == 3)[:, None]
    cloth_now = np.where(pinned, out["cloth_target"], out["cloth_pos"])
    near_from, near_to = compute_connectivity_np(cloth_now, out["body_pos"], 3e-2, k=1)
    keep = out["body_vertex_type"][near_to] != 2
    assert np.array_equal(np.stack([near_from[keep], near_to[keep]]), world)
    print(f"cloth vertices within 3 cm of their nearest body vertex: {len(near_from)}, of which "
          f"{int((out['body_vertex_type'][near_to] == 2).sum())} dropped as OMIT")
    print(f"|acceleration| max {np.abs(out['acceleration']).max():.3e}, "
          f"|velocity| max {np.abs(out['cloth_velocity']).max():.3e}")
    for f in ["weights.pth", "step.npz"]:
        print(f, os.path.getsize(os.path.join(args.out, f)), "bytes")


if __name__ == "__main__":
    main()
