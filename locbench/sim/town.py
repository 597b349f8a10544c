"""synthetic-town: the outdoor analogue of the Oxford Radar RobotCar setup.

A town of streets lined with buildings of varied footprint and height, sidewalks with curbs,
poles with lamp arms, trees and parked cars. A car with an HDL-32E-like LiDAR (1.8 m above the
road) drives a ~600 m loop in N traversals (default 9, roles as the paper's FULL1-9 table:
full1-4 map/training, full5 validation, full6-9 query/test). Traversals differ as real days do:
lateral offset in the lane, speed and heading jitter, different parked cars, oncoming cars and
pedestrians (dynamic objects), range noise and beam dropout; the last two ("weather") have more
dropout and noise. World frame: x east, y north, z up, metres; ground at z = 0.

The town layout depends only on the seed; the size changes how much of it is driven and scanned.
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
from locbench.sim.render import render_sequence, smooth_noise

WORLD = "synthetic-town"
# Corners of the street loop (m), driven in this order and closed back to the first one.
WAYPOINTS = np.array([(80, 0), (160, 0), (160, 70), (90, 70), (90, 140), (0, 140), (0, 0)], float)
LANE_OFFSET_M = -1.8  # the car keeps right of the street's centreline (y-left normal)
ROAD_HALF_WIDTH_M = 6.0
SIDEWALK_OUTER_M = 9.0
CURB_HEIGHT_M = 0.15


class TownParams(StrictModel):
    """Generator parameters (everything the cache key depends on besides the seed)."""

    traversals: int = Field(9, ge=1, le=2000)
    azimuth_steps: int = Field(1800, ge=90, le=4000)
    max_range_m: float = Field(100.0, gt=5)
    sensor_height_m: float = Field(1.8, ge=0.5, le=4.0)
    frame_rate_hz: float = Field(10.0, gt=0)
    keep_every: int = Field(1, ge=1, description="keep every k-th frame of the 10 Hz sensor")
    min_spacing_m: float = Field(1.2, ge=0, description="drop frames closer than this to the last kept")
    speed_mps: tuple[float, float] = (17.0, 21.0)
    route_start_m: float = 0.0
    route_length_m: float | None = Field(None, gt=0, description="None: one full loop")
    lateral_jitter_m: float = 0.8
    heading_jitter_deg: float = 1.5
    range_noise_m: float = 0.02
    dropout: float = Field(0.03, ge=0, lt=1)
    weather_range_noise_m: float = 0.06
    weather_dropout: float = Field(0.25, ge=0, lt=1)
    weather_traversals: int = Field(2, ge=0, description="how many of the last traversals get weather")
    pedestrians_per_100m: float = 6.0
    oncoming_cars_per_100m: float = 2.0
    parked_car_occupancy: float = Field(0.5, ge=0, le=1)
    rolling_shutter: bool = Field(False, description="motion-distorted scans: each sweep turns once in "
                                  "1 / frame_rate_hz from the frame's stamp; scans carry per-point time")


SIZES: dict[str, dict[str, Any]] = {
    # 9 traversals of the first 150 m (one corner), every 3rd frame (~4.5 m apart), 600 azimuth steps.
    "quick": {"azimuth_steps": 600, "keep_every": 3, "route_length_m": 150.0},
    # 9 full loops of ~570 m, a scan every ~1.6 m, 1800 azimuth steps.
    "default": {},
}


def town_params(size: str = "default", overrides: dict[str, Any] | None = None) -> TownParams:
    if size not in SIZES:
        from locbench.errors import ConfigError

        raise ConfigError(f"synthetic-town: unknown size {size!r}; sizes: {', '.join(SIZES)}")
    return build_config(TownParams, {**SIZES[size], **(overrides or {})},
                        where=f"synthetic-town parameters (size {size!r})")


# --------------------------------------------------------------------------------------------
# Route


class Route:
    """The closed street loop: a smoothed centreline sampled every 0.25 m of arc length s."""

    def __init__(self, waypoints: np.ndarray = WAYPOINTS, step: float = 0.25):
        closed = np.vstack([waypoints, waypoints[:1]])
        dense = []
        for a, b in zip(closed[:-1], closed[1:]):
            n = max(int(np.linalg.norm(b - a) / 1.0), 1)
            dense.append(a + (b - a) * (np.arange(n)[:, None] / n))
        dense = np.vstack(dense)
        window = 25  # ~25 m cyclic moving average rounds the corners
        kernel = np.ones(window) / window
        padded = np.vstack([dense[-window:], dense, dense[:window]])
        smooth = np.column_stack([np.convolve(padded[:, i], kernel, mode="same") for i in range(2)])
        smooth = smooth[window:-window]
        seg = np.linalg.norm(np.diff(np.vstack([smooth, smooth[:1]]), axis=0), axis=1)
        s_nodes = np.r_[0.0, np.cumsum(seg)]
        self.length = float(s_nodes[-1])
        self.s = np.arange(0.0, self.length, step)
        loop = np.vstack([smooth, smooth[:1]])
        self.xy = np.column_stack([np.interp(self.s, s_nodes, loop[:, i]) for i in range(2)])
        d = np.gradient(np.vstack([self.xy[-2:], self.xy, self.xy[:2]]), axis=0)[2:-2]
        self.tangent = d / np.linalg.norm(d, axis=1, keepdims=True)
        self.normal = np.column_stack([-self.tangent[:, 1], self.tangent[:, 0]])  # left of travel
        heading = np.unwrap(np.arctan2(self.tangent[:, 1], self.tangent[:, 0]))
        self.heading = heading
        self.curvature = np.gradient(heading, step)
        self.step = step

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position (K, 2), unit tangent (K, 2), left normal (K, 2) and heading (K,) at arc length s
        (wrapped around the loop)."""
        idx = np.round(np.mod(s, self.length) / self.step).astype(int) % len(self.s)
        return self.xy[idx], self.tangent[idx], self.normal[idx], self.heading[idx]

    def offset_point(self, s: float, lateral: float) -> np.ndarray:
        p, _, n, _ = self.at(np.array([s]))
        return p[0] + lateral * n[0]


