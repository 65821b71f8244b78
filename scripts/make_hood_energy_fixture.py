#!/usr/bin/env python3
"""Reference values of pica's HOOD cloth energies on a fixed small scene (independent numpy code).

Pinned: Python >= 3.10, numpy == 2.2.6.
    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install numpy==2.2.6
    /tmp/venv/bin/python scripts/make_hood_energy_fixture.py tests/fixtures/cloth/hood_energy.npz

Scene: a 4x4 cloth grid bent on a cylinder (curved rest), resting near a 3x3 body patch with a bump;
the body moves between t and t+1, the cloth candidate x(t+1) is stretched, bent and pushed into the
body so every term is non-zero. Formulas follow HOOD (research note anchor-hood.md section 4):
StVK membrane (4.1), dihedral bending with rest-mesh and flat rest angles (4.2), inertia (4.3),
gravity (4.4), cubic collision at the closest body point (4.5, pica's closest point instead of the
centroid; the centroid variant is written too), friction (4.6) with pica's documented decisions
(true-distance mask at time t, no floor factor, body frames (t, t+1), normalised mean normal,
smoothed slip norm). The closest-point query here projects on the plane and falls back to the
three edge segments, a different algorithm from the Rust one. The gradient of the total w.r.t.
x(t+1) is a central finite difference in float64.
"""
import sys

import numpy as np

H = 4.7e-4
G = 9.81
DT = 1.0 / 30.0
EPS_COLL = 2e-3
W_COLL = 5e5
MU_FRIC = 0.5
R_FRIC = 3e-3
ETA = 1e-6
MATERIAL = np.array([0.20022, 23600.0, 44400.0, 3.9625778333333325e-05])  # density, mu, lambda, k


def grid_faces(n):
    faces = []
    for i in range(n - 1):
        for j in range(n - 1):
            v00, v10, v01, v11 = i * n + j, (i + 1) * n + j, i * n + j + 1, (i + 1) * n + j + 1
            faces += [[v00, v10, v11], [v00, v11, v01]]
    return np.array(faces, dtype=np.int64)


def cloth_rest():
    n, r = 4, 0.08
    pts = []
    for i in range(n):
        for j in range(n):
            u = i / (n - 1) * 0.1 - 0.05
            w = j / (n - 1) * 0.1 - 0.05
            pts.append([r * np.sin(u / r), r * (1 - np.cos(u / r)) + 1e-3, w])
    return np.array(pts)


def body_frames():
    n = 3
    pts = []
    for i in range(n):
        for j in range(n):
            pts.append([i / (n - 1) * 0.16 - 0.08, 0.0, j / (n - 1) * 0.16 - 0.08])
    y_t = np.array(pts)
    y_t[4, 1] = 2e-3  # bump at the centre
    y_next = y_t + np.array([1e-3, 5e-4, -3e-4])
    y_next[4, 1] += 5e-4
    faces = []
    for i in range(n - 1):
        for j in range(n - 1):
            v00, v10, v01, v11 = i * n + j, (i + 1) * n + j, i * n + j + 1, (i + 1) * n + j + 1
            faces += [[v00, v01, v11], [v00, v11, v10]]  # normals +y
    return y_t, y_next, np.array(faces, dtype=np.int64)


def rest_data(x, f):
    e0 = x[f[:, 0]] - x[f[:, 2]]
    e1 = x[f[:, 1]] - x[f[:, 2]]
    c = np.cross(e0, e1)
    area = 0.5 * np.linalg.norm(c, axis=1)
    b0 = e0 / np.linalg.norm(e0, axis=1, keepdims=True)
    b1 = np.cross(c, e0)
    b1 /= np.linalg.norm(b1, axis=1, keepdims=True)
    dm = np.stack([np.stack([(e0 * b0).sum(1), (e1 * b0).sum(1)], 1),
                   np.stack([(e0 * b1).sum(1), (e1 * b1).sum(1)], 1)], 1)  # [F, 2, 2]
    dm_inv = np.linalg.inv(dm)
    vertex_area = np.zeros(len(x))
    for k in range(3):
        np.add.at(vertex_area, f[:, k], area / 3)
    return dm_inv, area, vertex_area


