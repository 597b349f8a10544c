"""synthetic-room: the indoor analogue of vReLoc.

A 5 m x 4 m room (x 0..5, y 0..4, ceiling 2.6 m) with furniture placed asymmetrically (table,
cabinet, shelf, pillar, boxes, a ceiling duct, a radiator). A robot carrying an HDL-32E-like
LiDAR 0.6 m above the floor drives forward and back and turns in place. 18 sequences seq-01..18:
01-10 static, 11-15 one person walking, 16-18 two persons. Splits as the paper: map/training
03, 12, 15, 16; query/test 05, 06, 07, 14; validation 13 (one person walking, in neither).
World frame: x, y on the floor, z up, metres.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field

from locbench.config import StrictModel, build_config
from locbench.sim import meshes as M
from locbench.geometry import xyzrpy_to_matrix
from locbench.progress import progress_bar
from locbench.sim.render import render_sequence

WORLD = "synthetic-room"
ROOM_X, ROOM_Y, ROOM_Z = 5.0, 4.0, 2.6
SPLITS = {"map": ["seq-03", "seq-12", "seq-15", "seq-16"], "validation": ["seq-13"],
          "query": ["seq-05", "seq-06", "seq-07", "seq-14"]}
# Furniture: (centre x, centre y, size x, size y, z0, z1) in metres.
FURNITURE = {
    "table": [(1.3, 2.9, 1.4, 0.8, 0.0, 0.75)],
    "cabinet": [(4.7, 0.55, 0.5, 0.9, 0.0, 1.9), (0.3, 0.4, 0.5, 0.6, 0.0, 1.1)],
    "shelf": [(2.6, 3.8, 1.6, 0.35, 0.0, 1.5)],
    "pillar": [(3.5, 2.3, 0.3, 0.3, 0.0, ROOM_Z)],
    "boxes": [(0.45, 1.6, 0.5, 0.5, 0.0, 0.45), (4.55, 3.4, 0.45, 0.45, 0.0, 0.9),
              (2.0, 0.3, 0.9, 0.3, 0.3, 0.9)],
    "duct": [(2.0, 1.6, 1.6, 0.25, 2.35, ROOM_Z)],
}


ROOM_SWEEP_PERIOD_S = 0.1  # a 10 Hz spinning LiDAR (frames are 0.2 s or 1 s apart)


class RoomParams(StrictModel):
    sequences: int = Field(18, ge=1, le=18)
    frames_per_sequence: int = Field(120, ge=2)
    frame_interval_s: float = Field(0.2, gt=0)
    azimuth_steps: int = Field(1800, ge=90, le=4000)
    sensor_height_m: float = Field(0.6, ge=0.2, le=2.0)
    speed_mps: float = Field(0.35, gt=0)
    turn_rate_deg_s: float = Field(40.0, gt=0)
    person_speed_mps: float = Field(0.9, gt=0)
    range_noise_m: float = 0.01
    dropout: float = Field(0.02, ge=0, lt=1)
    rolling_shutter: bool = Field(False, description="motion-distorted scans: each sweep turns once in "
                                  "ROOM_SWEEP_PERIOD_S from the frame's stamp; scans carry per-point time")


SIZES: dict[str, dict[str, Any]] = {
    "quick": {"frames_per_sequence": 16, "frame_interval_s": 1.0, "azimuth_steps": 600},
    "default": {},
}


def room_params(size: str = "default", overrides: dict[str, Any] | None = None) -> RoomParams:
    if size not in SIZES:
        from locbench.errors import ConfigError

        raise ConfigError(f"synthetic-room: unknown size {size!r}; sizes: {', '.join(SIZES)}")
    return build_config(RoomParams, {**SIZES[size], **(overrides or {})},
                        where=f"synthetic-room parameters (size {size!r})")


def persons_in(sequence_number: int) -> int:
    """vReLoc's scheme: 01-10 static, 11-15 one person walking, 16-18 two persons."""
    return 0 if sequence_number <= 10 else 1 if sequence_number <= 15 else 2


