"""Exact 2-D ray casting and clearance against a square room, cylinders and rotated boxes.

Geometry of ``N`` arenas is held in arrays (no Python objects per obstacle):

* the room is the square ``[-half, half]^2`` bounded by four walls;
* ``cyl``: ``(N, Kc, 3)`` rows ``(x, y, radius)``;
* ``box``: ``(N, Kb, 6)`` rows ``(x, y, half_x, half_y, cos yaw, sin yaw)``.

Two implementations of each query are kept on purpose: the compiled kernels (numba, one pass over
envs x beams x obstacles in machine code) are the fast path used by the simulator; the NumPy
versions broadcast the same formulas over whole arrays and serve as the independent reference the
tests compare against.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_INF = np.inf


@numba.njit(cache=True, fastmath=False)
def _ray_hit(ox, oy, dx, dy, half, cyl, box):
    """Distance along the unit ray (ox, oy) + t (dx, dy) to the first surface (one arena)."""
    t = np.inf
    if dx > 1e-12:
        t = min(t, (half - ox) / dx)
    elif dx < -1e-12:
        t = min(t, (-half - ox) / dx)
    if dy > 1e-12:
        t = min(t, (half - oy) / dy)
    elif dy < -1e-12:
        t = min(t, (-half - oy) / dy)
    for k in range(cyl.shape[0]):
        ex = ox - cyl[k, 0]
        ey = oy - cyl[k, 1]
        b = dx * ex + dy * ey
        c = ex * ex + ey * ey - cyl[k, 2] * cyl[k, 2]
        disc = b * b - c
        if disc >= 0.0:
            s = math.sqrt(disc)
            t1 = -b - s
            if t1 >= 0.0:
                if t1 < t:
                    t = t1
            elif -b + s >= 0.0:  # origin inside the cylinder
                t = 0.0
    for k in range(box.shape[0]):
        cs = box[k, 4]
        sn = box[k, 5]
        rx = ox - box[k, 0]
        ry = oy - box[k, 1]
        px = cs * rx + sn * ry
        py = -sn * rx + cs * ry
        qx = cs * dx + sn * dy
        qy = -sn * dx + cs * dy
        tmin = -np.inf
        tmax = np.inf
        hx = box[k, 2]
        hy = box[k, 3]
        if abs(qx) < 1e-12:
            if abs(px) > hx:
                continue
        else:
            a1 = (-hx - px) / qx
            a2 = (hx - px) / qx
            tmin = max(tmin, min(a1, a2))
            tmax = min(tmax, max(a1, a2))
        if abs(qy) < 1e-12:
            if abs(py) > hy:
                continue
        else:
            a1 = (-hy - py) / qy
            a2 = (hy - py) / qy
            tmin = max(tmin, min(a1, a2))
            tmax = min(tmax, max(a1, a2))
        if tmax >= tmin and tmax >= 0.0:
            hit = tmin if tmin > 0.0 else 0.0
            if hit < t:
                t = hit
    return t


@numba.njit(cache=True)
def cast_rays(px, py, heading, offsets, half, cyl, box, out):
    """Fill ``out[n, b]`` with the hit distance of beam ``b`` of robot ``n`` (unclipped)."""
    for n in range(px.shape[0]):
        for b in range(offsets.shape[0]):
            a = heading[n] + offsets[b]
            out[n, b] = _ray_hit(px[n], py[n], math.cos(a), math.sin(a), half, cyl[n], box[n])
    return out


@numba.njit(cache=True)
def clearance(px, py, half, cyl, box, out):
    """Fill ``out[n]`` with the signed distance from point n to the nearest wall or obstacle."""
    for n in range(px.shape[0]):
        x = px[n]
        y = py[n]
        d = min(half - abs(x), half - abs(y))
        for k in range(cyl.shape[1]):
            ex = x - cyl[n, k, 0]
            ey = y - cyl[n, k, 1]
            d = min(d, math.sqrt(ex * ex + ey * ey) - cyl[n, k, 2])
        for k in range(box.shape[1]):
            rx = x - box[n, k, 0]
            ry = y - box[n, k, 1]
            lx = abs(box[n, k, 4] * rx + box[n, k, 5] * ry) - box[n, k, 2]
            ly = abs(-box[n, k, 5] * rx + box[n, k, 4] * ry) - box[n, k, 3]
            outside = math.sqrt(max(lx, 0.0) ** 2 + max(ly, 0.0) ** 2)
            d = min(d, outside + min(max(lx, ly), 0.0))
        out[n] = d
    return out


# ----------------------------------------------------------------------------------------------
# NumPy references: the same formulas, broadcast over (N, beams, obstacles).


def cast_rays_numpy(px, py, heading, offsets, half, cyl, box):
    ang = heading[:, None] + offsets[None, :]
    dx, dy = np.cos(ang), np.sin(ang)
    ox, oy = px[:, None], py[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(dx > 1e-12, (half - ox) / dx, np.where(dx < -1e-12, (-half - ox) / dx, _INF))
        ty = np.where(dy > 1e-12, (half - oy) / dy, np.where(dy < -1e-12, (-half - oy) / dy, _INF))
        t = np.minimum(tx, ty)
        if cyl.shape[1]:
            ex = ox[..., None] - cyl[:, None, :, 0]
            ey = oy[..., None] - cyl[:, None, :, 1]
            b = dx[..., None] * ex + dy[..., None] * ey
            c = ex**2 + ey**2 - cyl[:, None, :, 2] ** 2
            disc = b**2 - c
            s = np.sqrt(np.maximum(disc, 0.0))
            t1 = -b - s
            hit = np.where(t1 >= 0, t1, np.where(-b + s >= 0, 0.0, _INF))
            t = np.minimum(t, np.where(disc >= 0, hit, _INF).min(axis=-1))
        if box.shape[1]:
            cs, sn = box[:, None, :, 4], box[:, None, :, 5]
            rx = ox[..., None] - box[:, None, :, 0]
            ry = oy[..., None] - box[:, None, :, 1]
            lpx, lpy = cs * rx + sn * ry, -sn * rx + cs * ry
            qx = cs * dx[..., None] + sn * dy[..., None]
            qy = -sn * dx[..., None] + cs * dy[..., None]
            shape = np.broadcast_shapes(lpx.shape, qx.shape)
            tmin = np.full(shape, -_INF)
            tmax = np.full(shape, _INF)
            miss = np.zeros(shape, bool)
            for p, q, h in ((lpx, qx, box[:, None, :, 2]), (lpy, qy, box[:, None, :, 3])):
                par = np.abs(q) < 1e-12
                miss |= par & (np.abs(p) > h)
                a1, a2 = (-h - p) / q, (h - p) / q
                tmin = np.where(par, tmin, np.maximum(tmin, np.minimum(a1, a2)))
                tmax = np.where(par, tmax, np.minimum(tmax, np.maximum(a1, a2)))
            ok = ~miss & (tmax >= tmin) & (tmax >= 0)
            t = np.minimum(t, np.where(ok, np.maximum(tmin, 0.0), _INF).min(axis=-1))
    return t


def clearance_numpy(px, py, half, cyl, box):
    d = np.minimum(half - np.abs(px), half - np.abs(py))
    if cyl.shape[1]:
        dc = np.hypot(px[:, None] - cyl[..., 0], py[:, None] - cyl[..., 1]) - cyl[..., 2]
        d = np.minimum(d, dc.min(axis=1))
    if box.shape[1]:
        rx, ry = px[:, None] - box[..., 0], py[:, None] - box[..., 1]
        lx = np.abs(box[..., 4] * rx + box[..., 5] * ry) - box[..., 2]
        ly = np.abs(-box[..., 5] * rx + box[..., 4] * ry) - box[..., 3]
        db = np.hypot(np.maximum(lx, 0), np.maximum(ly, 0)) + np.minimum(np.maximum(lx, ly), 0)
        d = np.minimum(d, db.min(axis=1))
    return d
