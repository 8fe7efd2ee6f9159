"""CloudQueue: stamp order, bounded size, release once odometry covers a stamp, overdue rule."""
from ctramp_mapping.cloud_queue import CloudQueue


def test_sorted_release_and_bound() -> None:
    q: CloudQueue[str] = CloudQueue(max_items=3)
    assert q.push(2.0, "b") and q.push(1.0, "a") and q.push(5.0, "e")
    assert [s for s, _ in q.pop_ready(newest_pose_s=2.5)] == [1.0, 2.0]   # 5.0 waits for odometry
    assert len(q) == 1
    assert q.push(3.0, "c") and q.push(4.0, "d")
    assert not q.push(6.0, "f")          # full: the oldest (3.0) is dropped
    assert [item for _, item in q.pop_ready(newest_pose_s=0.0, force=True)] == ["d", "e", "f"]
    assert len(q) == 0


def test_overdue_when_far_ahead_or_half_full() -> None:
    q: CloudQueue[int] = CloudQueue(max_items=8)
    assert not q.overdue(0.0, wait_s=0.5)
    q.push(10.0, 1)
    assert q.overdue(newest_pose_s=9.0, wait_s=0.5) and not q.overdue(newest_pose_s=9.8, wait_s=0.5)
    for k in range(4):
        q.push(9.9 - k * 0.01, k)
    assert q.overdue(newest_pose_s=9.95, wait_s=5.0)   # 5 items > 8 // 2
