"""Clouds waiting for odometry to cover their stamp, kept in stamp order (plain Python, no rclpy).

A cloud is fused once the newest odometry pose is at least as new as the cloud, so its pose is
interpolated rather than extrapolated. The queue is bounded: when full, the oldest cloud is
dropped; a cloud that waited longer than its budget is fused anyway (its pose lookup decides).
Sorted insertion means a cloud far ahead of odometry does not hold back older ones.
"""
from __future__ import annotations

from collections import deque
from typing import Generic, Iterator, TypeVar

T = TypeVar("T")


class CloudQueue(Generic[T]):
    def __init__(self, max_items: int) -> None:
        self.max_items = max_items
        self._items: deque[tuple[float, T]] = deque()

    def __len__(self) -> int:
        return len(self._items)

    def push(self, stamp_s: float, item: T) -> bool:
        """Insert in stamp order; returns False when the oldest item had to be dropped to make room."""
        dropped = False
        if len(self._items) >= self.max_items:
            self._items.popleft()
            dropped = True
        at = len(self._items)
        while at > 0 and self._items[at - 1][0] > stamp_s:
            at -= 1
        self._items.insert(at, (stamp_s, item))
        return not dropped

    def pop_ready(self, newest_pose_s: float, force: bool = False) -> Iterator[tuple[float, T]]:
        """Yield (stamp, item) oldest first while odometry covers the stamp (every item when force)."""
        while self._items and (force or self._items[0][0] <= newest_pose_s):
            yield self._items.popleft()

    def overdue(self, newest_pose_s: float, wait_s: float) -> bool:
        """True when the newest waiting item is more than wait_s ahead of odometry, or the queue is half full."""
        if not self._items:
            return False
        return self._items[-1][0] - newest_pose_s > wait_s or len(self._items) > self.max_items // 2