# --------------------------------------------------------------------------------------------
# Static world


class _Occupancy:
    """A 0.5 m grid of claimed ground, so buildings and street furniture never overlap."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray, res: float = 0.5):
        self.lo, self.res = lo, res
        self.grid = np.zeros(np.ceil((hi - lo) / res).astype(int) + 1, dtype=bool)

    def _cells(self, center, size, yaw):
        hx, hy = size[0] / 2, size[1] / 2
        u = np.arange(-hx, hx + 1e-9, self.res / 2)
        v = np.arange(-hy, hy + 1e-9, self.res / 2)
        uu, vv = np.meshgrid(u, v, indexing="ij")
        c, s = np.cos(yaw), np.sin(yaw)
        pts = np.column_stack([c * uu.ravel() - s * vv.ravel(), s * uu.ravel() + c * vv.ravel()]) + center
        ij = np.floor((pts - self.lo) / self.res).astype(int)
        ok = np.all((ij >= 0) & (ij < self.grid.shape), axis=1)
        return pts, ij[ok], bool(ok.all())

    def free(self, center, size, yaw) -> tuple[bool, np.ndarray]:
        pts, ij, inside = self._cells(center, size, yaw)
        return inside and not self.grid[ij[:, 0], ij[:, 1]].any(), pts

    def claim(self, center, size, yaw) -> None:
        _, ij, _ = self._cells(center, size, yaw)
        self.grid[ij[:, 0], ij[:, 1]] = True


class Town:
    """Static geometry of the town plus slots for parked cars; all from one seed."""

    def __init__(self, seed: int):
        from scipy.spatial import cKDTree

        self.route = Route()
        rng = np.random.default_rng([seed, 0])
        self.meshes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.albedo: dict[str, float] = {}
        lo, hi = WAYPOINTS.min(0) - 60, WAYPOINTS.max(0) + 60
        self.bounds = (lo, hi)
        occupancy = _Occupancy(lo, hi)
        tree = cKDTree(self.route.xy)

        def clear_of_road(pts: np.ndarray, clearance: float) -> bool:
            return bool(tree.query(pts[::7])[0].min() >= clearance)

        ground = M.MeshBuilder()
        ground.add(*M.ground_plane(lo[0] - 100, lo[1] - 100, hi[0] + 100, hi[1] + 100))
        self._add("ground", ground, 0.2)
        self._add("sidewalk", self._sidewalks(), 0.35)

        # Buildings along both sides of each straight street.
        n_buildings = 0
        corners = np.vstack([WAYPOINTS, WAYPOINTS[:1]])
        for a, b in zip(corners[:-1], corners[1:]):
            length = float(np.linalg.norm(b - a))
            t = (b - a) / length
            n = np.array([-t[1], t[0]])
            yaw0 = float(np.arctan2(t[1], t[0]))
            for side in (1.0, -1.0):
                pos = rng.uniform(-10, 5)
                while pos < length + 10:
                    width, depth = rng.uniform(8, 28), rng.uniform(8, 22)
                    setback = rng.uniform(SIDEWALK_OUTER_M + 0.5, SIDEWALK_OUTER_M + 5)
                    yaw = yaw0 + rng.uniform(-0.12, 0.12)
                    center = a + t * (pos + width / 2) + n * side * (setback + depth / 2)
                    pos += width + rng.uniform(1.5, 9)
                    free, pts = occupancy.free(center, (width, depth), yaw)
                    if not free or not clear_of_road(pts, SIDEWALK_OUTER_M + 0.3):
                        continue
                    occupancy.claim(center, (width + 1.0, depth + 1.0), yaw)
                    self._building(rng, n_buildings, center, width, depth, yaw, side * n)
                    n_buildings += 1
        self.n_buildings = n_buildings

        # Street furniture on the sidewalks: poles with lamp arms, trees, low walls.
        poles, trees_trunk, trees_crown, walls = M.MeshBuilder(), M.MeshBuilder(), M.MeshBuilder(), M.MeshBuilder()
        for side in (1.0, -1.0):
            s = rng.uniform(0, 20)
            while s < self.route.length:
                p, _, nrm, heading = self.route.at(np.array([s]))
                base = p[0] + nrm[0] * side * 6.8
                if clear_of_road(base[None], 6.5):
                    h = rng.uniform(6, 9)
                    poles.add(*M.cylinder(tuple(base), 0.13, 0.0, h, sides=6))
                    arm_center = base - nrm[0] * side * 0.9
                    poles.add(*M.box(tuple(arm_center), (1.8, 0.15), h - 0.15, h, heading[0] + np.pi / 2))
                s += rng.uniform(20, 38)
            s = rng.uniform(0, 15)
            while s < self.route.length:
                p, _, nrm, heading = self.route.at(np.array([s]))
                lateral = rng.uniform(7.6, 8.4)
                base = p[0] + nrm[0] * side * lateral
                kind = rng.random()
                if clear_of_road(base[None], 7.3) and occupancy.free(base, (1.0, 1.0), 0.0)[0]:
                    if kind < 0.75:
                        crown_z, r = rng.uniform(3.5, 5.5), rng.uniform(1.3, 2.4)
                        trees_trunk.add(*M.cylinder(tuple(base), 0.18, 0.0, crown_z, sides=6))
                        trees_crown.add(*M.blob((base[0], base[1], crown_z + r * 0.6),
                                                (r, r, r * rng.uniform(0.9, 1.5))))
                    else:
                        length = rng.uniform(4, 12)
                        center = base + nrm[0] * side * 0.8
                        walls.add(*M.box(tuple(center), (length, 0.3), 0.0, rng.uniform(0.6, 1.6),
                                         heading[0]))
                s += rng.uniform(8, 30)
        self._add("pole", poles, 0.7)
        self._add("trunk", trees_trunk, 0.3)
        self._add("crown", trees_crown, 0.45)
        self._add("wall", walls, 0.55)

        # Parking slots: stretches of the curb lane, a third of the slots always taken.
        slots = []
        for side in (1.0, -1.0):
            s = 0.0
            while s < self.route.length:
                stretch = rng.uniform(15, 60)
                if rng.random() < 0.55:
                    for k in np.arange(s, s + stretch, 6.5):
                        slots.append((k, side * 4.4, rng.random() < 0.33, rng.uniform(0.2, 0.9)))
                s += stretch + rng.uniform(10, 40)
        self.slots = [slot for slot in slots
                      if abs(self.route.curvature[int(np.mod(slot[0], self.route.length) / self.route.step)
                                                  % len(self.route.s)]) < 0.01]
        permanent = M.MeshBuilder()
        for s, lateral, always, _ in self.slots:
            if always:
                self._car(permanent, s, lateral, rng)
        self._add("parked-permanent", permanent, 0.6)

    def _add(self, name: str, builder: M.MeshBuilder, albedo: float) -> None:
        self.meshes[name] = builder.arrays()
        self.albedo[name] = albedo

    def _sidewalks(self) -> M.MeshBuilder:
        b = M.MeshBuilder()
        idx = np.arange(0, len(self.route.s), 8)  # every 2 m
        for side in (1.0, -1.0):
            inner = self.route.xy[idx] + self.route.normal[idx] * side * ROAD_HALF_WIDTH_M
            outer = self.route.xy[idx] + self.route.normal[idx] * side * SIDEWALK_OUTER_M
            n = len(idx)
            z = CURB_HEIGHT_M
            v = np.vstack([np.column_stack([inner, np.zeros(n)]), np.column_stack([inner, np.full(n, z)]),
                           np.column_stack([outer, np.full(n, z)])])
            tris = []
            for i in range(n):
                j = (i + 1) % n
                tris += [[i, j, n + j], [i, n + j, n + i],            # curb face
                         [n + i, n + j, 2 * n + j], [n + i, 2 * n + j, 2 * n + i]]  # top
            b.add(v, np.array(tris))
        return b

    def _building(self, rng, index, center, width, depth, yaw, toward_road) -> None:
        b = M.MeshBuilder()
        u = rng.random()
        height = rng.uniform(5, 14) if u < 0.6 else rng.uniform(14, 26) if u < 0.9 else rng.uniform(26, 40)
        b.add(*M.box(tuple(center), (width, depth), 0.0, height, yaw))
        extra = rng.random()
        if extra < 0.35:  # a tower or roof structure
            fw, fd = width * rng.uniform(0.35, 0.7), depth * rng.uniform(0.35, 0.7)
            off = np.array([rng.uniform(-1, 1) * (width - fw) / 2, rng.uniform(-1, 1) * (depth - fd) / 2])
            c, s = np.cos(yaw), np.sin(yaw)
            tc = center + np.array([c * off[0] - s * off[1], s * off[0] + c * off[1]])
            b.add(*M.box(tuple(tc), (fw, fd), height, height + rng.uniform(3, 14), yaw))
        elif extra < 0.6:  # a low shop front toward the street
            annex_depth = rng.uniform(1.5, 3.0)
            ac = center + toward_road * (depth / 2 + annex_depth / 2 - 0.05)
            b.add(*M.box(tuple(ac), (width * rng.uniform(0.4, 0.9), annex_depth), 0.0,
                         rng.uniform(3.2, 4.5), yaw))
        self._add(f"building-{index:03d}", b, float(rng.uniform(0.2, 0.9)))

    def _car(self, builder: M.MeshBuilder, s: float, lateral: float, rng) -> None:
        p, _, nrm, heading = self.route.at(np.array([s]))
        center = p[0] + nrm[0] * lateral
        yaw = heading[0] + rng.uniform(-0.04, 0.04)
        length, width = rng.uniform(3.8, 5.0), rng.uniform(1.7, 1.95)
        add_car(builder, center, yaw, length, width, rng.uniform(1.4, 1.8))

    def parked_cars(self, rng: np.random.Generator, occupancy: float) -> M.MeshBuilder:
        """This traversal's parked cars in the non-permanent slots."""
        b = M.MeshBuilder()
        for s, lateral, always, _ in self.slots:
            if not always and rng.random() < occupancy:
                self._car(b, s, lateral, rng)
        return b


