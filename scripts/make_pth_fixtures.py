#!/usr/bin/env python3
"""Tiny `torch.save` archives with known values for pica's `.pth` reader (tests/suite/pth.rs).

Pinned: Python 3.10, torch == 2.5.1, numpy == 1.26.4 (the HOOD fixture's venv serves).
    python3.10 -m venv /tmp/venv && /tmp/venv/bin/pip install torch==2.5.1 numpy==1.26.4
    /tmp/venv/bin/python scripts/make_pth_fixtures.py tests/fixtures/pth

Every value is a closed form of its index, so the Rust test recomputes the expected numbers
without reading anything this script wrote: `base = arange(12).reshape(3, 4) * 0.25 - 1`.

Files (all written by real `torch.save`, the zip format of torch >= 1.6):
- contiguous.pth   {'base': base [3,4] f32, 'vec': arange(5) f32 [5], 'scalar': tensor(2.5) []}
- views.pth        views that all share base's one storage: 'base', 'transposed' = base.t() [4,3]
                   (strides (1,4)), 'row1' = base[1] (offset 4), 'cols' = base[1:, ::2] [2,2]
                   (offset 4, strides (4,2)), 'expanded' = base[2:3, 1:2].expand(2, 3)
                   (strides (0,0)); and a second storage reached only through an offset view:
                   'tail' = arange(10)[6:] * 1.0 [4] (offset 6 of a 10-element storage)
- dtypes.pth       the values base.flatten()[:6] as f64, f16, bf16 (each exactly representable)
                   and i64 (arange(6) - 2), bool ([1,0,1,1,0,0]), u8 (arange(6) * 40)
- checkpoint.pth   HOOD's checkpoint layout (utils/common.py::save_checkpoint):
                   {'training_module': OrderedDict of a real nn.Module's state_dict with keys
                    'model.lin.weight' [3,2] = base[:, :2], 'model.lin.bias' [3] = [0.5, -0.5, 1.5],
                    'model.norm.weight' [3] = ones, 'model.norm.bias' [3] = zeros,
                    'model._acc_count' [1] i64 = [7], plus a nested dict
                    'model.extra' = {'deep': {'w': base[0] [4]}, 'n': 3, 'name': 'x'}
                    → keys 'model.extra.deep.w' (and non-tensor 'n', 'name' skipped),
                    'config': a plain nested dict of numbers, strings, lists, None,
                    'optimizer': torch.optim.Adam(...).state_dict() after one step
                    (int keys, tensors 'exp_avg' …), 'scheduler': {'last_epoch': 1}}
                   Read with top_level_key 'training_module' → exactly the 6 model.* tensors.
Corrupted files (made from the valid ones with zipfile, not by torch):
- no_pickle.pth        contiguous.pth without its data.pkl entry
- truncated_storage.pth contiguous.pth whose storage 'data/0' (base) is cut to 20 bytes
- complex.pth          {'z': complex64 tensor [2]} (a dtype no f32 can represent)
"""
import collections
import os
import sys
import zipfile

import torch


def base():
    return torch.arange(12, dtype=torch.float32).reshape(3, 4) * 0.25 - 1.0


def save_contiguous(out):
    torch.save(
        {"base": base(), "vec": torch.arange(5, dtype=torch.float32), "scalar": torch.tensor(2.5)},
        os.path.join(out, "contiguous.pth"),
    )


def save_views(out):
    b = base()
    t = b.t()
    assert t.stride() == (1, 4)
    cols = b[1:, ::2]
    assert cols.storage_offset() == 4 and cols.stride() == (4, 2)
    expanded = b[2:3, 1:2].expand(2, 3)
    assert expanded.stride() == (0, 0)
    tail = (torch.arange(10) * 1.0)[6:]
    assert tail.storage_offset() == 6
    torch.save(
        {"base": b, "transposed": t, "row1": b[1], "cols": cols, "expanded": expanded, "tail": tail},
        os.path.join(out, "views.pth"),
    )


def save_dtypes(out):
    v = base().flatten()[:6]
    torch.save(
        {
            "f64": v.double(),
            "f16": v.half(),
            "bf16": v.bfloat16(),
            "i64": torch.arange(6, dtype=torch.int64) - 2,
            "bool": torch.tensor([1, 0, 1, 1, 0, 0], dtype=torch.bool),
            "u8": (torch.arange(6) * 40).to(torch.uint8),
        },
        os.path.join(out, "dtypes.pth"),
    )


class Inner(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.lin = torch.nn.Linear(2, 3)
        self.norm = torch.nn.LayerNorm(3)
        self.register_buffer("_acc_count", torch.tensor([7], dtype=torch.int64))
        with torch.no_grad():
            self.lin.weight.copy_(base()[:, :2])
            self.lin.bias.copy_(torch.tensor([0.5, -0.5, 1.5]))


class Runner(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.model = Inner()


def save_checkpoint(out):
    runner = Runner()
    sd = runner.state_dict()
    assert isinstance(sd, collections.OrderedDict)
    sd["model.extra"] = {"deep": {"w": base()[0].clone()}, "n": 3, "name": "x"}
    # The optimizer steps a second copy, so the saved parameters keep their known values.
    other = Runner()
    opt = torch.optim.Adam(other.parameters(), lr=1e-3)
    loss = other.model.norm(other.model.lin(torch.ones(1, 2))).pow(2).sum()
    loss.backward()
    opt.step()
    torch.save(
        {
            "training_module": sd,
            "config": {"experiment": {"name": "fixture", "lr": 5e-5, "steps": [1, 2]}, "x": None},
            "optimizer": opt.state_dict(),
            "scheduler": {"last_epoch": 1},
        },
        os.path.join(out, "checkpoint.pth"),
    )


def rewrite(src, dst, edit):
    """Copies the zip `src` to `dst`, passing each (name, bytes) through `edit` (None drops it)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_STORED) as zout:
        for info in zin.infolist():
            data = edit(info.filename, zin.read(info.filename))
            if data is not None:
                zout.writestr(info.filename, data)


def save_corrupted(out):
    src = os.path.join(out, "contiguous.pth")
    rewrite(src, os.path.join(out, "no_pickle.pth"), lambda n, d: None if n.endswith("/data.pkl") else d)
    with zipfile.ZipFile(src) as z:
        names = z.namelist()
    # base is the first tensor pickled, so its storage is key 0.
    assert any(n.endswith("/data/0") for n in names), names
    rewrite(
        src,
        os.path.join(out, "truncated_storage.pth"),
        lambda n, d: d[:20] if n.endswith("/data/0") else d,
    )
    torch.save({"z": torch.tensor([1 + 2j, 3 - 1j], dtype=torch.complex64)}, os.path.join(out, "complex.pth"))


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else "tests/fixtures/pth"
    os.makedirs(out, exist_ok=True)
    save_contiguous(out)
    save_views(out)
    save_dtypes(out)
    save_checkpoint(out)
    save_corrupted(out)
    total = sum(os.path.getsize(os.path.join(out, f)) for f in os.listdir(out))
    print(f"wrote {sorted(os.listdir(out))} to {out} ({total} bytes), torch {torch.__version__}")


if __name__ == "__main__":
    main()
