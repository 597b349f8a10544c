"""Multi-plane bird's-eye-view projection of a scan (numpy only).

The grid is centred on the sensor, axis-aligned with the sensor frame: cell (row, col) covers
x in [-half + col * cell_m, ...), y in [-half + row * cell_m, ...), half = cells * cell_m / 2.
Input channels [C, H, W] with C = slices + 3:
- `slices` occupancy planes, log(1 + points) per height slice of the sensor-frame z range;
- the mean height of the column (normalised to [-1, 1] over the z range, 0 where empty);
- two coordinate planes (x / half, y / half of the cell centre), so the CNN knows where a cell
  lies relative to the sensor (scene coordinates depend on it).
Output cells are `stride` x `stride` input cells; each occupied output cell contributes one
correspondence: the mean sensor-frame point of its points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

OUTPUT_STRIDE = 4
MIN_POINTS_PER_CELL = 2


@dataclass(frozen=True)
class BevGrid:
    cells: int            # H = W, input cells per side
    cell_m: float         # metres per input cell
    z_min: float          # sensor-frame height range kept (m)
    z_max: float
    slices: int           # occupancy planes

    def __post_init__(self) -> None:
        if self.cells % (4 * OUTPUT_STRIDE) or self.cell_m <= 0 or self.z_max <= self.z_min:
            raise ValueError(f"invalid BEV grid {self}: cells must be a multiple of "
                             f"{4 * OUTPUT_STRIDE}, cell_m > 0, z_max > z_min")

    @property
    def channels(self) -> int:
        return self.slices + 3

    @property
    def half_m(self) -> float:
        return self.cells * self.cell_m / 2.0

    @property
    def output_cells(self) -> int:
        return self.cells // OUTPUT_STRIDE


@dataclass
class Projection:
    """features [C, H, W] float32; cell_index [K] flat output-cell indices (row * Wo + col);
    cell_points [K, 3] float64 mean sensor-frame point of each occupied output cell (m);
    cell_offsets [3, Ho, Wo] float32 the same means, normalised (x, y / half; z over its range),
    zero where empty; network input beside features."""

    features: np.ndarray
    cell_index: np.ndarray
    cell_points: np.ndarray
    cell_offsets: np.ndarray


def project(xyz: np.ndarray, grid: BevGrid) -> Projection:
    """Project sensor-frame points xyz [N, 3] (m) onto the grid; points outside it are dropped."""
    xyz = np.asarray(xyz, dtype=np.float32)
    h = grid.cells
    # integer cells in one pass; negatives and the far side both fail the unsigned bound check
    col = np.floor((xyz[:, 0] + grid.half_m) / grid.cell_m).astype(np.int64)
    row = np.floor((xyz[:, 1] + grid.half_m) / grid.cell_m).astype(np.int64)
    z_unit = (xyz[:, 2] - grid.z_min) / (grid.z_max - grid.z_min)
    keep = (col.astype(np.uint64) < h) & (row.astype(np.uint64) < h) & (z_unit >= 0) & (z_unit < 1)
    col, row, z_unit, kept = col[keep], row[keep], z_unit[keep], xyz[keep].astype(np.float64)
    flat = row * h + col
    level = np.minimum((z_unit * grid.slices).astype(np.int64), grid.slices - 1)
    features = np.zeros((grid.channels, h, h), dtype=np.float32)
    occupancy = np.bincount(level * h * h + flat, minlength=grid.slices * h * h)
    features[:grid.slices] = np.log1p(occupancy).reshape(grid.slices, h, h)
    count = np.bincount(flat, minlength=h * h)
    height_sum = np.bincount(flat, weights=2.0 * z_unit - 1.0, minlength=h * h)
    features[grid.slices] = (height_sum / np.maximum(count, 1)).reshape(h, h)
    centres = (np.arange(h) + 0.5) / h * 2.0 - 1.0
    features[grid.slices + 1] = centres[None, :]
    features[grid.slices + 2] = centres[:, None]

    w = grid.output_cells
    out_flat = (row // OUTPUT_STRIDE) * w + col // OUTPUT_STRIDE
    out_count = np.bincount(out_flat, minlength=w * w)
    sums = np.stack([np.bincount(out_flat, weights=kept[:, k], minlength=w * w) for k in range(3)], 1)
    cell_index = np.flatnonzero(out_count >= MIN_POINTS_PER_CELL)
    cell_points = sums[cell_index] / out_count[cell_index, None]
    offsets = np.zeros((3, w * w), dtype=np.float32)
    offsets[0, cell_index] = cell_points[:, 0] / grid.half_m
    offsets[1, cell_index] = cell_points[:, 1] / grid.half_m
    offsets[2, cell_index] = 2.0 * (cell_points[:, 2] - grid.z_min) / (grid.z_max - grid.z_min) - 1.0
    return Projection(features, cell_index, cell_points, offsets.reshape(3, w, w))
