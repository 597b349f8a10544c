"""The built-in loaders plugin: kitti:, oxford:, vreloc:, nclt:, folder:. Imports cheaply (no
numpy-heavy imports at module level); each factory imports its loader when called. The simulated
worlds register themselves from locbench.sim.plugin (sim builds on datasets, never the reverse)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from locbench.hookspecs import hookimpl

if TYPE_CHECKING:
    from locbench.registry import DatasetOptions, Registry
    from locbench.types import Dataset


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
    for kind, description in LOADER_DESCRIPTIONS.items():
        registry.add_dataset(kind, _loader(kind), takes_path=True, description=description)