def hinges(f):
    edge_faces = {}
    for fi, face in enumerate(f):
        for k in range(3):
            a, b = int(face[k]), int(face[(k + 1) % 3])
            edge_faces.setdefault((min(a, b), max(a, b)), []).append(fi)
    out = [(e, fs[:2]) for e, fs in sorted(edge_faces.items()) if len(fs) >= 2]
    return np.array([e for e, _ in out]), np.array([fs for _, fs in out])


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def face_normals(x, f):
    return unit(np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]]))


def dihedral(x, f, he, hf):
    n = face_normals(x, f)
    n0, n1 = n[hf[:, 0]], n[hf[:, 1]]
    e = x[he[:, 1]] - x[he[:, 0]]
    l = np.linalg.norm(e, axis=1)
    sin = (e / l[:, None] * np.cross(n0, n1)).sum(1)
    cos = (n0 * n1).sum(1)
    return np.arctan2(sin, cos), l


def stretching(x, f, dm_inv, area, mu, lam):
    ds = np.stack([x[f[:, 0]] - x[f[:, 2]], x[f[:, 1]] - x[f[:, 2]]], axis=2)  # [F, 3, 2]
    F = ds @ dm_inv
    Gs = 0.5 * (np.transpose(F, (0, 2, 1)) @ F - np.eye(2))
    tr = Gs[:, 0, 0] + Gs[:, 1, 1]
    S = mu * Gs + 0.5 * lam * tr[:, None, None] * np.eye(2)
    psi = np.trace(np.transpose(S, (0, 2, 1)) @ Gs, axis1=1, axis2=2)
    return (area * H * psi).sum()


def bending(x, f, he, hf, area, k, rest_angle):
    theta, l = dihedral(x, f, he, hf)
    a = area[hf[:, 0]] + area[hf[:, 1]]
    return (k * l ** 2 / (4 * a) * (theta - rest_angle) ** 2 / 2).sum()


def closest_on_segment(p, a, b):
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return a + t * (b - a), t


def closest_point(p, a, b, c):
    """Barycentrics of the closest point: plane projection if inside, else the best edge point."""
    m = np.array([[np.dot(b - a, b - a), np.dot(b - a, c - a)],
                  [np.dot(b - a, c - a), np.dot(c - a, c - a)]])
    rhs = np.array([np.dot(p - a, b - a), np.dot(p - a, c - a)])
    v, w = np.linalg.solve(m, rhs)
    if v >= 0 and w >= 0 and v + w <= 1:
        return np.array([1 - v - w, v, w])
    best = None
    for (i, j) in [(0, 1), (1, 2), (2, 0)]:
        corners = [a, b, c]
        q, t = closest_on_segment(p, corners[i], corners[j])
        d = np.linalg.norm(q - p)
        if best is None or d < best[0]:
            bary = np.zeros(3)
            bary[i], bary[j] = 1 - t, t
            best = (d, bary)
    return best[1]


def correspondence(points, y, fb):
    face, bary, dist = [], [], []
    for p in points:
        best = None
        for fi, tri in enumerate(fb):
            a, b, c = y[tri]
            wts = closest_point(p, a, b, c)
            d = np.linalg.norm(wts[0] * a + wts[1] * b + wts[2] * c - p)
            if best is None or d < best[0]:
                best = (d, fi, wts)
        dist.append(best[0])
        face.append(best[1])
        bary.append(best[2])
    return np.array(face), np.array(bary), np.array(dist)


def centroid_correspondence(points, y, fb):
    cents = y[fb].mean(axis=1)
    d = np.linalg.norm(points[:, None, :] - cents[None], axis=2)
    face = d.argmin(axis=1)
    return face, np.full((len(points), 3), 1 / 3), d.min(axis=1)