def room_meshes() -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], dict[str, float]]:
    walls = M.MeshBuilder()
    t = 0.1
    walls.add(*M.box((ROOM_X / 2, -t / 2), (ROOM_X + 2 * t, t), 0.0, ROOM_Z))
    walls.add(*M.box((ROOM_X / 2, ROOM_Y + t / 2), (ROOM_X + 2 * t, t), 0.0, ROOM_Z))
    walls.add(*M.box((-t / 2, ROOM_Y / 2), (t, ROOM_Y), 0.0, ROOM_Z))
    walls.add(*M.box((ROOM_X + t / 2, ROOM_Y / 2), (t, ROOM_Y), 0.0, ROOM_Z))
    # a door recess and a radiator break the walls' symmetry
    walls.add(*M.box((ROOM_X - 0.04, 2.0), (0.08, 0.9), 0.0, 2.05))
    walls.add(*M.box((1.2, 0.05), (1.0, 0.1), 0.15, 0.75))
    floor, ceiling = M.MeshBuilder(), M.MeshBuilder()
    floor.add(*M.ground_plane(-0.2, -0.2, ROOM_X + 0.2, ROOM_Y + 0.2, 0.0))
    v, tri = M.ground_plane(-0.2, -0.2, ROOM_X + 0.2, ROOM_Y + 0.2, ROOM_Z)
    ceiling.add(v, tri[:, ::-1])
    meshes = {"walls": walls.arrays(), "floor": floor.arrays(), "ceiling": ceiling.arrays()}
    albedo = {"walls": 0.6, "floor": 0.3, "ceiling": 0.7}
    for i, (name, items) in enumerate(FURNITURE.items()):
        b = M.MeshBuilder()
        for cx, cy, sx, sy, z0, z1 in items:
            b.add(*M.box((cx, cy), (sx, sy), z0, z1))
        meshes[name] = b.arrays()
        albedo[name] = 0.25 + 0.1 * i
    return meshes, albedo


def is_free(xy: np.ndarray, clearance: float) -> bool:
    """Whether a disc of radius `clearance` (m) at xy is inside the room and clear of furniture."""
    x, y = float(xy[0]), float(xy[1])
    if not (clearance <= x <= ROOM_X - clearance and clearance <= y <= ROOM_Y - clearance):
        return False
    for items in FURNITURE.values():
        for cx, cy, sx, sy, z0, _ in items:
            if z0 > 1.0:
                continue
            if abs(x - cx) < sx / 2 + clearance and abs(y - cy) < sy / 2 + clearance:
                return False
    return True


def plan_robot(params: RoomParams, rng: np.random.Generator) -> np.ndarray:
    """(K, 4) rows x, y, yaw (rad), t (s): forward drives, partial reversing and turns in place."""
    clearance = 0.35
    while True:
        xy = rng.uniform([0.4, 0.4], [ROOM_X - 0.4, ROOM_Y - 0.4])
        if is_free(xy, clearance):
            break
    yaw = rng.uniform(-np.pi, np.pi)
    dt = params.frame_interval_s
    step = params.speed_mps * dt
    turn_step = np.deg2rad(params.turn_rate_deg_s) * dt
    rows = [(xy[0], xy[1], yaw)]
    n = params.frames_per_sequence
    while len(rows) < n:
        # turn in place towards a random heading
        target = yaw + rng.uniform(-np.pi, np.pi)
        while abs(target - yaw) > 1e-9 and len(rows) < n:
            yaw += float(np.clip(target - yaw, -turn_step, turn_step))
            rows.append((xy[0], xy[1], yaw))
        # drive forward until the planned distance or an obstacle, then back up a little
        distance = rng.uniform(0.8, 2.5)
        driven = 0.0
        direction = np.array([np.cos(yaw), np.sin(yaw)])
        while driven < distance and len(rows) < n and is_free(xy + direction * step, clearance):
            xy = xy + direction * step
            driven += step
            rows.append((xy[0], xy[1], yaw))
        back = rng.uniform(0.2, 0.7) * driven
        backed = 0.0
        while backed < back and len(rows) < n and is_free(xy - direction * step, clearance):
            xy = xy - direction * step
            backed += step
            rows.append((xy[0], xy[1], yaw))
    out = np.asarray(rows[:n], dtype=np.float64)
    return np.column_stack([out, np.arange(n) * dt])


