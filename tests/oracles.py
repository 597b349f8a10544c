"""Independent references for tests: scipy-built transforms and values typed from the datasets'
documentation (never computed by the code under test)."""

import numpy as np
from scipy.spatial.transform import Rotation

# Oxford Radar RobotCar SDK extrinsics (x y z m, roll pitch yaw rad); NCLT devkit body-to-velodyne
# (x y z m, roll pitch yaw deg).
OXFORD_VELODYNE_LEFT = (-0.60072, -0.34077, -0.26837, -0.0053948, -0.041998, -3.1337)
OXFORD_INS = (-1.7132, 0.1181, 1.1948, -0.0125, 0.0400, 0.0050)
NCLT_BODY_TO_VELODYNE_DEG = (0.002, -0.004, -0.957, 0.807, 0.166, -90.703)


def scipy_rzryrx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll) (radians): scipy's intrinsic "ZYX" (yaw, pitch, roll), 3x3."""
    return Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()


def scipy_xyzrpy(x, y, z, roll, pitch, yaw) -> np.ndarray:
    """4x4 from (x, y, z, roll, pitch, yaw), metres and radians, R = Rz Ry Rx, by scipy."""
    m = np.eye(4)
    m[:3, :3] = scipy_rzryrx(roll, pitch, yaw)
    m[:3, 3] = [x, y, z]
    return m
