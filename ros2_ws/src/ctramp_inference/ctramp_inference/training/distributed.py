"""torchrun / DistributedDataParallel plumbing for ctramp-train; a no-op in a plain process.

    torchrun --nproc_per_node 2 -m ctramp_inference.training.train --config cpu --data D --out R
    torchrun --nnodes 2 --node_rank K --master_addr HEAD --master_port 29500 --nproc_per_node 8 \\
        -m ctramp_inference.training.train --config thesis --data D --out R --bf16

torchrun sets RANK / WORLD_SIZE / LOCAL_RANK; ``init()`` then joins the process group (nccl for
CUDA, gloo on the CPU). Each rank trains on its own 1/W share of every epoch (``RankSplitSampler``)
with a per-rank batch of batch_size / W, so the global batch is the preset's. Without torchrun
every helper here returns its input and the loop is exactly the single-process one.
"""
from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch.utils.data import Sampler


@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    local_world_size: int = 1

    @property
    def enabled(self) -> bool:
        return dist.is_available() and dist.is_initialized()

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def launched_by_torchrun() -> bool:
    return "RANK" in os.environ and "WORLD_SIZE" in os.environ


def init(device_name: str) -> tuple[DistInfo, torch.device]:
    """Join torchrun's process group when launched by it; pick this rank's device."""
    from ctramp_inference.training.run_log import pick_device

    if not launched_by_torchrun():
        return DistInfo(), pick_device(device_name)
    info = DistInfo(int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"]), int(os.environ.get("LOCAL_RANK", 0)),
                    int(os.environ.get("LOCAL_WORLD_SIZE", os.environ["WORLD_SIZE"])))
    device = pick_device(device_name)
    if device.type == "cuda":
        device = torch.device("cuda", info.local_rank if device.index is None else device.index)
        torch.cuda.set_device(device)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo", device_id=device
                                if device.type == "cuda" else None)
    return info, device


def close() -> None:
    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


def per_rank_batch(batch_size: int, info: DistInfo) -> int:
    """The preset's batch is the global batch; refuse a split that leaves a rank nothing to train on."""
    if batch_size < info.world_size:
        raise SystemExit(f"ctramp-train: {info.world_size} processes but a batch of {batch_size} samples: each "
                         f"rank needs at least one sample per step; use --nproc_per_node <= {batch_size} "
                         "or a larger --batch-size")
    return batch_size // info.world_size


def wrap(model: torch.nn.Module, info: DistInfo, device: torch.device) -> torch.nn.Module:
    """DistributedDataParallel under torchrun (gradients averaged over ranks), else the model itself."""
    if not info.enabled:
        return model
    ids = [device.index] if device.type == "cuda" else None
    return torch.nn.parallel.DistributedDataParallel(model, device_ids=ids)


def unwrap(model: torch.nn.Module) -> torch.nn.Module:
    return model.module if isinstance(model, torch.nn.parallel.DistributedDataParallel) else model


def gather_with_grad(x: torch.Tensor) -> torch.Tensor:
    """(B_local, ...) on each rank -> (B_global, ...) in rank order, differentiable (as open_clip's
    gather_with_grad): the backward pass sends each rank the gradient of its own rows."""
    if not (dist.is_available() and dist.is_initialized()) or dist.get_world_size() == 1:
        return x
    from torch.distributed.nn.functional import all_gather
    return torch.cat(all_gather(x.contiguous()), dim=0)


def any_rank(flag: bool, device: torch.device) -> bool:
    """True on every rank when it is True on one (e.g. the time budget), so all ranks stop together."""
    if not (dist.is_available() and dist.is_initialized()):
        return flag
    t = torch.tensor([int(flag)], device=device)
    dist.all_reduce(t, op=dist.ReduceOp.MAX)
    return bool(t.item())


def mean_over_ranks(values: dict[str, float], device: torch.device) -> dict[str, float]:
    """Average per-rank epoch means (the same number of batches on every rank), for rank 0's log."""
    if not (dist.is_available() and dist.is_initialized()) or not values:
        return values
    keys = sorted(values)
    t = torch.tensor([values[k] for k in keys], dtype=torch.float64, device=device)
    dist.all_reduce(t)
    return {k: float(v) / dist.get_world_size() for k, v in zip(keys, t.tolist())}


def barrier() -> None:
    if dist.is_available() and dist.is_initialized():
        dist.barrier()


class RankSplitSampler(Sampler[int]):
    """Rank r of W takes every W-th index of ``base``'s order, starting at r, after dropping the
    tail that does not divide by W: no sample is seen twice per epoch and every rank gets the same
    number of batches. All ranks must draw the same base order (the same seeded generator).
    With W = 1 it is ``base`` unchanged, so a plain run keeps its exact sample order."""

    def __init__(self, base: Sampler[int], rank: int = 0, world_size: int = 1) -> None:
        self.base, self.rank, self.world_size = base, rank, world_size

    def __iter__(self) -> Iterator[int]:
        if self.world_size == 1:
            return iter(self.base)
        order = list(self.base)
        usable = len(order) // self.world_size * self.world_size
        return iter(order[self.rank:usable:self.world_size])

    def __len__(self) -> int:
        return len(self.base) // self.world_size  # type: ignore[arg-type]
