"""Run under torchrun by test_distributed_training.py: the global-batch CLIP loss and its gradients.

    torchrun --standalone --nproc_per_node 2 ddp_clip_probe.py DATASET_DIR OUT.json

Every rank builds the same tiny CTrAMP (same seed) and takes its half of one batch of 8 pairs;
ctramp_step_loss through DistributedDataParallel gathers the embeddings, so its loss and (after
DDP's gradient averaging) its gradients must equal one process's on the whole batch. Eval mode:
BatchNorm then uses running statistics, so a sample's embedding does not depend on its batch.
"""
from __future__ import annotations

import copy
import json
import sys

import torch
from torch.utils.data import DataLoader

from ctramp_inference.models.clip import clip_loss
from ctramp_inference.models.inputs import map_channels
from ctramp_inference.training import distributed
from ctramp_inference.training.configs import tiny_preset
from ctramp_inference.training.datasets import PairDataset
from ctramp_inference.training.run_log import seed_everything
from ctramp_inference.training.steps import build_ctramp, ctramp_step_loss

BATCH = 8


def main(data_dir: str, out_json: str) -> None:
    torch.set_num_threads(1)
    info, device = distributed.init("cpu")
    preset = tiny_preset(32)
    seed_everything(preset.seed)
    net = build_ctramp(preset).eval()
    reference = copy.deepcopy(net)
    batch = next(iter(DataLoader(PairDataset(data_dir, "train", preset.map_cells), batch_size=BATCH)))
    share = BATCH // info.world_size
    local = {k: v[info.rank * share:(info.rank + 1) * share] for k, v in batch.items()}

    model = distributed.wrap(net, info, device)
    loss = ctramp_step_loss(model, local, device, bf16=False)
    loss.backward()

    t, m, scale = reference(batch["tokens"], batch["attention_mask"], map_channels(batch["height"]))
    ref_loss = clip_loss(t, m, scale)
    ref_loss.backward()
    grad_diff = max(float((a.grad - b.grad).abs().max()) for a, b in zip(net.parameters(), reference.parameters())
                    if a.grad is not None)
    grad_scale = max(float(b.grad.abs().max()) for b in reference.parameters() if b.grad is not None)
    if info.is_main:
        with open(out_json, "w") as f:
            json.dump({"world_size": info.world_size, "dist_loss": float(loss.detach()), "single_loss": float(ref_loss.detach()),
                       "max_grad_diff": grad_diff, "max_grad": grad_scale}, f)
    distributed.close()


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