def add_car(builder: M.MeshBuilder, center, yaw: float, length: float, width: float, height: float) -> None:
    """A car as a body box plus a narrower cabin box (m)."""
    builder.add(*M.box(tuple(center), (length, width), 0.25, height * 0.55, yaw))
    c, s = np.cos(yaw), np.sin(yaw)
    cabin = np.asarray(center) + np.array([c, s]) * (-0.1 * length)
    builder.add(*M.box(tuple(cabin), (length * 0.55, width * 0.9), height * 0.55, height, yaw))


def add_person(builder: M.MeshBuilder, xy, height: float = 1.75) -> None:
    """A pedestrian: a 6-sided body prism and a head (m)."""
    builder.add(*M.cylinder((xy[0], xy[1]), 0.22, 0.0, height - 0.27, sides=6))
    builder.add(*M.blob((xy[0], xy[1], height - 0.12), (0.12, 0.12, 0.14)))


_PERSON_BODY = M.cylinder((0.0, 0.0), 0.22, 0.0, 1.0, sides=6)
_PERSON_HEAD = M.blob((0.0, 0.0, 0.0), (0.12, 0.12, 0.14))


def people_mesh(xy: np.ndarray, heights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pedestrians at xy (K, 2) with heights (K,) m, as one mesh (same shapes as add_person)."""
    bv, bt = _PERSON_BODY
    hv, ht = _PERSON_HEAD
    verts, tris, base = [], [], 0
    for (x, y), h in zip(xy, heights):
        body = bv * np.array([1.0, 1.0, h - 0.27]) + np.array([x, y, 0.0])
        head = hv + np.array([x, y, h - 0.12])
        verts += [body, head]
        tris += [bt + base, ht + base + len(bv)]
        base += len(bv) + len(hv)
    return np.concatenate(verts).astype(np.float32), np.concatenate(tris).astype(np.uint32)


# --------------------------------------------------------------------------------------------
# Traversals


def traversal_roles(n: int) -> dict[str, list[str]]:
    """Split of n traversals named full1..fullN: 9 -> full1-4 map, full5 validation, full6-9 query
    (the paper's FULL1-9 roles); more -> the extra ones are map; fewer -> at least one query."""
    names = [f"full{i + 1}" for i in range(n)]
    if n >= 9:
        return {"map": names[:n - 5], "validation": [names[n - 5]], "query": names[n - 4:]}
    if n >= 3:
        return {"map": names[:n - 2], "validation": [names[n - 2]], "query": [names[n - 1]]}
    if n == 2:
        return {"map": names[:1], "validation": [], "query": names[1:]}
    return {"map": names, "validation": [], "query": names}


def plan_traversal(town: Town, params: TownParams, rng: np.random.Generator) -> dict[str, Any]:
    """Poses (T_world_sensor, (K, 4, 4)), times (K,) s and the driving parameters of one traversal."""
    route = town.route
    total = route.length - 3.0 if params.route_length_m is None else params.route_length_m
    base_speed = rng.uniform(*params.speed_mps)
    lane = LANE_OFFSET_M + rng.uniform(-params.lateral_jitter_m, params.lateral_jitter_m) * 0.6
    dt = 1.0 / params.frame_rate_hz
    s_list = [params.route_start_m + rng.uniform(0.0, 1.5)]
    end = s_list[0] + total
    wobble = rng.uniform(0, 2 * np.pi, size=2)
    while True:
        s = s_list[-1]
        kappa = abs(float(route.curvature[int(np.mod(s, route.length) / route.step) % len(route.s)]))
        v = base_speed * (1 + 0.1 * np.sin(s / 37.0 + wobble[0]))
        v = min(v, np.sqrt(2.5 / max(kappa, 1e-6)))
        if s + v * dt > end:
            break
        s_list.append(s + v * dt)
    s_all = np.asarray(s_list)
    keep, last = [], -np.inf
    for k in range(0, len(s_all), params.keep_every):
        if s_all[k] - last >= params.min_spacing_m:
            keep.append(k)
            last = s_all[k]
    keep = np.asarray(keep)
    s_all, times = s_all[keep], keep * dt
    p, _, nrm, heading = route.at(s_all)
    lateral = lane + smooth_noise(rng, s_all, params.lateral_jitter_m * 0.5, (60, 200))
    xy = p + nrm * lateral[:, None]
    yaw = heading + np.deg2rad(smooth_noise(rng, s_all, params.heading_jitter_deg, (20, 80)))
    pitch = np.deg2rad(smooth_noise(rng, s_all, 0.6, (10, 40)))
    roll = np.deg2rad(smooth_noise(rng, s_all, 0.5, (10, 40)))
    z = params.sensor_height_m + smooth_noise(rng, s_all, 0.03, (5, 20))
    poses = np.stack([xyzrpy_to_matrix((xy[k, 0], xy[k, 1], z[k], roll[k], pitch[k], yaw[k]))
                      for k in range(len(s_all))])
    return {"poses": poses, "times": times, "s": s_all, "lane_offset_m": float(lane),
            "speed_mps": float(base_speed)}


class _Movers:
    """Oncoming cars and pedestrians of one traversal, as meshes at a given time."""

    def __init__(self, town: Town, params: TownParams, rng: np.random.Generator, s_span: tuple[float, float]):
        self.town = town
        span = s_span[1] - s_span[0] + 200.0
        lo = s_span[0] - 100.0
        n_cars = rng.poisson(params.oncoming_cars_per_100m * span / 100.0)
        self.cars = [(lo + rng.uniform(0, span), -rng.uniform(7, 13), -LANE_OFFSET_M + rng.uniform(-0.3, 0.3),
                      rng.uniform(3.8, 5.0), rng.uniform(1.7, 1.95), rng.uniform(1.4, 1.9)) for _ in range(n_cars)]
        n_ped = rng.poisson(params.pedestrians_per_100m * span / 100.0)
        self.people = [(lo + rng.uniform(0, span), rng.choice([-1, 1]) * rng.uniform(0.8, 1.6),
                        rng.choice([-1, 1]) * rng.uniform(6.3, 8.6), rng.uniform(1.55, 1.9)) for _ in range(n_ped)]

    def meshes(self, t: float, sensor_xy: np.ndarray, radius: float):
        """(meshes by class, bounding-circle centres (K, 2), radii (K,)) of the movers near the sensor."""
        route = self.town.route
        out, centers, radii = {}, [], []
        if self.cars:
            car = np.asarray(self.cars, dtype=float)
            p, _, nrm, heading = route.at(car[:, 0] + car[:, 1] * t)
            c = p + nrm * car[:, 2:3]
            near = np.nonzero(np.linalg.norm(c - sensor_xy, axis=1) < radius)[0]
            b = M.MeshBuilder()
            for i in near:
                add_car(b, c[i], heading[i] + np.pi, car[i, 3], car[i, 4], car[i, 5])
                centers.append(c[i])
                radii.append(0.5 * np.hypot(car[i, 3], car[i, 4]))
            if len(b):
                out["moving-car"] = b.arrays()
        if self.people:
            ppl = np.asarray(self.people, dtype=float)
            p, _, nrm, _ = route.at(ppl[:, 0] + ppl[:, 1] * t)
            c = p + nrm * ppl[:, 2:3]
            near = np.nonzero(np.linalg.norm(c - sensor_xy, axis=1) < radius)[0]
            if len(near):
                out["pedestrian"] = people_mesh(c[near], ppl[near, 3])
                centers += list(c[near])
                radii += [0.3] * len(near)
        return out, np.asarray(centers, dtype=float).reshape(-1, 2), np.asarray(radii, dtype=float)


def generate_town(folder: Path, params: TownParams, seed: int, *, progress: bool = False) -> dict[str, Any]:
    """Write all traversals of synthetic-town into `folder` (plain-folder layout plus dataset.json).
    Returns the dataset metadata."""
    from locbench.environments import retrieval_radii
    from locbench.datasets.folder import write_manifest
    from locbench.sim.lidar import LidarModel, MeshScene, ScanEffects
    from locbench.types import Splits

    town = Town(seed)
    lidar = LidarModel(azimuth_steps=params.azimuth_steps, max_range_m=params.max_range_m)
    plans = [plan_traversal(town, params, np.random.default_rng([seed, 1, i])) for i in range(params.traversals)]
    roles = traversal_roles(params.traversals)
    weather = set(range(params.traversals - params.weather_traversals, params.traversals))
    static = {k: v for k, v in town.meshes.items()}
    total = sum(len(p["poses"]) for p in plans)
    seq_meta: dict[str, dict[str, Any]] = {}
    points_per_scan: list[int] = []
    with progress_bar(total, progress, WORLD) as bar:
        for i, plan in enumerate(plans):
            name = f"full{i + 1}"
            rng = np.random.default_rng([seed, 2, i])
            parked = town.parked_cars(rng, params.parked_car_occupancy)
            scene = MeshScene({**static, "parked": parked.arrays()}, {**town.albedo, "parked": 0.6})
            movers = _Movers(town, params, rng, (float(plan["s"][0]), float(plan["s"][-1])))
            bad = i in weather
            effects = ScanEffects(params.weather_range_noise_m if bad else params.range_noise_m,
                                  params.weather_dropout if bad else params.dropout)
            poses, times = plan["poses"], plan["times"]

            def dynamic(k: int, poses=poses, times=times, movers=movers):
                return movers.meshes(float(times[k]), poses[k, :2, 3], params.max_range_m + 10)

            counts = render_sequence(folder / name, poses, times, lidar, [scene], dynamic,
                                     {"moving-car": 0.6, "pedestrian": 0.4}, effects, rng, bar.update,
                                     1.0 / params.frame_rate_hz if params.rolling_shutter else None)
            points_per_scan += counts
            role = next(r for r, names in roles.items() if name in names)
            seq_meta[name] = {"environment": "outdoor", "role": role, "weather": bad,
                              "lane_offset_m": round(plan["lane_offset_m"], 3),
                              "speed_mps": round(plan["speed_mps"], 3),
                              "range_noise_m": effects.range_noise_m, "dropout": effects.dropout,
                              "oncoming_cars": len(movers.cars), "pedestrians": len(movers.people),
                              "scans": len(poses)}
    metadata = {"environment": "outdoor", "world": WORLD,
                "sensor": f"simulated HDL-32E-like LiDAR (32 beams, +10.67..-30.67 deg, "
                          f"{params.azimuth_steps} azimuth steps, {params.max_range_m:g} m)",
                "route_length_m": round(town.route.length, 1), "buildings": town.n_buildings,
                "seed": seed, "points_per_scan_mean": float(np.mean(points_per_scan)),
                **({"rolling_shutter": True, "sweep_period_s": 1.0 / params.frame_rate_hz}
                   if params.rolling_shutter else {}),
                **retrieval_radii("outdoor")}
    splits = Splits(tuple(roles["map"]), tuple(roles["validation"]), tuple(roles["query"]))
    write_manifest(folder, WORLD, splits, metadata, seq_meta)
    return metadata
