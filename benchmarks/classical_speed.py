"""Per-frame latency of the classical building blocks on a simulated town; prints JSON.

    .venv/bin/python benchmarks/classical_speed.py [--size default] [--frames 30] [--map-stride 2]

Times, on the same query scans in one run:
- ICP from a good guess (truth perturbed by up to 0.5 m / 2 deg): scan preparation (voxelise +
  covariances), small_gicp VGICP and GICP against structures built once, with the tracking
  schedule and the full single-shot schedule; open3d point-to-plane `registration_icp` on the same
  voxelised scan and map (it rebuilds the map's KD-tree on every call) as the baseline;
- KISS-ICP odometry per frame on consecutive scans, and the GTSAM iSAM2 update per frame;
- a fixed numpy matmul workload, so a reader can tell how loaded the machine was.
Ratios are to the open3d baseline and to the matmul workload timed in this run: compare those, not
the absolute milliseconds, across runs (the machine is shared).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "plugins"))

from locbench.plugins import get_registry  # noqa: E402
from locbench.registry import DatasetOptions  # noqa: E402


class Clock:
    """Wall time and this process's CPU time of a block. On a shared machine the CPU time of
    single-threaded code is the better estimate of its latency on an idle one."""

    def __enter__(self):
        self.wall, self.cpu = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall, self.cpu = time.perf_counter() - self.wall, time.process_time() - self.cpu


def ms(samples: list[Clock]) -> dict:
    wall = 1000 * np.asarray([c.wall for c in samples])
    cpu = 1000 * np.asarray([c.cpu for c in samples])
    return {"median_ms": round(float(np.median(wall)), 2), "p95_ms": round(float(np.percentile(wall, 95)), 2),
            "cpu_median_ms": round(float(np.median(cpu)), 2)}


def cpu_workload_s() -> float:
    """Wall seconds of a fixed single-threaded numpy workload (how loaded the machine is)."""
    from threadpoolctl import threadpool_limits

    x = np.random.default_rng(0).random((300, 300))
    with threadpool_limits(1):
        start = time.perf_counter()
        for _ in range(10):
            x @ x
        return time.perf_counter() - start


def IcpConfig_default_neighbors() -> int:
    from locbench_icp.config import IcpConfig
    return IcpConfig().covariance_neighbors


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", default="default")
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--map-stride", type=int, default=2)
    ap.add_argument("--kiss-frames", type=int, default=60)
    ap.add_argument("--scan-voxel", type=float, default=None, help="override IcpConfig's scan voxel (m)")
    ap.add_argument("--neighbors", type=int, default=IcpConfig_default_neighbors(), help="covariance kNN")
    ap.add_argument("--skip-open3d", action="store_true", help="skip the (slow) open3d baseline")
    ap.add_argument("--skip-kiss", action="store_true")
    ap.add_argument("--kiss-voxel", type=float, default=None, help="override KissConfig's voxel (m)")
    args = ap.parse_args()

    from locbench_icp.config import IcpConfig, IcpTrackingConfig
    from locbench_icp.map import build_point_map, crop_range
    from locbench_icp.registration import MapRegistrar, Stage, voxel_downsample

    dataset = get_registry().open_dataset("synthetic-town", DatasetOptions(size=args.size, progress=False))
    params = IcpConfig().resolved("outdoor")
    start = time.perf_counter()
    map_points = build_point_map(dataset.split("map"), voxel_m=params["map_voxel_m"],
                                 max_range_m=params["max_range_m"], frame_stride=args.map_stride,
                                 downsample=voxel_downsample)
    map_s = time.perf_counter() - start
    voxel = args.scan_voxel or params["scan_voxel_m"]

    def stages(configs):
        return [Stage(s.voxel_scale * voxel, s.max_correspondence_scale * voxel, s.max_iterations) for s in configs]

    tracking, full = stages(IcpTrackingConfig().tracking_stages), stages(IcpConfig().stages)
    registrars = {}
    for kind in ("VGICP", "GICP"):
        start = time.perf_counter()
        registrars[kind] = MapRegistrar(map_points, registration_type=kind, stages=tracking + full,
                                        covariance_neighbors=args.neighbors)
        registrars[kind + "_build_s"] = time.perf_counter() - start

    import open3d as o3d
    target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(map_points.astype(np.float64)))
    target.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(20))

    query = dataset.split("query")[0]
    picks = np.linspace(0, len(query) - 1, args.frames).astype(int)
    rng = np.random.default_rng(0)
    timings: dict[str, list[float]] = {k: [] for k in (
        "prepare_scan", "vgicp_tracking", "vgicp_full", "gicp_tracking", "gicp_full", "open3d_point_to_plane")}
    errors: dict[str, list[float]] = {k: [] for k in timings if k != "prepare_scan"}
    baseline_before = cpu_workload_s()
    for i in picks:
        frame = query[int(i)]
        truth = frame.pose.matrix
        a = np.deg2rad(rng.uniform(-2, 2))
        guess = truth.copy()
        guess[:3, :3] = truth[:3, :3] @ np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        guess[:3, 3] += rng.uniform(-0.5, 0.5, 3) * [1, 1, 0.2]
        points = crop_range(frame.points, params["max_range_m"])
        with Clock() as clock:
            source = registrars["VGICP"].prepare_scan(points, voxel)
        timings["prepare_scan"].append(clock)
        for kind in ("VGICP", "GICP"):
            for label, schedule in (("tracking", tracking), ("full", full)):
                with Clock() as clock:
                    result = registrars[kind].align(source, guess, stages=schedule, inlier_distance_m=voxel)
                timings[f"{kind.lower()}_{label}"].append(clock)
                errors[f"{kind.lower()}_{label}"].append(float(np.linalg.norm(result.T_world_sensor[:3, 3] - truth[:3, 3])))
        timings.setdefault("scan_points_after_voxel", []).append(int(source.size()))
        if args.skip_open3d:
            continue
        src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(source.points())[:, :3].copy()))
        with Clock() as clock:
            reg = o3d.pipelines.registration.registration_icp(
                src, target, 1.5 * voxel, guess, o3d.pipelines.registration.TransformationEstimationPointToPlane(),
                o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=30))
        timings["open3d_point_to_plane"].append(clock)
        errors["open3d_point_to_plane"].append(float(np.linalg.norm(np.asarray(reg.transformation)[:3, 3] - truth[:3, 3])))
    baseline_after = cpu_workload_s()

    from locbench_kiss.graph import PoseGraph
    from locbench_kiss.odometry import KissOdometry
    from locbench_kiss.config import KissConfig
    kiss_params = KissConfig().resolved("outdoor")
    odometry = KissOdometry(max_range_m=kiss_params["max_range_m"], min_range_m=kiss_params["min_range_m"],
                            voxel_size_m=args.kiss_voxel or kiss_params["voxel_size_m"])
    graph = PoseGraph()
    kiss_times, graph_times, previous = [], [], None
    for k in range(0 if args.skip_kiss else min(args.kiss_frames, len(query))):
        points = query[k].points
        with Clock() as clock:
            pose = odometry.register(points)
        kiss_times.append(clock)
        clock = Clock().__enter__()
        graph.add_initial(k, pose)
        if previous is None:
            graph.add_fix(k, pose, rotation_sigma_rad=0.02, translation_sigma_m=0.2, huber_k=1.345)
        else:
            graph.add_odometry(k - 1, k, np.linalg.inv(previous) @ pose, rotation_sigma_rad=0.0035,
                               translation_sigma_m=0.1)
        graph.update()
        graph.estimate(k)
        clock.__exit__()
        graph_times.append(clock)
        previous = pose

    if args.skip_kiss:
        kiss_times = graph_times = [Clock(), Clock()]
        for c in kiss_times:
            c.wall = c.cpu = float("nan")
    source_sizes = timings.pop("scan_points_after_voxel")
    if args.skip_open3d:
        timings.pop("open3d_point_to_plane")
    o3d_median = float(np.median([c.wall for c in timings["open3d_point_to_plane"]])) if not args.skip_open3d else float("nan")
    cpu = (baseline_before + baseline_after) / 2
    report = {
        "dataset": f"synthetic-town {args.size}", "map_points": int(len(map_points)), "map_build_s": round(map_s, 2),
        "structure_build_s": {k: round(registrars[k + "_build_s"], 2) for k in ("VGICP", "GICP")},
        "scan_points_mean": int(np.mean([len(query[int(i)].points) for i in picks])),
        "scan_voxel_m": voxel, "covariance_neighbors": args.neighbors,
        "scan_points_after_voxel_mean": int(np.mean(source_sizes)),
        "cpu_workload_ms": {"before": round(1000 * baseline_before, 1), "after": round(1000 * baseline_after, 1)},
        "icp_from_good_guess": {k: {**ms(v), "ratio_to_open3d": round(float(np.median([c.wall for c in v])) / o3d_median, 3),
                                    "ratio_to_cpu_workload": round(float(np.median([c.wall for c in v])) / cpu, 3),
                                    **({"t_err_median_m": round(float(np.median(errors[k])), 4)} if k in errors else {})}
                                for k, v in timings.items()},
        "kiss_voxel_m": args.kiss_voxel or kiss_params["voxel_size_m"],
        "kiss_icp_per_frame": ms(kiss_times[1:]),
        "gtsam_isam2_update_per_frame": ms(graph_times[1:]),
    }
    kiss_wall = np.median([c.wall for c in kiss_times[1:]]) + np.median([c.wall for c in graph_times[1:]])
    kiss_cpu = np.median([c.cpu for c in kiss_times[1:]]) + np.median([c.cpu for c in graph_times[1:]])
    report["kiss_plus_gtsam_hz"] = {"wall": round(float(1.0 / kiss_wall), 1), "cpu": round(float(1.0 / kiss_cpu), 1)}
    prep = np.median([c.cpu for c in timings["prepare_scan"]])
    report["icp_tracking_frame_cpu_ms"] = round(1000 * float(prep + np.median([c.cpu for c in timings["vgicp_tracking"]])), 2)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
