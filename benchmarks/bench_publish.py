"""CPU cost of the sim's per-tick publishing, per message: building it and publishing it, apart.

    .venv/bin/python benchmarks/bench_publish.py                  # no subscriber, then one per topic
    .venv/bin/python benchmarks/bench_publish.py --rounds 15 --count 200

Every message ctramp-sim publishes each tick (/clock, a robot's /odom, the /tf of 6 robots, and
at each scan a 5,760-point /points cloud and a /lidar_pose), built three ways:
- ``message``: as the sim built it before it sent CDR bytes (ctramp_common.conversions, a new
  rclpy message per publish; /tf a tf_conversions.TransformBatch updated in place);
- ``reused``: one rclpy message per publisher, its fields assigned in place (the cloud: a new
  message with its data from bytes, the cheapest array assignment rclpy's setter takes);
- ``cdr``: the serialised bytes of ctramp_common.cdr, published with publish(bytes), as the sim does now.
Each is published from this process with the sim's QoS, first with no subscriber, then with one
subscriber process holding one node per topic (with the QoS of the stack's subscribers), so the
DDS path is the one the sim takes. Build and publish are timed call by call with time.thread_time
(this thread's CPU, the sim's main thread; rmw_fastrtps publishes synchronously, in the caller),
the timer's own cost taken off, --count calls back to back (warm caches: the first call after the
thread slept costs tens of us more on a shared machine, whatever it builds), then a --gap-ms pause
in which the reader drains its queue; the variants alternate within each round and each figure is
the median over --rounds rounds of the mean of --count calls. Also printed: the process's CPU (DDS threads
included) and the wall time of a publish, which a blocked or descheduled publish makes longer.
DDS stays on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) in its own --domain-id.
"""
from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Callable

TOPICS = {   # name -> (message type path, the sim's publisher QoS name, the stack's subscriber QoS name)
    "clock": ("rosgraph_msgs.msg:Clock", "CLOCK_QOS", "TIME_SOURCE"),
    "odom": ("nav_msgs.msg:Odometry", "ODOM_QOS", "SENSOR_QOS"),
    "tf": ("tf2_msgs.msg:TFMessage", "TF_QOS", "TF_QOS"),
    "points": ("sensor_msgs.msg:PointCloud2", "SENSOR_QOS", "SENSOR_QOS"),
    "lidar_pose": ("geometry_msgs.msg:PoseStamped", "SENSOR_QOS", "SENSOR_QOS"),
}
ROBOTS = 6
PER_SIM_S = {"clock": 50, "odom": 50 * ROBOTS, "tf": 50, "points": 10 * ROBOTS, "lidar_pose": 10 * ROBOTS}
NS = "/bench_publish"


def _qos(name: str):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from ctramp_common import qos
    if name == "TIME_SOURCE":   # rclpy's TimeSource subscribes to /clock so (every use_sim_time node)
        return QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    return getattr(qos, name)


def _msg_type(path: str):
    module, name = path.split(":")
    return getattr(__import__(module, fromlist=[name]), name)


