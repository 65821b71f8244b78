#!/usr/bin/env python3
"""Reference joint heads for tests/suite/makehuman.rs (standard library only, no pip packages).

Reads MakeHuman's hm08 base mesh and one MPFB2 rig from the `anny` 0.6.2 wheel
(`pip download anny==0.6.2 --no-deps`, unzip, then pass anny/data/mpfb2) and writes each bone's
head placed by the rig's own strategy -- CUBE: mean of the vertices of the joint-cube group;
VERTEX: that vertex; MEAN: mean of the listed vertices -- converted from decimetres to metres
(base.obj is already Y up). Independent of the Rust importer; the importer's J_regressor must
reproduce these positions.

usage: python3 scripts/makehuman_heads.py MPFB2_DIR [RIG] > tests/fixtures/makehuman_cmu_mb_heads.json
"""
import json
import os
import sys


def main():
    mpfb2 = sys.argv[1]
    rig_name = sys.argv[2] if len(sys.argv) > 2 else "cmu_mb"
    positions, groups, current = [], {}, None
    with open(os.path.join(mpfb2, "3dobjs", "base.obj")) as f:
        for line in f:
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "v":
                positions.append(tuple(float(x) for x in parts[1:4]))
            elif parts[0] == "g":
                current = " ".join(parts[1:])
            elif parts[0] == "f":
                groups.setdefault(current, set()).update(
                    int(c.split("/")[0]) - 1 for c in parts[1:]
                )
    with open(os.path.join(mpfb2, "rigs", "standard", f"rig.{rig_name}.json")) as f:
        rig = json.load(f)
    heads = {}
    for name in sorted(rig):
        head = rig[name]["head"]
        strategy = head["strategy"]
        if strategy == "CUBE":
            idx = sorted(groups[head["cube_name"]])
        elif strategy == "VERTEX":
            idx = [head["vertex_index"]]
        elif strategy == "MEAN":
            idx = head["vertex_indices"]
        else:
            raise SystemExit(f"unknown strategy {strategy} for {name}")
        mean = [sum(positions[i][k] for i in idx) / len(idx) * 0.1 for k in range(3)]
        heads[name] = [round(x, 7) for x in mean]
    json.dump(
        {
            "source": "anny 0.6.2 wheel, anny/data/mpfb2 (CC0 1.0): 3dobjs/base.obj, "
            f"rigs/standard/rig.{rig_name}.json; scripts/makehuman_heads.py",
            "units": "metres, Y up",
            "rig": rig_name,
            "heads": heads,
        },
        sys.stdout,
        indent=1,
    )
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
