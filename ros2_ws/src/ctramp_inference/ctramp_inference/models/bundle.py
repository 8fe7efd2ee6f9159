"""Model directory layout (written by ctramp-train, read by the predictor and evaluation).

    <model_dir>/ctramp.json                  {"kind": "ctramp", "format_version": 1, "config": CTrAMPConfig}
    <model_dir>/ctramp.safetensors           full CTrAMP state dict (both encoders + logit_scale)
    <model_dir>/<method>/ensemble.json       {"kind": "ensemble", "format_version": 1, "config": EnsembleConfig}
    <model_dir>/<method>/obstacle.safetensors    VAE1 (obstacle + predicted-region logits)
    <model_dir>/<method>/terrain.safetensors     VAE2 (terrain height)
    <model_dir>/<method>/trajectory_encoder.safetensors   vae_cl only: the trajectory encoder the
                                             VAEs were trained with (a copy, so retraining CTrAMP
                                             never silently changes a trained vae_cl)
    <model_dir>/fill_residual/network.safetensors   fill_residual: its one network (all four heads)
                                             in place of obstacle/terrain.safetensors

<method> is one of vae, vae_cl, vae_traj_raster, fill_residual.
"""
from __future__ import annotations

from pathlib import Path

from ctramp_inference.models.clip import CTrAMP, CTrAMPConfig
from ctramp_inference.models.ensemble import DEFAULT_METHOD, METHODS, EnsembleConfig, MapCompletionEnsemble
from ctramp_inference.models.serialization import (ModelLoadError, load_json, load_weights_into, save_json,
                                                   save_weights)

FORMAT_VERSION = 1


def required_files(method: str = DEFAULT_METHOD) -> list[str]:
    """Paths, relative to the model directory, that predicting with ``method`` reads."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    stems = ("network",) if method == "fill_residual" else ("obstacle", "terrain")
    files = [f"{method}/ensemble.json"] + [f"{method}/{stem}.safetensors" for stem in stems]
    if method == "vae_cl":
        files.append(f"{method}/trajectory_encoder.safetensors")
    return files


def save_ctramp(model: CTrAMP, model_dir: str | Path) -> None:
    model_dir = Path(model_dir)
    save_weights(model, model_dir / "ctramp.safetensors")
    save_json({"kind": "ctramp", "format_version": FORMAT_VERSION, "config": model.cfg.to_dict()},
              model_dir / "ctramp.json")


def _config_from(meta: dict, path: Path, kind: str, cls: type):
    if meta.get("kind") != kind or "config" not in meta:
        raise ModelLoadError(f"{path}: not a {kind} model config (kind={meta.get('kind')!r})")
    try:
        return cls(**meta["config"])
    except (TypeError, ValueError) as exc:
        raise ModelLoadError(f"{path}: invalid {kind} config ({exc})") from exc


def load_ctramp(model_dir: str | Path) -> CTrAMP:
    model_dir = Path(model_dir)
    cfg = _config_from(load_json(model_dir / "ctramp.json"), model_dir / "ctramp.json", "ctramp", CTrAMPConfig)
    model = CTrAMP(cfg)
    load_weights_into(model, model_dir / "ctramp.safetensors")
    return model.eval()


def save_ensemble(model: MapCompletionEnsemble, model_dir: str | Path) -> Path:
    out = Path(model_dir) / model.cfg.method
    for stem, net in model.networks().items():
        save_weights(net, out / f"{stem}.safetensors")
    if model.trajectory_encoder is not None:
        save_weights(model.trajectory_encoder, out / "trajectory_encoder.safetensors")
    save_json({"kind": "ensemble", "format_version": FORMAT_VERSION, "config": model.cfg.to_dict()},
              out / "ensemble.json")
    return out


def load_ensemble(model_dir: str | Path, method: str) -> MapCompletionEnsemble:
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    d = Path(model_dir) / method
    cfg = _config_from(load_json(d / "ensemble.json"), d / "ensemble.json", "ensemble", EnsembleConfig)
    if cfg.method != method:
        raise ModelLoadError(f"{d / 'ensemble.json'}: holds method {cfg.method!r}, expected {method!r}")
    model = MapCompletionEnsemble(cfg)
    for stem, net in model.networks().items():
        load_weights_into(net, d / f"{stem}.safetensors")
    if model.trajectory_encoder is not None:
        load_weights_into(model.trajectory_encoder, d / "trajectory_encoder.safetensors")
    return model.eval()