def plan_person(duration: float, params: RoomParams, rng: np.random.Generator, dt: float) -> np.ndarray:
    """A walking person's xy (K, 2) at times 0, dt, 2 dt ... covering `duration` (s)."""
    def random_free():
        while True:
            p = rng.uniform([0.3, 0.3], [ROOM_X - 0.3, ROOM_Y - 0.3])
            if is_free(p, 0.25):
                return p

    pos, goal = random_free(), random_free()
    out = []
    for _ in range(int(np.ceil(duration / dt)) + 1):
        out.append(pos.copy())
        remaining = dt * params.person_speed_mps
        while remaining > 1e-9:
            d = goal - pos
            dist = float(np.linalg.norm(d))
            if dist <= remaining:
                pos, remaining, goal = goal.copy(), remaining - dist, random_free()
            else:
                candidate = pos + d / dist * remaining
                if not is_free(candidate, 0.2):
                    goal = random_free()
                    break
                pos, remaining = candidate, 0.0
    return np.asarray(out)


def generate_room(folder: Path, params: RoomParams, seed: int, *, progress: bool = False) -> dict[str, Any]:
    """Write the sequences of synthetic-room into `folder`; returns the dataset metadata."""
    from locbench.environments import retrieval_radii
    from locbench.datasets.folder import write_manifest
    from locbench.sim.lidar import LidarModel, MeshScene, ScanEffects
    from locbench.sim.town import add_person
    from locbench.types import Splits

    meshes, albedo = room_meshes()
    scene = MeshScene(meshes, albedo)
    lidar = LidarModel(azimuth_steps=params.azimuth_steps, min_range_m=0.3, max_range_m=30.0)
    effects = ScanEffects(params.range_noise_m, params.dropout)
    names = [f"seq-{i:02d}" for i in range(1, params.sequences + 1)]
    total = params.sequences * params.frames_per_sequence
    seq_meta: dict[str, dict[str, Any]] = {}
    counts_all: list[int] = []
    with progress_bar(total, progress, WORLD) as bar:
        for number, name in enumerate(names, start=1):
            rng = np.random.default_rng([seed, 10, number])
            robot = plan_robot(params, rng)
            z = params.sensor_height_m + rng.normal(0, 0.003, len(robot))
            tilt = np.deg2rad(rng.normal(0, 0.3, (len(robot), 2)))
            poses = np.stack([xyzrpy_to_matrix((r[0], r[1], z[k], tilt[k, 0], tilt[k, 1], r[2]))
                              for k, r in enumerate(robot)])
            times = robot[:, 3]
            persons = [plan_person(float(times[-1]), params, rng, params.frame_interval_s)
                       for _ in range(persons_in(number))]

            def dynamic(k: int, persons=persons, robot=robot):
                b = M.MeshBuilder()
                centers = []
                for track in persons:
                    p = track[min(k, len(track) - 1)].copy()
                    d = p - robot[k, :2]
                    dist = float(np.linalg.norm(d))
                    if dist < 0.6:  # a person steps around the robot rather than through it
                        p = robot[k, :2] + (d / dist if dist > 1e-6 else np.array([1.0, 0.0])) * 0.6
                    add_person(b, p, 1.75)
                    centers.append(p)
                meshes = {"person": b.arrays()} if len(b) else {}
                return meshes, np.asarray(centers, float).reshape(-1, 2), np.full(len(centers), 0.3)

            counts = render_sequence(folder / name, poses, times, lidar, [scene], dynamic,
                                     {"person": 0.4}, effects, rng, bar.update,
                                     ROOM_SWEEP_PERIOD_S if params.rolling_shutter else None)
            counts_all += counts
            role = next((r for r, ns in SPLITS.items() if name in ns), "unused")
            seq_meta[name] = {"environment": "indoor", "role": role, "persons": persons_in(number),
                              "scans": len(poses)}
    present = set(names)
    splits = Splits(*(tuple(n for n in SPLITS[r] if n in present) or tuple(names[:1])
                      for r in ("map",)),
                    tuple(n for n in SPLITS["validation"] if n in present),
                    tuple(n for n in SPLITS["query"] if n in present) or tuple(names[-1:]))
    metadata = {"environment": "indoor", "world": WORLD,
                "sensor": f"simulated HDL-32E-like LiDAR (32 beams, +10.67..-30.67 deg, "
                          f"{params.azimuth_steps} azimuth steps), 0.6 m above the floor",
                "room_size_m": [ROOM_X, ROOM_Y, ROOM_Z], "seed": seed,
                "points_per_scan_mean": float(np.mean(counts_all)), **retrieval_radii("indoor")}
    write_manifest(folder, WORLD, splits, metadata, seq_meta)
    return metadata
