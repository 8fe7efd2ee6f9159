"""ctramp-play and TF: a bag's own /tf and /tf_static are played as recorded (tf2's QoS); a bag without
/tf gets map -> robotN/odom (identity) -> robotN/base_link (the recorded odometry) from its odometry."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ctramp_common.bag_types import ctramp_typestore
from ctramp_tools.bag_sequence import BagSequence
from ctramp_tools.odom_tf import robot_of_odom_topic

N_ODOM = 20   # per robot, 0.1 s apart


def test_robot_of_odom_topic() -> None:
    assert robot_of_odom_topic("/robot3/odom") == "robot3"
    assert robot_of_odom_topic("/robot3/odom", "std_msgs/msg/String") is None
    assert all(robot_of_odom_topic(t) is None for t in ("/odom", "/robot1/points", "/a/b/odom", "//odom"))


def write_bag(base: Path, with_tf: bool) -> None:
    """Two robots' odometry (x = robot index + 0.1 k) and, with_tf, the /tf and /tf_static they had."""
    ts = ctramp_typestore()
    t = ts.types
    time, header = t["builtin_interfaces/msg/Time"], t["std_msgs/msg/Header"]
    vec, quat = t["geometry_msgs/msg/Vector3"], t["geometry_msgs/msg/Quaternion"]
    seq = BagSequence(base, ts)
    for r in (1, 2):
        seq.add_topic(f"/robot{r}/odom", "nav_msgs/msg/Odometry")
    if with_tf:
        seq.add_topic("/tf", "tf2_msgs/msg/TFMessage")
        seq.add_topic("/tf_static", "tf2_msgs/msg/TFMessage")

    def tf(parent: str, child: str, stamp, x: float):
        return t["geometry_msgs/msg/TransformStamped"](header(stamp, parent), child, t["geometry_msgs/msg/Transform"](
            vec(x, 0.0, 0.0), quat(0.0, 0.0, 0.0, 1.0)))

    if with_tf:
        static = t["tf2_msgs/msg/TFMessage"]([tf("robot1/base_link", "robot1/lidar", time(0, 0), 0.25)])
        seq.write("/tf_static", 1, ts.serialize_cdr(static, "tf2_msgs/msg/TFMessage"))
    cov = np.zeros(36)
    for k in range(N_ODOM):
        stamp = time(10, 100_000_000 * k)
        for r in (1, 2):
            pose = t["geometry_msgs/msg/Pose"](t["geometry_msgs/msg/Point"](r + 0.1 * k, 5.0, 0.1),
                                               quat(0.0, 0.0, 0.6, 0.8))
            twist = t["geometry_msgs/msg/Twist"](vec(0.0, 0.0, 0.0), vec(0.0, 0.0, 0.0))
            odom = t["nav_msgs/msg/Odometry"](header(stamp, "map"), f"robot{r}/base_link",
                                              t["geometry_msgs/msg/PoseWithCovariance"](pose, cov),
                                              t["geometry_msgs/msg/TwistWithCovariance"](twist, cov))
            t_ns = 10_000_000_000 + 100_000_000 * k + r
            seq.write(f"/robot{r}/odom", t_ns, ts.serialize_cdr(odom, "nav_msgs/msg/Odometry"))
            if with_tf:
                recorded = t["tf2_msgs/msg/TFMessage"]([tf("map", f"robot{r}/odom", stamp, 100.0 + r)])
                seq.write("/tf", t_ns, ts.serialize_cdr(recorded, "tf2_msgs/msg/TFMessage"))
    seq.close()


def play(ros_node, spawn, bag: Path) -> dict[str, list]:
    from tf2_msgs.msg import TFMessage

    from ctramp_common.qos import TF_QOS, TF_STATIC_LISTENER_QOS

    got: dict[str, list] = {"tf": [], "static": []}
    ros_node.node.create_subscription(TFMessage, "/tf", got["tf"].append, TF_QOS)
    ros_node.node.create_subscription(TFMessage, "/tf_static", got["static"].append, TF_STATIC_LISTENER_QOS)
    player = spawn(["python", "-m", "ctramp_tools.player", str(bag), "--rate", "4.0", "--start-delay", "4.0"],
                   name="player")
    assert ros_node.spin_until(lambda: player.poll() is not None, 60.0), player.log_path.read_text()
    assert player.returncode == 0, player.log_path.read_text()
    ros_node.spin_until(lambda: len(got["tf"]) >= 2 * N_ODOM, 5.0)
    # The player starts after a fixed delay, not when we have matched it: on a busy machine the
    # first few messages can go before discovery ends, so what arrived is checked, not its count.
    assert len(got["tf"]) >= N_ODOM, len(got["tf"])
    return got


@pytest.mark.ros
def test_a_bag_without_tf_gets_it_from_its_odometry(tmp_path: Path, ros_node, spawn) -> None:
    write_bag(tmp_path / "bag", with_tf=False)
    got = play(ros_node, spawn, tmp_path / "bag")
    assert got["static"] == []     # no mount is made up
    for msg in got["tf"]:
        (to_odom, to_base) = msg.transforms
        robot = to_base.child_frame_id.split("/")[0]
        assert (to_odom.header.frame_id, to_odom.child_frame_id) == ("map", f"{robot}/odom")
        assert (to_base.header.frame_id, to_base.child_frame_id) == (f"{robot}/odom", f"{robot}/base_link")
        assert to_odom.header.stamp == to_base.header.stamp and to_base.header.stamp.sec == 10
        k = round(to_base.header.stamp.nanosec / 1e8)
        assert to_odom.transform.translation.x == 0.0 and to_odom.transform.rotation.w == 1.0
        assert to_base.transform.translation.x == pytest.approx(int(robot[-1]) + 0.1 * k)
        assert (to_base.transform.rotation.z, to_base.transform.rotation.w) == (0.6, 0.8)


@pytest.mark.ros
def test_a_bags_own_tf_is_played_as_recorded(tmp_path: Path, ros_node, spawn) -> None:
    write_bag(tmp_path / "bag", with_tf=True)
    got = play(ros_node, spawn, tmp_path / "bag")
    assert {len(m.transforms) for m in got["tf"]} == {1}                  # nothing made up beside them
    assert {m.transforms[0].transform.translation.x for m in got["tf"]} == {101.0, 102.0}
    assert len(got["static"]) == 1 and got["static"][0].transforms[0].child_frame_id == "robot1/lidar"
