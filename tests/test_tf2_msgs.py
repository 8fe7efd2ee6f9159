"""The tf2_msgs built at set-up (tools/gen_tf2_msgs.py, tools/build_msgs.sh) is Jazzy's: its RIHS01
type hashes equal those rosbags computes for ROS 2 Jazzy, in the installed type description and on
the wire, so RViz, Foxglove and tf2_echo on a full install read the stack's /tf."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_typestore

JAZZY = get_typestore(Stores.ROS2_JAZZY)


def installed_hashes(name: str) -> dict[str, str]:
    sidecar = Path(sys.prefix) / "share" / "tf2_msgs" / "msg" / f"{name}.json"
    assert sidecar.is_file(), f"{sidecar} missing: run make setup"
    return {h["type_name"]: h["hash_string"] for h in json.loads(sidecar.read_text())["type_hashes"]}


@pytest.mark.parametrize("name", ["TFMessage", "TF2Error"])
def test_installed_type_hash_is_jazzys(name: str) -> None:
    typename = f"tf2_msgs/msg/{name}"
    assert installed_hashes(name)[typename] == JAZZY.hash_rihs01(typename)


def test_every_message_of_the_jazzy_typestore_is_built() -> None:
    import tf2_msgs.msg

    names = {t.rsplit("/", 1)[1] for t in JAZZY.fielddefs if t.startswith("tf2_msgs/msg/")}
    assert names == {"TFMessage", "TF2Error"}
    assert all(hasattr(tf2_msgs.msg, n) for n in names)


@pytest.mark.ros
def test_a_tf_publisher_advertises_jazzys_hash(ros_node) -> None:
    from tf2_msgs.msg import TFMessage

    from ctramp_common.qos import TF_QOS

    ros_node.node.create_publisher(TFMessage, "/tf", TF_QOS)
    infos = ros_node.node.get_publishers_info_by_topic("/tf")
    assert len(infos) == 1 and infos[0].topic_type == "tf2_msgs/msg/TFMessage"
    assert str(infos[0].topic_type_hash) == JAZZY.hash_rihs01("tf2_msgs/msg/TFMessage")
