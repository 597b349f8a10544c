"""Triangle-mesh primitives as plain numpy arrays (vertices (V, 3) float64, triangles (T, 3) int32).

Worlds are assembled from these and handed to open3d's RaycastingScene in one go per class of
object, so the scene build stays cheap. All coordinates are metres in the world frame (z up).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class MeshBuilder:
    """Accumulates triangles of one object class (e.g. all buildings)."""

    vertices: list[np.ndarray] = field(default_factory=list)
    triangles: list[np.ndarray] = field(default_factory=list)
    _count: int = 0

    def add(self, vertices: np.ndarray, triangles: np.ndarray) -> None:
        self.vertices.append(np.asarray(vertices, dtype=np.float64))
        self.triangles.append(np.asarray(triangles, dtype=np.int64) + self._count)
        self._count += len(vertices)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        if not self.vertices:
            return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)
        return (np.concatenate(self.vertices).astype(np.float32),
                np.concatenate(self.triangles).astype(np.uint32))

    def __len__(self) -> int:
        return sum(len(t) for t in self.triangles)


_BOX_TRIANGLES = np.array([
    [0, 2, 1], [0, 3, 2],  # bottom
    [4, 5, 6], [4, 6, 7],  # top
    [0, 1, 5], [0, 5, 4],
    [1, 2, 6], [1, 6, 5],
    [2, 3, 7], [2, 7, 6],
    [3, 0, 4], [3, 4, 7],
])


def box(center_xy: tuple[float, float], size_xy: tuple[float, float], z0: float, z1: float,
        yaw: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """An oriented box: footprint centred at center_xy with extents size_xy (m), rotated by yaw (rad)
    about z, spanning heights z0..z1 (m)."""
    hx, hy = size_xy[0] / 2.0, size_xy[1] / 2.0
    corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s = np.cos(yaw), np.sin(yaw)
    xy = corners @ np.array([[c, s], [-s, c]]) + np.asarray(center_xy)
    v = np.vstack([np.column_stack([xy, np.full(4, z0)]), np.column_stack([xy, np.full(4, z1)])])
    return v, _BOX_TRIANGLES.copy()


def cylinder(center_xy: tuple[float, float], radius: float, z0: float, z1: float,
             sides: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """A vertical prism with `sides` faces approximating a cylinder (m), with caps."""
    a = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    ring = np.column_stack([np.cos(a) * radius + center_xy[0], np.sin(a) * radius + center_xy[1]])
    v = np.vstack([np.column_stack([ring, np.full(sides, z0)]),
                   np.column_stack([ring, np.full(sides, z1)]),
                   [[center_xy[0], center_xy[1], z0], [center_xy[0], center_xy[1], z1]]])
    tris = []
    for i in range(sides):
        j = (i + 1) % sides
        tris += [[i, j, sides + j], [i, sides + j, sides + i],
                 [2 * sides, j, i], [2 * sides + 1, sides + i, sides + j]]
    return v, np.array(tris)


def _icosahedron() -> tuple[np.ndarray, np.ndarray]:
    t = (1.0 + 5 ** 0.5) / 2.0
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
                  [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
                  [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    return v / np.linalg.norm(v, axis=1, keepdims=True), f


_ICO = _icosahedron()


def blob(center: tuple[float, float, float], radii: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """A low-poly ellipsoid (icosahedron, 20 faces) with semi-axes `radii` (m): tree crowns, heads."""
    v, f = _ICO
    return v * np.asarray(radii) + np.asarray(center), f.copy()


def ground_plane(x0: float, y0: float, x1: float, y1: float, z: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A flat rectangle at height z (two triangles, facing up)."""
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])
    return v, np.array([[0, 1, 2], [0, 2, 3]])
