"""Size-bounded npz shards with a progress journal, so an interrupted build resumes.

Samples are buffered per (kind, split) and written as ``<kind>_<split>_<k:04d>.npz`` (np.savez,
uncompressed) once the buffer reaches ``max_shard_bytes``. Each shard is written to a temporary
name and renamed, then ``progress.json`` records it together with how many samples of each
environment are now on disk. An environment is complete when it was fully processed and all
its samples are in shards; a resumed run skips complete environments and, for an environment
that was cut in the middle of a shard sequence, regenerates its (deterministic) samples and
drops the ones already written.
"""
from __future__ import annotations

import errno
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

JOURNAL = "progress.json"


class DiskFullError(OSError):
    """No space left while writing a shard; finished shards and the journal are intact."""


@dataclass
class Journal:
    path: Path
    options: dict
    shards: list[dict] = field(default_factory=list)          # {file, kind, split, n, seeds}
    flushed: dict[str, dict[str, int]] = field(default_factory=dict)   # seed -> {kind: n on disk}
    totals: dict[str, dict[str, int]] = field(default_factory=dict)    # seed -> {kind: n total}
    skipped: dict[str, str] = field(default_factory=dict)     # bag name -> reason
    size_m: float | None = None                                # environment edge length of the dataset

    @classmethod
    def load_or_create(cls, out: Path, options: dict) -> "Journal":
        path = out / JOURNAL
        if path.is_file():
            state = json.loads(path.read_text())
            if state.get("options") != options:
                raise ValueError(f"{out} holds an interrupted build with different options "
                                 f"({state.get('options')}); use another --out or --overwrite")
            return cls(path, options, state["shards"], state["flushed"], state["totals"], state.get("skipped", {}),
                       state.get("size_m"))
        return cls(path, options)

    def save(self) -> None:
        tmp = self.path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(dict(options=self.options, shards=self.shards, flushed=self.flushed,
                                       totals=self.totals, skipped=self.skipped,
                                       size_m=self.size_m)))
        tmp.replace(self.path)

    def already_flushed(self, seed: int, kind: str) -> int:
        return self.flushed.get(str(seed), {}).get(kind, 0)

    def is_complete(self, seed: int, kinds: tuple[str, ...]) -> bool:
        total = self.totals.get(str(seed))
        return total is not None and all(self.already_flushed(seed, k) >= total.get(k, 0) for k in kinds)

    def next_index(self, kind: str, split: str) -> int:
        return sum(1 for s in self.shards if s["kind"] == kind and s["split"] == split)


def _nbytes(arrays: dict[str, np.ndarray]) -> int:
    return sum(a.nbytes for a in arrays.values())


class ShardWriter:
    """Buffers samples of one kind for each split and writes shards of bounded size."""

    def __init__(self, out: Path, kind: str, journal: Journal, max_shard_bytes: int) -> None:
        self.out, self.kind, self.journal = out, kind, journal
        self.max_shard_bytes = max_shard_bytes
        self._buf: dict[str, list[tuple[int, dict[str, np.ndarray]]]] = {}

    def add(self, split: str, seed: int, arrays: dict[str, np.ndarray]) -> None:
        """Queue an environment's samples (already without the ones on disk); flushes full shards."""
        n = len(next(iter(arrays.values()))) if arrays else 0
        if n == 0:
            return
        per_sample = _nbytes(arrays) / n
        cap = max(1, int(self.max_shard_bytes // per_sample))
        queue = self._buf.setdefault(split, [])
        lo = 0
        while lo < n:
            have = sum(len(next(iter(a.values()))) for _, a in queue)
            take = min(n - lo, cap - have)
            queue.append((seed, {k: v[lo:lo + take] for k, v in arrays.items()}))
            lo += take
            if have + take >= cap:
                self.flush(split)
                queue = self._buf.setdefault(split, [])

    def flush(self, split: str) -> None:
        queue = self._buf.get(split) or []
        if not queue:
            return
        index = self.journal.next_index(self.kind, split)
        name = f"{self.kind}_{split}_{index:04d}.npz"
        keys = queue[0][1].keys()
        arrays = {k: np.concatenate([a[k] for _, a in queue]) for k in keys}
        tmp = self.out / (name + ".tmp")
        try:
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            if exc.errno == errno.ENOSPC:
                raise DiskFullError(errno.ENOSPC, f"no space left on the device writing {self.out / name}; "
                                    "finished shards are intact, free space and rerun to resume") from None
            raise
        tmp.replace(self.out / name)
        seeds: dict[int, int] = {}
        for seed, a in queue:
            seeds[seed] = seeds.get(seed, 0) + len(next(iter(a.values())))
        for seed, n in seeds.items():
            entry = self.journal.flushed.setdefault(str(seed), {})
            entry[self.kind] = entry.get(self.kind, 0) + n
        self.journal.shards.append(dict(file=name, kind=self.kind, split=split, n=len(next(iter(arrays.values()))),
                                        seeds=sorted(seeds)))
        self.journal.save()
        self._buf[split] = []

    def flush_all(self) -> None:
        for split in list(self._buf):
            self.flush(split)
