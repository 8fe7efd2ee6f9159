"""Message <-> numpy conversions with hand-built messages (no rclpy.init)."""
from __future__ import annotations

import array

import numpy as np
import pytest
from ctramp_msgs.msg import Trajectory
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2, PointField

from ctramp_common import conversions as rc
from ctramp_common.qos import MAP_QOS


def hand_cloud(points: np.ndarray, *, point_step: int, offsets: tuple[int, int, int], big_endian: bool,
               dtype: str = "f4", height: int = 1, row_pad: int = 0) -> PointCloud2:
    """Pack points into a PointCloud2 with arbitrary layout, byte by byte."""
    n = points.shape[0]
    width = n // height
    e = ">" if big_endian else "<"
    rec = np.dtype({"names": ["x", "y", "z"], "formats": [e + dtype] * 3, "offsets": list(offsets),
                    "itemsize": point_step})
    buf = np.zeros(n, rec)
    buf["x"], buf["y"], buf["z"] = points[:, 0], points[:, 1], points[:, 2]
    raw = buf.tobytes()
    row = width * point_step
    data = b"".join(raw[r * row:(r + 1) * row] + b"\xee" * row_pad for r in range(height))
    code = PointField.FLOAT32 if dtype == "f4" else PointField.FLOAT64
    msg = PointCloud2(height=height, width=width, point_step=point_step, row_step=row + row_pad,
                      is_bigendian=big_endian, is_dense=False)
    msg.fields = [PointField(name=n_, offset=o, datatype=code, count=1) for n_, o in zip("zxy", (offsets[2], offsets[0], offsets[1]))]
    msg.fields.append(PointField(name="intensity", offset=offsets[2] + np.dtype(dtype).itemsize, datatype=PointField.FLOAT32, count=1))
    msg.data = array.array("B", data)
    return msg


@pytest.mark.parametrize("big_endian", [False, True])
@pytest.mark.parametrize("dtype", ["f4", "f8"])
def test_pointcloud2_layouts(big_endian: bool, dtype: str) -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(12, 3)).astype(np.float32)
    pts[3] = np.nan
    size = np.dtype(dtype).itemsize
    msg = hand_cloud(pts, point_step=4 * size + 8, offsets=(size, 2 * size, 3 * size), big_endian=big_endian,
                     dtype=dtype, height=3, row_pad=5)
    out = rc.pointcloud2_to_xyz(msg)
    assert out.dtype == np.float32 and out.shape == (12, 3)
    np.testing.assert_array_equal(out, pts)


def test_pointcloud2_round_trip_and_errors() -> None:
    pts = np.arange(30, dtype=np.float32).reshape(10, 3)
    msg = rc.xyz_to_pointcloud2(pts, frame_id="robot1/lidar", stamp_s=12.25)
    assert msg.header.frame_id == "robot1/lidar" and rc.stamp_to_s(msg.header.stamp) == 12.25
    np.testing.assert_array_equal(rc.pointcloud2_to_xyz(msg), pts)
    assert rc.pointcloud2_to_xyz(rc.xyz_to_pointcloud2(np.empty((0, 3)), frame_id="f", stamp_s=0.0)).shape == (0, 3)
    no_z = rc.xyz_to_pointcloud2(pts, frame_id="f", stamp_s=0.0)
    no_z.fields = no_z.fields[:2]
    with pytest.raises(ValueError, match="no field"):
        rc.pointcloud2_to_xyz(no_z)
    short = rc.xyz_to_pointcloud2(pts, frame_id="f", stamp_s=0.0)
    short.data = short.data[:-4]
    with pytest.raises(ValueError, match="shorter"):
        rc.pointcloud2_to_xyz(short)


def test_heightmap_round_trip_is_a_plain_reshape() -> None:
    elev = np.arange(12, dtype=np.float32).reshape(3, 4)   # 3 rows (y) x 4 columns (x)
    elev[0, 1] = np.nan
    var = elev * 0.01
    msg = rc.heightmap_to_msg(elev, 0.5, 3.5, variance=var)
    assert (msg.width, msg.height, msg.resolution) == (4, 3, 0.5)
    assert msg.data[1 * 4 + 2] == elev[1, 2]              # data[j * width + i]
    assert len(msg.confidence) == 0 and msg.origin.orientation.w == 1.0
    back = rc.heightmap_from_msg(msg)
    np.testing.assert_array_equal(back.elevation, elev)
    np.testing.assert_array_equal(back.variance, var)
    assert back.confidence is None and back.stamp_s == 3.5 and back.frame_id == "map"


