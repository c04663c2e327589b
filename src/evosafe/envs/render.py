"""Top-down RGB frames of a TurtleBot3 arena, rasterised with NumPy (no display, no pygame).

Walls and obstacles are blue, the goal red (its reach radius shaded), the robot dark grey with a
yellow heading mark, and the lidar beams green up to the surface each one hit.
"""

from __future__ import annotations

import numpy as np

FLOOR = (236, 236, 232)
OBSTACLE = (40, 90, 200)
GOAL = (220, 30, 30)
GOAL_ZONE = (245, 185, 185)
BEAM = (60, 170, 80)
ROBOT = (45, 45, 45)
HEADING = (250, 210, 40)


def draw_topdown(half, cyl, box, pos, heading, goal, ranges, offsets, cfg, size=400):
    """Frame ``(size, size, 3)`` uint8 of one arena; world y points up in the image."""
    wall_px = max(2, size // 100)
    scale = (size - 2 * wall_px) / (2 * half)  # pixels per metre inside the walls
    img = np.empty((size, size, 3), dtype=np.uint8)
    img[:] = OBSTACLE
    img[wall_px:-wall_px, wall_px:-wall_px] = FLOOR
    centers = (np.arange(size) + 0.5 - size / 2) / scale
    x = centers[None, :]
    y = -centers[:, None]

    def paint(mask, color):
        img[mask] = color

    zone = (x - goal[0]) ** 2 + (y - goal[1]) ** 2 < cfg.goal_tolerance**2
    paint(zone, GOAL_ZONE)
    if len(cyl):
        m = (x[None] - cyl[:, 0, None, None]) ** 2 + (y[None] - cyl[:, 1, None, None]) ** 2 < cyl[:, 2, None, None] ** 2
        paint(m.any(axis=0), OBSTACLE)
    if len(box):
        rx = x[None] - box[:, 0, None, None]
        ry = y[None] - box[:, 1, None, None]
        cs, sn = box[:, 4, None, None], box[:, 5, None, None]
        m = (np.abs(cs * rx + sn * ry) <= box[:, 2, None, None]) & (np.abs(-sn * rx + cs * ry) <= box[:, 3, None, None])
        paint(m.any(axis=0), OBSTACLE)
    # beams: sample each ray at sub-pixel spacing up to its (clipped) range
    reach = np.clip(ranges, 0.0, cfg.lidar_max)
    s = np.linspace(0.0, 1.0, int(2 * cfg.lidar_max * scale))[None, :] * reach[:, None]
    ang = heading + offsets[:, None]
    bx = pos[0] + s * np.cos(ang)
    by = pos[1] + s * np.sin(ang)
    col = np.floor(bx * scale + size / 2).astype(int)
    row = np.floor(size / 2 - by * scale).astype(int)
    ok = (col >= 0) & (col < size) & (row >= 0) & (row < size)
    img[row[ok], col[ok]] = BEAM
    paint((x - goal[0]) ** 2 + (y - goal[1]) ** 2 < (0.35 * cfg.goal_tolerance) ** 2, GOAL)
    paint((x - pos[0]) ** 2 + (y - pos[1]) ** 2 < cfg.robot_radius**2, ROBOT)
    tip = np.linspace(0.0, cfg.robot_radius, max(2, int(cfg.robot_radius * scale)))
    hx = np.floor((pos[0] + tip * np.cos(heading)) * scale + size / 2).astype(int)
    hy = np.floor(size / 2 - (pos[1] + tip * np.sin(heading)) * scale).astype(int)
    for d in (-1, 0, 1):
        img[np.clip(hy + d, 0, size - 1), np.clip(hx, 0, size - 1)] = HEADING
        img[np.clip(hy, 0, size - 1), np.clip(hx + d, 0, size - 1)] = HEADING
    return img
