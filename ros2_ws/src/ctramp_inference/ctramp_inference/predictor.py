"""Map predictor: a trained ensemble behind the API of docs/dataset_format.md.

    predictor = MapPredictor.load("runs/cpu/models", method="fill_residual")   # or vae, vae_cl, vae_traj_raster
    pred = predictor.predict(height, peer_traj_xy)   # height (C, C) float32 [m] NaN unknown, any C
    pred.height, pred.obstacle_prob, pred.confidence, pred.predicted_mask   # all (C, C)

The input is resampled to the model's map size (mean over known cells when shrinking, nearest when
growing; masks nearest), outputs are resampled back (bilinear) and post-processed at the input's
resolution, so observed cells are exactly the input's. NaN never reaches a network: heights go
through nan_to_num and a known-mask channel. The peer trajectory is (N, 2) x, y [m] in the map
frame (NaN rows ignored; ``None`` or empty allowed — then ``vae_cl``/``vae_traj_raster`` see an
empty trajectory). Model directory layout: see ctramp_inference.models.bundle.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ctramp_inference.models.bundle import load_ensemble, required_files
from ctramp_inference.models.ensemble import DEFAULT_METHOD, MapCompletionEnsemble, combine_prediction
from ctramp_inference.models.inputs import (HEIGHT_SCALE_M, map_channels, rasterize_trajectory, resample_field,
                                            resample_height)
from ctramp_inference.models.prefill import prefill_channels
from ctramp_inference.models.serialization import ModelLoadError
from ctramp_inference.tokenizer import tokenize

__all__ = ["LIVE_OPTIONS", "MapPredictor", "Prediction", "PredictedFields", "ModelLoadError", "required_model_files"]


def required_model_files(method: str = DEFAULT_METHOD) -> list[str]:
    """Files (relative to the model directory) that MapPredictor.load(model_dir, method) needs."""
    return required_files(method)


@dataclass
class Prediction:
    height: np.ndarray          # (C, C) float32 [m]: observed kept, predicted filled, NaN elsewhere
    obstacle_prob: np.ndarray   # (C, C) float32: network probability on unknown cells, 0/1 observed
    confidence: np.ndarray      # (C, C) float32 in [0, 1]: 1 observed, 0 not predicted
    predicted_mask: np.ndarray  # (C, C) bool: cells this prediction filled


@dataclass
class PredictedFields:
    """What the network says about every cell, before ``combine_prediction``'s fill rule."""
    obstacle_prob: np.ndarray          # (C, C) float32, calibrated offset applied
    region_prob: np.ndarray            # (C, C) float32: probability the peer's map knows the cell
    terrain_m: np.ndarray              # (C, C) float32 [m]
    obstacle_top_m: np.ndarray | None  # (C, C) float32 [m] where the model learns it


# What the live inference node loads with: faster, equal to the default up to float rounding
LIVE_OPTIONS = {"channels_last": True, "fold_batchnorm": True, "trace": True}


class _TensorOutputs(torch.nn.Module):
    """The ensemble's map networks (``complete``) with their tensor outputs as a tuple in a fixed
    key order, which is what tracing needs. The latents, tuples of tensors, are left out, since
    prediction does not use them. The trajectory embedding stays outside: its transformer trims
    padding to each input's length, which a trace would freeze."""

    def __init__(self, model: MapCompletionEnsemble, keys: tuple[str, ...]) -> None:
        super().__init__()
        self.model, self.keys = model, keys

    def forward(self, x: torch.Tensor, *cond: torch.Tensor) -> tuple[torch.Tensor, ...]:
        out = self.model.complete(x, *cond)
        return tuple(out[k] for k in self.keys)


