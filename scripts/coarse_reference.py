#!/usr/bin/env python3
"""Reference fixture for pica's BFS-parity coarsening (src/geometry/coarsen.rs).

Implements HOOD's coarse-edge construction (Grigorev et al. 2023, utils/coarse.py, described in
shared research note anchor-hood.md section 1.2) directly with networkx shortest paths, one
`shortest_path_length` call per candidate pair as HOOD does, on a small two-component mesh, and
writes the mesh, the graph centres (nx.center per component) and the coarse edges of three
levels to tests/fixtures/coarse_reference.json.

Differences from HOOD, all deliberate and matched by the Rust code:
  * each level's graph is rebuilt from its sorted edge list with nodes added in ascending order,
    so networkx's neighbour order is ascending (HOOD uses insertion order; only step 4 is
    order-dependent);
  * one BFS centre per connected component (the smallest-index node of nx.center), as HOOD's
    dev branch does; a missing path counts as an infinite distance (HOOD would raise).

Pinned environment:  python3 -m venv venv && venv/bin/pip install networkx==3.4.2
Run:                 venv/bin/python scripts/coarse_reference.py
"""

import json
import math
import os

import networkx as nx


def grid_with_hole(nx_, ny, hole):
    """Faces of an nx_ x ny vertex grid, alternating diagonals, minus the cells in `hole`."""
    faces = []
    vid = lambda i, j: j * nx_ + i
    for j in range(ny - 1):
        for i in range(nx_ - 1):
            if (i, j) in hole:
                continue
            a, b, c, d = vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1)
            if (i + j) % 2 == 0:
                faces += [[a, b, c], [a, c, d]]
            else:
                faces += [[a, b, d], [b, c, d]]
    return faces, nx_ * ny


def tube(ring, rows, offset):
    """An open cylinder of `rows` rings of `ring` vertices, indices starting at `offset`."""
    faces = []
    vid = lambda r, k: offset + r * ring + (k % ring)
    for r in range(rows - 1):
        for k in range(ring):
            a, b, c, d = vid(r, k), vid(r, k + 1), vid(r + 1, k + 1), vid(r + 1, k)
            faces += [[a, b, c], [a, c, d]]
    return faces, ring * rows


def sorted_graph(n, edges):
    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from(sorted(set(tuple(sorted(e)) for e in edges)))
    return g


def dist(g, a, b):
    try:
        return nx.shortest_path_length(g, source=a, target=b)
    except nx.NetworkXNoPath:
        return math.inf


def bfs_rows(g, centres, members):
    d = {}
    for c in centres:
        for v, k in nx.shortest_path_length(g, source=c).items():
            d.setdefault(v, k)
    while True:
        orphans = sorted(v for v in members if v not in d)
        if not orphans:
            return d
        for v, k in nx.shortest_path_length(g, source=orphans[0]).items():
            d.setdefault(v, k)


def subsample(g, d):
    nodes = sorted(g.nodes)
    odd = lambda v: v in d and d[v] % 2 == 1
    g2 = nx.Graph()
    g2.add_nodes_from(nodes)
    for i in nodes:
        if not odd(i):
            continue
        nb = list(g.neighbors(i))
        closer = [w for w in nb if d.get(w) == d[i] - 1]
        farther = [w for w in nb if d.get(w) == d[i] + 1]
        for a in closer:
            for b in farther:
                if a != b and dist(g, a, b) == 2:
                    g2.add_edge(a, b)
    g3 = nx.Graph()
    g3.add_nodes_from(nodes)
    g3.add_edges_from(g2.edges())
    for i in nodes:
        if not odd(i):
            continue
        nb = list(g.neighbors(i))
        if any(d.get(w) == d[i] + 1 for w in nb):
            continue
        closer = [w for w in nb if d.get(w) == d[i] - 1]
        for a in closer:
            for b in closer:
                if a != b and dist(g2, a, b) > 2:
                    g3.add_edge(a, b)
    for i in nodes:
        if i not in d or d[i] % 2 == 1:
            continue
        for a in list(g.neighbors(i)):
            if a in d and d[a] % 2 == 0 and dist(g3, a, i) > 2:
                g3.add_edge(a, i)
    return g3


def main():
    hole = {(6, 5), (7, 5), (6, 6), (12, 9)}
    f1, n1 = grid_with_hole(19, 15, hole)
    f2, n2 = tube(10, 9, n1)
    faces = f1 + f2
    n = n1 + n2
    edges = [(f[k], f[(k + 1) % 3]) for f in faces for k in range(3)]
    g = sorted_graph(n, edges)
    comps = sorted((sorted(c) for c in nx.connected_components(g)), key=lambda c: c[0])
    centers = [sorted(nx.center(g.subgraph(c))) for c in comps]
    centres = [c[0] for c in centers]
    members = set(range(n))
    levels = []
    for _ in range(3):
        d = bfs_rows(g, centres, members)
        members = {v for v in members if d[v] % 2 == 0}
        g3 = subsample(g, d)
        lvl = sorted(tuple(sorted(e)) for e in g3.edges())
        levels.append({"edges": [list(e) for e in lvl], "nodes": sorted(members)})
        g = sorted_graph(n, lvl)
    out = {
        "generator": "scripts/coarse_reference.py (networkx " + nx.__version__ + ")",
        "vertex_count": n,
        "faces": faces,
        "centers": centers,
        "levels": levels,
    }
    path = os.path.join(os.path.dirname(__file__), "..", "tests", "fixtures", "coarse_reference.json")
    with open(path, "w") as fh:
        json.dump(out, fh, separators=(",", ":"))
    print(path, [len(l["edges"]) for l in levels], [len(l["nodes"]) for l in levels], centers)


if __name__ == "__main__":
    main()
