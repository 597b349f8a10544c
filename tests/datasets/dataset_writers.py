"""Writers of dataset files in their exact on-disk formats (for loader tests)."""

from pathlib import Path

import numpy as np


def rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def pose(x=0.0, y=0.0, z=0.0, yaw=0.0) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rot_z(yaw)
    m[:3, 3] = [x, y, z]
    return m


def random_scan(rng, n=500, columns=4) -> np.ndarray:
    pts = rng.uniform(-20, 20, size=(n, columns)).astype(np.float32)
    if columns == 4:
        pts[:, 3] = rng.uniform(0, 1, n)
    return pts


def kitti_lines(poses) -> str:
    return "".join(" ".join(f"{v:.9e}" for v in p[:3, :4].ravel()) + "\n" for p in poses)


def write_folder_sequence(folder: Path, scans, poses=None, times=None, ext=".bin") -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for i, pts in enumerate(scans):
        path = folder / f"{i:06d}{ext}"
        if ext == ".bin":
            pts.astype("<f4").tofile(path)
        elif ext == ".npy":
            np.save(path, pts)
        else:
            import open3d as o3d

            cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(pts[:, :3].astype(np.float32)))
            if pts.shape[1] == 4:
                cloud.point["intensity"] = o3d.core.Tensor(pts[:, 3:4].astype(np.float32))
            o3d.t.io.write_point_cloud(str(path), cloud)
    if poses is not None:
        (folder / "poses.txt").write_text(kitti_lines(poses))
    if times is not None:
        (folder / "times.txt").write_text("".join(f"{t:.6f}\n" for t in times))


def encode_velodyne_png(path: Path, ranges_m: np.ndarray, azimuth_rad: np.ndarray,
                        intensities: np.ndarray) -> None:
    """Inverse of the Oxford SDK's raw decoding: a 106 x N uint8 image."""
    from PIL import Image

    n = ranges_m.shape[1]
    raw = np.zeros((106, n), dtype=np.uint8)
    raw[:32] = intensities
    ranges = np.round(ranges_m / 0.002).astype("<u2")
    raw[32:96] = np.ascontiguousarray(ranges.T).view(np.uint8).reshape(n, 64).T
    angles = np.round(azimuth_rad / (2 * np.pi / 36000)).astype("<u2")[None]
    raw[96:98] = np.ascontiguousarray(angles.T).view(np.uint8).reshape(n, 2).T
    Image.fromarray(raw, mode="L").save(path)