class MapPredictor:
    """``channels_last``: run the convolutions on NHWC tensors; ``fold_batchnorm``: fold each
    BatchNorm into the convolution before it (models/vae.fold_batchnorm). On the 2-core CPUs
    measured (one torch thread) each takes 10-25 % off a forward pass; outputs differ by float
    rounding (~1e-5 in the logits), so the live inference node uses both and the offline
    evaluations, whose committed figures are reproduced bit for bit, neither. ``trace``: run a
    frozen TorchScript trace of the network (made once here, on an input of the model's fixed
    shape), which drops the Python of ~40 module calls per pass; its outputs equal the eager
    network's bit for bit (docs/performance.md)."""

    def __init__(self, model: MapCompletionEnsemble, device: str | torch.device = "cpu",
                 channels_last: bool = False, fold_batchnorm: bool = False, trace: bool = False) -> None:
        self.device = torch.device(device)
        self.memory_format = torch.channels_last if channels_last else torch.contiguous_format
        model = model.fold_batchnorm() if fold_batchnorm else model   # folds copies in eval mode
        self.model = model.to(self.device).eval().to(memory_format=self.memory_format)
        self.cfg = model.cfg
        self.region_threshold = self.cfg.region_threshold
        self._output_keys: tuple[str, ...] = ()
        self._traced = self._trace() if trace else None

    @classmethod
    def load(cls, model_dir: str | Path, method: str = DEFAULT_METHOD, device: str | torch.device = "cpu",
             channels_last: bool = False, fold_batchnorm: bool = False, trace: bool = False) -> "MapPredictor":
        """Rebuild the ensemble from <model_dir>/<method>/ (raises ModelLoadError naming the file)."""
        return cls(load_ensemble(model_dir, method), device, channels_last, fold_batchnorm, trace)

    @property
    def method(self) -> str:
        return self.cfg.method

    def _inputs(self, height_s: np.ndarray, traj: np.ndarray) -> tuple[torch.Tensor, dict]:
        if self.method == "fill_residual":
            x = torch.from_numpy(prefill_channels(height_s, traj, self.cfg.size_m,
                                                  self.cfg.observed_obstacle_threshold_m))[None]
            return x.to(self.device), {}
        x = map_channels(torch.from_numpy(height_s)[None])  # (1, 2, S, S), finite
        if self.method == "vae_traj_raster":
            raster = rasterize_trajectory(traj, self.cfg.map_cells, self.cfg.size_m)
            x = torch.cat([x, torch.from_numpy(raster)[None, None]], dim=1)  # (1, 3, S, S)
        kwargs = {}
        if self.method == "vae_cl":
            tokens, mask = tokenize(traj, self.cfg.size_m)
            kwargs = {"tokens": torch.from_numpy(tokens)[None].to(self.device),
                      "attention_mask": torch.from_numpy(mask)[None].to(self.device)}
        return x.to(self.device), kwargs

    def _network_inputs(self, x: torch.Tensor, kwargs: dict) -> tuple[torch.Tensor, ...]:
        """(x, and the trajectory embedding where the method has one): what the traced part takes."""
        x = x.contiguous(memory_format=self.memory_format)
        if self.model.trajectory_encoder is None:
            return (x,)
        return x, self.model.trajectory_embedding(kwargs["tokens"], kwargs["attention_mask"])

    def _trace(self) -> torch.jit.ScriptModule:
        """A frozen trace of the map networks, on inputs of the fixed shape every prediction has."""
        s = self.cfg.map_cells
        height = np.full((s, s), np.nan, np.float32)
        height[:, : s // 2] = 0.1
        path = np.linspace(0.2, 0.8, 40)[:, None] * np.full((1, 2), self.cfg.size_m)
        with torch.no_grad():
            example = self._network_inputs(*self._inputs(height, path))
            out = self.model.complete(*example)
            self._output_keys = tuple(k for k, v in out.items() if isinstance(v, torch.Tensor))
            with warnings.catch_warnings():
                # The VAE's shape check is constant for the fixed input shape. torch marks torch.jit
                # deprecated in favour of torch.compile, which here was slower (10.6 against 9.9 ms a
                # pass), not bit-identical, 26 s to compile and needs a C++ compiler at run time;
                # requirements.txt pins torch, and tests check the trace against the eager network.
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                warnings.simplefilter("ignore", DeprecationWarning)
                traced = torch.jit.trace(_TensorOutputs(self.model, self._output_keys), example, check_trace=False)
                return torch.jit.freeze(traced.eval())

    def _forward(self, x: torch.Tensor, kwargs: dict) -> dict:
        if self._traced is None:
            return self.model(x.contiguous(memory_format=self.memory_format), **kwargs)
        return dict(zip(self._output_keys, self._traced(*self._network_inputs(x, kwargs))))

    @torch.no_grad()
    def fields(self, height: np.ndarray, peer_traj_xy: np.ndarray | None = None) -> "PredictedFields":
        """The network's per-cell outputs at the input's resolution, before the fill rule."""
        height = np.asarray(height, dtype=np.float32)
        if height.ndim != 2 or height.shape[0] != height.shape[1] or height.shape[0] < 2:
            raise ValueError(f"height must be a square (C, C) array, got shape {height.shape}")
        traj = np.zeros((0, 2)) if peer_traj_xy is None else np.asarray(peer_traj_xy, dtype=np.float64)
        if traj.size and (traj.ndim != 2 or traj.shape[1] != 2):
            raise ValueError(f"peer_traj_xy must be (N, 2) x, y [m], got shape {traj.shape}")
        traj = traj.reshape(-1, 2)
        cells_in = height.shape[0]
        height_s = resample_height(height, self.cfg.map_cells)
        x, kwargs = self._inputs(height_s, traj)
        out = self._forward(x, kwargs)
        out = {k: v.contiguous() if isinstance(v, torch.Tensor) else v for k, v in out.items()}
        obstacle_prob = torch.sigmoid(out["obstacle_logit"][0] + self.cfg.obstacle_logit_offset).cpu().numpy()
        region_prob = torch.sigmoid(out["region_logit"][0]).cpu().numpy()
        terrain_m = out["terrain"][0].cpu().numpy() * HEIGHT_SCALE_M
        top_m = None
        if "obstacle_top" in out:
            top_m = resample_field(out["obstacle_top"][0].cpu().numpy() * HEIGHT_SCALE_M, cells_in)
        return PredictedFields(obstacle_prob=np.clip(resample_field(obstacle_prob, cells_in), 0.0, 1.0),
                               region_prob=np.clip(resample_field(region_prob, cells_in), 0.0, 1.0),
                               terrain_m=resample_field(terrain_m, cells_in), obstacle_top_m=top_m)

    def predict(self, height: np.ndarray, peer_traj_xy: np.ndarray | None = None,
                region_threshold: float | None = None) -> Prediction:
        height = np.asarray(height, dtype=np.float32)
        f = self.fields(height, peer_traj_xy)
        thr = self.region_threshold if region_threshold is None else region_threshold
        h, obs, conf, mask = combine_prediction(height, f.obstacle_prob, f.region_prob, f.terrain_m, self.cfg, thr,
                                                obstacle_top_m=f.obstacle_top_m)
        return Prediction(height=h, obstacle_prob=obs, confidence=conf, predicted_mask=mask)