def serve_subscribers() -> None:
    """The subscriber process: one node per topic, each taking every message, until SIGINT/SIGTERM."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    def interrupt(*_) -> None:
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, interrupt)
    rclpy.init()
    executor = SingleThreadedExecutor()
    for topic, (type_path, _, sub_qos) in TOPICS.items():
        node = rclpy.create_node(f"bench_sub_{topic}")
        node.create_subscription(_msg_type(type_path), f"{NS}/{topic}", lambda msg: None, _qos(sub_qos))
        executor.add_node(node)
    print("ready", flush=True)
    try:
        executor.spin()
    except KeyboardInterrupt:
        pass
    finally:
        executor.shutdown()
        rclpy.try_shutdown()


# ------------------------------------------------------------------ what is built, three ways
@dataclass
class Case:
    topic: str
    variant: str
    build: Callable[[int], object]   # call i -> what publish() is given


def make_cases(count: int) -> list[Case]:
    import numpy as np
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import PointCloud2, PointField

    from ctramp_common import cdr
    from ctramp_common import conversions as conv
    from ctramp_common import tf_conversions as tfc
    from ctramp_common.transforms import rotation_to_quat, yaw_to_quat

    rng = np.random.default_rng(0)
    times = [0.02 * (i + 1) + 1e-4 for i in range(count)]          # one tick each
    stamps = [conv.s_to_sec_nanosec(t) for t in times]
    yaw = rng.uniform(-np.pi, np.pi, count)
    odo = [(np.array([rng.uniform(0, 30), rng.uniform(0, 30), 0.1]), yaw_to_quat(float(a)),
            np.array([0.5, 0.0, 0.0]), np.array([0.0, 0.0, 0.2])) for a in yaw]   # as OdomSample holds them
    rot = [np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]]) for a in yaw]
    scans = [(rng.normal(size=(5760, 3)) * 5).astype(np.float32) for _ in range(4)]
    base, lidar = "robot1/base_link", "robot1/lidar"
    cases: list[Case] = []

    # /clock: the tick's stamp, then the message
    cases.append(Case("clock", "message", lambda i: Clock(clock=conv.s_to_stamp(times[i]))))
    clock_msg = Clock()

    def clock_reused(i: int) -> Clock:
        clock_msg.clock = conv.s_to_stamp(times[i])
        return clock_msg
    cases.append(Case("clock", "reused", clock_reused))
    clock_cdr = cdr.ClockCdr()
    cases.append(Case("clock", "cdr", lambda i: clock_cdr.encode(*conv.s_to_sec_nanosec(times[i]))))

    # one robot's odometry (the sim sends 6 a tick)
    cases.append(Case("odom", "message", lambda i: conv.odometry_msg(
        *odo[i], frame_id="map", child_frame_id=base, stamp_s=times[i])))
    odom_msg = conv.odometry_msg(*odo[0], frame_id="map", child_frame_id=base, stamp_s=0.0)

    def odom_reused(i: int) -> Odometry:
        (position, quaternion, linear, angular), (sec, nanosec) = odo[i], stamps[i]
        s, p, q = odom_msg.header.stamp, odom_msg.pose.pose.position, odom_msg.pose.pose.orientation
        s.sec, s.nanosec = sec, nanosec
        p.x, p.y, p.z = position.tolist()
        q.x, q.y, q.z, q.w = quaternion.tolist()
        twist = odom_msg.twist.twist
        twist.linear.x, twist.linear.y, twist.linear.z = linear.tolist()
        twist.angular.x, twist.angular.y, twist.angular.z = angular.tolist()
        return odom_msg
    cases.append(Case("odom", "reused", odom_reused))
    odom_cdr = cdr.OdometryCdr("map", base)
    cases.append(Case("odom", "cdr", lambda i: odom_cdr.encode(*stamps[i], *odo[i])))

    # /tf: 6 robots' map -> odom (identity, the stamp only: no odometry noise) and odom -> base_link
    edges = [e for k in range(ROBOTS) for e in tfc.robot_edges(f"robot{k + 1}")]
    batch = tfc.TransformBatch(edges)

    def tf_message(i: int):
        stamp = conv.s_to_stamp(times[i])   # the sim shares the tick's stamp with /clock
        for k in range(ROBOTS):
            position, quaternion, _, _ = odo[(i + k) % count]
            batch.update(2 * k, stamp)
            batch.update(2 * k + 1, stamp, position, quaternion)
        return batch.message
    cases.append(Case("tf", "message", tf_message))
    tf_cdr = cdr.TFMessageCdr(edges)

    def tf_encoded(i: int) -> bytes:
        sec, nanosec = stamps[i]
        for k in range(ROBOTS):
            position, quaternion, _, _ = odo[(i + k) % count]
            tf_cdr.set(2 * k, sec, nanosec)
            tf_cdr.set(2 * k + 1, sec, nanosec, position, quaternion)
        return tf_cdr.encode()
    cases.append(Case("tf", "cdr", tf_encoded))

    # one scan's cloud and LiDAR pose (the sim sends 6 of each per 5 ticks)
    cases.append(Case("points", "message", lambda i: conv.xyz_to_pointcloud2(
        scans[i % 4], frame_id=lidar, stamp_s=times[i])))
    fields = [PointField(name=n, offset=4 * k, datatype=PointField.FLOAT32, count=1) for k, n in enumerate("xyz")]

    def cloud_from_bytes(i: int) -> PointCloud2:
        pts = scans[i % 4]
        msg = PointCloud2(height=1, width=pts.shape[0], fields=fields, is_bigendian=False, point_step=12,
                          row_step=12 * pts.shape[0], is_dense=bool(np.isfinite(pts).all()))
        msg.header.frame_id, msg.header.stamp = lidar, conv.s_to_stamp(times[i])
        msg.data = pts.tobytes()   # array.array('B', bytes): one memcpy
        return msg
    cases.append(Case("points", "reused", cloud_from_bytes))
    cloud_cdr = cdr.PointCloud2Cdr(lidar)
    cases.append(Case("points", "cdr", lambda i: cloud_cdr.encode(*stamps[i], scans[i % 4])))

    cases.append(Case("lidar_pose", "message", lambda i: conv.pose_stamped_msg(
        odo[i][0], rotation_to_quat(rot[i]), frame_id="map", stamp_s=times[i])))
    pose_msg = PoseStamped()
    pose_msg.header.frame_id = "map"

    def pose_reused(i: int) -> PoseStamped:
        s, p, q = pose_msg.header.stamp, pose_msg.pose.position, pose_msg.pose.orientation
        s.sec, s.nanosec = stamps[i]
        p.x, p.y, p.z = odo[i][0].tolist()
        q.x, q.y, q.z, q.w = rotation_to_quat(rot[i]).tolist()
        return pose_msg
    cases.append(Case("lidar_pose", "reused", pose_reused))
    pose_cdr = cdr.PoseStampedCdr("map")
    cases.append(Case("lidar_pose", "cdr", lambda i: pose_cdr.encode(*stamps[i], odo[i][0],
                                                                      rotation_to_quat(rot[i]))))
    return cases


# ------------------------------------------------------------------ timing
def timer_overhead_s() -> float:
    laps = []
    for _ in range(2000):
        c0 = time.thread_time()
        laps.append(time.thread_time() - c0)
    return statistics.median(laps)


def one_round(case: Case, pub, count: int, overhead_s: float) -> dict[str, float]:
    """Mean per call over count back-to-back calls: build and publish thread CPU, publish process
    CPU and wall [us]."""
    build = publish = publish_proc = publish_wall = 0.0
    for i in range(count):
        c0 = time.thread_time()
        msg = case.build(i)
        c1 = time.thread_time()
        p1, w1 = time.process_time(), time.perf_counter()
        pub.publish(msg)
        w2, p2 = time.perf_counter(), time.process_time()
        c2 = time.thread_time()
        build += c1 - c0 - overhead_s
        publish += c2 - c1 - overhead_s
        publish_proc += p2 - p1
        publish_wall += w2 - w1
    scale = 1e6 / count
    return {"build": build * scale, "publish": publish * scale, "publish_proc": publish_proc * scale,
            "publish_wall": publish_wall * scale}


def measure(cases: list[Case], pubs: dict, args) -> dict[tuple[str, str], dict[str, float]]:
    overhead_s = timer_overhead_s()
    rounds: dict[tuple[str, str], list[dict[str, float]]] = {(c.topic, c.variant): [] for c in cases}
    for _ in range(args.rounds):
        for case in cases:   # variants alternate, so a load that changes weighs on all alike
            rounds[(case.topic, case.variant)].append(one_round(case, pubs[case.topic], args.count, overhead_s))
            time.sleep(args.gap_ms / 1000.0)   # the readers drain their queues
    return {key: {k: statistics.median(r[k] for r in rs) for k in rs[0]} for key, rs in rounds.items()}


def wait_matched(node, pubs: dict, want: int, timeout_s: float = 30.0) -> bool:
    import rclpy
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() >= want for p in pubs.values()):
            return True
        rclpy.spin_once(node, timeout_sec=0.05)
    return False


def report(results: dict[str, dict], cases: list[Case]) -> None:
    modes = list(results)
    print("\nCPU us per message, this thread (median of rounds); `publish` is publish() alone, "
          "`total` build + publish; the last column: the process's CPU and the wall time of publish()")
    print("| message | variant | build | " + " | ".join(f"publish, {m}" for m in modes)
          + f" | total, {modes[-1]} | publish process CPU / wall, {modes[-1]} |")
    print("|---|---|---|" + "---|" * (len(modes) + 2))
    for c in cases:
        r = {m: results[m][(c.topic, c.variant)] for m in modes}
        last = r[modes[-1]]
        print(f"| {c.topic} | {c.variant} | {last['build']:.1f} | "
              + " | ".join(f"{r[m]['publish']:.1f}" for m in modes)
              + f" | {last['build'] + last['publish']:.1f} | {last['publish_proc']:.1f} / {last['publish_wall']:.1f} |")
    print(f"\nPer simulated second with {ROBOTS} robots ({', '.join(f'{t} x{n}' for t, n in PER_SIM_S.items())}), "
          "build + publish, this thread:")
    for mode in modes:
        totals = {}
        for variant in ("message", "cdr"):
            totals[variant] = sum(PER_SIM_S[t] * (results[mode][(t, variant)]["build"]
                                                  + results[mode][(t, variant)]["publish"]) for t in PER_SIM_S)
        print(f"  {mode}: message {totals['message'] / 1e6:.4f} CPU-s, cdr {totals['cdr'] / 1e6:.4f} CPU-s, "
              f"saved {(totals['message'] - totals['cdr']) / 1e6:.4f} CPU-s per sim-s")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--count", type=int, default=60, help="calls back to back per round and variant")
    ap.add_argument("--gap-ms", type=float, default=100.0, help="pause after each variant's calls (not timed)")
    ap.add_argument("--domain-id", type=int, default=101, help="ROS_DOMAIN_ID (the tests take 1..100)")
    ap.add_argument("--serve-subscribers", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_STATIC_PEERS", None)
    os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    if args.serve_subscribers:
        serve_subscribers()
        return

    import rclpy

    from ctramp_common.sysinfo import cpu_model
    print(f"CPU: {cpu_model()}; load average {os.getloadavg()[0]:.2f} at the start; "
          f"{args.rounds} rounds of {args.count} calls a variant")
    rclpy.init()
    node = rclpy.create_node("bench_publish")
    pubs = {t: node.create_publisher(_msg_type(type_path), f"{NS}/{t}", _qos(pub_qos))
            for t, (type_path, pub_qos, _) in TOPICS.items()}
    cases = make_cases(args.count)
    results = {}
    try:
        results["no subscriber"] = measure(cases, pubs, args)
        sub = subprocess.Popen([sys.executable, __file__, "--serve-subscribers", "--domain-id", str(args.domain_id)],
                               stdout=subprocess.PIPE, text=True)
        try:
            if sub.stdout.readline().strip() != "ready" or not wait_matched(node, pubs, 1):
                raise SystemExit("the subscriber process did not match every topic within 30 s")
            results["1 subscriber"] = measure(cases, pubs, args)
        finally:
            sub.send_signal(signal.SIGINT)
            try:
                sub.wait(timeout=10)
            except subprocess.TimeoutExpired:
                sub.kill()
                sub.wait()
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    report(results, cases)
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