def test_occupancy_grid_and_trajectory_messages() -> None:
    vals = np.array([[-1, 0, 100], [50, 7, -1]], np.int8)
    msg = rc.occupancy_grid_msg(vals, 0.2, 1.0)
    assert isinstance(msg.data, array.array) and msg.data.typecode == "b"
    assert (msg.info.width, msg.info.height) == (3, 2) and list(msg.data) == [-1, 0, 100, 50, 7, -1]
    np.testing.assert_array_equal(rc.occupancy_grid_to_array(msg), vals)
    xyz = np.array([[0.0, 1.0, 0.1], [2.0, 3.0, 0.2]])
    traj = rc.trajectory_msg("robot1", np.array([1.0, 2.5]), xyz)
    assert isinstance(traj, Trajectory) and traj.robot_id == "robot1" and traj.first_index == 0
    assert rc.stamp_to_s(traj.header.stamp) == 2.5
    stamps, xy = rc.trajectory_from_msg(traj)
    np.testing.assert_array_equal(stamps, [1.0, 2.5])
    np.testing.assert_allclose(xy, xyz[:, :2])


def test_odometry_pose_stamps_and_qos() -> None:
    odom = Odometry()
    odom.header.stamp = rc.s_to_stamp(4.999999999)
    odom.pose.pose.position.x, odom.pose.pose.orientation.w = 2.0, 1.0
    t, p, q = rc.odometry_pose(odom)
    assert t == pytest.approx(4.999999999) and p[0] == 2.0 and q[3] == 1.0
    assert rc.s_to_stamp(1.9999999999).sec == 2
    assert MAP_QOS.depth == 1 and MAP_QOS.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert MAP_QOS.reliability == ReliabilityPolicy.RELIABLE


def test_pointcloud_round_trip_and_foreign_layout():
    from sensor_msgs.msg import PointField

    from ctramp_common.conversions import pointcloud2_to_xyz, xyz_to_pointcloud2

    pts = np.random.default_rng(0).normal(size=(100, 3)).astype(np.float32)
    msg = xyz_to_pointcloud2(pts, frame_id="robot1/lidar", stamp_s=12.5)
    assert msg.point_step == 12 and msg.width == 100 and len(msg.data) == 1200
    np.testing.assert_array_equal(pointcloud2_to_xyz(msg), pts)
    # A cloud with x, y, z, intensity (16-byte points) as other drivers publish.
    rec = np.zeros(100, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("i", "<f4")])
    rec["x"], rec["y"], rec["z"] = pts.T
    msg.fields = list(msg.fields) + [PointField(name="intensity", offset=12, datatype=PointField.FLOAT32, count=1)]
    msg.point_step, msg.row_step, msg.data = 16, 1600, rec.tobytes()
    np.testing.assert_array_equal(pointcloud2_to_xyz(msg), pts)


def test_grid_and_pose_conversions():
    from ctramp_common import conversions as conv
    from ctramp_common.transforms import quat_to_rotation, rotation_to_quat

    h = np.arange(12, dtype=np.float32).reshape(3, 4) / 10
    h[1, 2] = np.nan
    msg = conv.heightmap_to_msg(h, 0.5, 3.25, variance=h * 0 + 0.1)
    assert (msg.width, msg.height) == (4, 3) and msg.data[1 * 4 + 2] != msg.data[1 * 4 + 2]  # NaN at j=1, i=2
    back = conv.heightmap_from_msg(msg)
    np.testing.assert_array_equal(back.elevation, h)
    assert back.confidence is None and back.stamp_s == pytest.approx(3.25)
    occ = conv.heights_to_occupancy(h)
    assert occ[1, 2] == -1 and occ[2, 3] == 100 and occ[0, 1] == 10
    np.testing.assert_array_equal(conv.occupancy_grid_to_array(conv.occupancy_grid_msg(occ, 0.5, 0.0)), occ)
    np.testing.assert_allclose(conv.occupancy_to_heights(occ)[0, 1], 0.1, atol=1e-6)
    for yaw in (0.0, 1.0, 3.0, -2.5):
        q = np.array([0.1, -0.2, np.sin(yaw / 2), np.cos(yaw / 2)])
        q /= np.linalg.norm(q)
        q2 = rotation_to_quat(quat_to_rotation(q))
        assert min(np.abs(q2 - q).max(), np.abs(q2 + q).max()) < 1e-9
    odom = conv.odometry_msg(np.ones(3), np.array([0, 0, 0, 1.0]), np.array([1.0, 0, 0]), np.zeros(3),
                             frame_id="map", child_frame_id="robot1/base_link", stamp_s=1.5)
    assert odom.twist.twist.linear.x == 1.0 and conv.stamp_to_s(odom.header.stamp) == pytest.approx(1.5)
