"""The built-in datasets plugin: simulated worlds and the loaders. Imports cheaply (no numpy-heavy
or open3d imports at module level); each factory imports its module when called."""

from __future__ import annotations

from typing import TYPE_CHECKING

from locbench.hookspecs import hookimpl

if TYPE_CHECKING:
    from locbench.registry import DatasetOptions, Registry
    from locbench.types import Dataset


def _town(options: DatasetOptions) -> Dataset:
    from locbench.sim.worlds import open_world

    return open_world("synthetic-town", size=options.size, seed=options.seed, params=options.params,
                      cache_dir=options.cache_dir, progress=options.progress)


def _room(options: DatasetOptions) -> Dataset:
    from locbench.sim.worlds import open_world

    return open_world("synthetic-room", size=options.size, seed=options.seed, params=options.params,
                      cache_dir=options.cache_dir, progress=options.progress)


def _loader(kind: str):
    def factory(options: DatasetOptions) -> Dataset:
        from locbench.datasets.loaders import open_loader

        return open_loader(kind, options)

    factory.__name__ = f"open_{kind}"
    return factory


LOADER_DESCRIPTIONS = {
    "kitti": "KITTI odometry: sequences/XX/velodyne/*.bin, poses/XX.txt (cam0, converted with calib Tr)",
    "oxford": "Oxford Radar RobotCar: <run>/velodyne_left/*.bin|png, gps/ins.csv; FULL1-9 split",
    "vreloc": "vReLoc: seq-XX/frame-XXXXXX.bin (Oxford block layout) + .pose.txt; paper split",
    "nclt": "NCLT: <date>/velodyne_sync/*.bin (8-byte records), groundtruth_<date>.csv",
    "mulran": "MulRan: <seq>/sensor_data/Ouster/<ns>.bin, <seq>/global_pose.csv; map 01, query 02",
    "rosbag": "ROS 1 .bag / ROS 2 (.db3, .mcap) bags: PointCloud2 + Odometry/PoseStamped//tf; a,b,c for several",
    "folder": "plain folders: one sub-folder per sequence, scans .bin/.npy/.pcd/.ply, poses.txt, times.txt",
}


@hookimpl
def locbench_register_datasets(registry: Registry) -> None:
    registry.add_dataset("synthetic-town", _town, takes_path=False,
                         description="simulated town, ~600 m loop, 9 traversals (4 map, 1 val, 4 query)")
    registry.add_dataset("synthetic-room", _room, takes_path=False,
                         description="simulated 5 m x 4 m room, 18 sequences, persons walking in 11-18")
    for kind, description in LOADER_DESCRIPTIONS.items():
        registry.add_dataset(kind, _loader(kind), takes_path=True, description=description)