def paired(y, fb, face, bary):
    tri = y[fb[face]]  # [V, 3, 3]
    pts = (tri * bary[:, :, None]).sum(1)
    n = unit(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    return pts, n


def collision(x, y, fb, face, bary, eps=EPS_COLL, weight=W_COLL):
    c, n = paired(y, fb, face, bary)
    d = ((x - c) * n).sum(1)
    return weight * (np.maximum(eps - d, 0) ** 3).sum()


def friction(x_next, x_t, y_t, y_next, fb, face, bary, dist, mass):
    c_t, n_t = paired(y_t, fb, face, bary)
    c_n, n_n = paired(y_next, fb, face, bary)
    delta = x_next - (x_t + (c_n - c_t))
    n = unit(n_t + n_n)
    tang = delta - (delta * n).sum(1, keepdims=True) * n
    slip = np.sqrt((tang ** 2).sum(1) + ETA ** 2) - ETA
    mask = (dist < R_FRIC).astype(float)
    return (MU_FRIC * mass * G * mask * slip).sum()


def main(out):
    rest = cloth_rest()
    f = grid_faces(4)
    y_t, y_next, fb = body_frames()
    dm_inv, area, vertex_area = rest_data(rest, f)
    he, hf = hinges(f)
    rest_angle, _ = dihedral(rest, f, he, hf)
    density, mu, lam, k = MATERIAL
    mass = density * vertex_area

    idx = np.arange(len(rest), dtype=float)
    x_t = rest + 1e-4 * np.stack([np.sin(idx), np.cos(2 * idx), np.sin(3 * idx + 1)], 1)
    v_t = np.stack([5e-4 * np.sin(0.7 * idx), -1e-3 + 2e-4 * np.cos(idx), 3e-4 * np.cos(1.3 * idx)], 1)
    x_next = x_t + v_t
    x_next[:, 0] *= 1.03  # stretch
    x_next[:, 1] += 2e-3 * np.cos(idx) - 2.5e-3 * np.exp(-((x_next[:, 0] / 0.03) ** 2))  # bend, push in
    x_next[:, 2] += 1e-3 * np.sin(2 * idx)

    face, bary, dist = correspondence(x_t, y_t, fb)
    cface, cbary, cdist = centroid_correspondence(x_t, y_t, fb)

    def terms(xn):
        return np.array([
            stretching(xn, f, dm_inv, area, mu, lam),
            bending(xn, f, he, hf, area, k, rest_angle),
            (mass * ((xn - (x_t + v_t)) ** 2).sum(1)).sum() / (2 * DT ** 2),
            (mass * G * xn[:, 1]).sum(),
            collision(xn, y_next, fb, face, bary),
            friction(xn, x_t, y_t, y_next, fb, face, bary, dist, mass),
        ])

    t = terms(x_next)
    assert np.all(t != 0), t
    grad = np.zeros_like(x_next)
    step = 1e-7
    for i in range(x_next.shape[0]):
        for c in range(3):
            xp = x_next.copy()
            xm = x_next.copy()
            xp[i, c] += step
            xm[i, c] -= step
            grad[i, c] = (terms(xp).sum() - terms(xm).sum()) / (2 * step)

    signed_next = ((x_next - paired(y_next, fb, face, bary)[0]) * paired(y_next, fb, face, bary)[1]).sum(1)
    np.savez_compressed(
        out,
        rest=rest, faces=f, body_t=y_t, body_next=y_next, body_faces=fb,
        x_t=x_t, v_t=v_t, x_next=x_next, material=MATERIAL,
        dm_inv=dm_inv.reshape(-1, 4), face_area=area, vertex_area=vertex_area,
        hinge_edge=he, hinge_faces=hf, rest_angle=rest_angle,
        corr_face=face, corr_bary=bary, corr_dist=dist,
        centroid_face=cface, centroid_dist=cdist,
        signed_distance_next=signed_next,
        energies=t,  # stretching, bending (rest-mesh angles), inertia, gravity, collision, friction
        bending_flat=bending(x_next, f, he, hf, area, k, 0.0),
        collision_centroid=collision(x_next, y_next, fb, cface, cbary),
        grad_total=grad,
    )
    print("energies", t, "flat bending", bending(x_next, f, he, hf, area, k, 0.0))
    print("friction mask", int((dist < R_FRIC).sum()), "penetrating", int((signed_next < EPS_COLL).sum()))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "tests/fixtures/cloth/hood_energy.npz")
