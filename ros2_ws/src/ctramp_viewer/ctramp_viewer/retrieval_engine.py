"""Draw-a-trajectory retrieval and what-if completion (thesis 4.3.3; no rclpy).

- ``retrieve(stroke)``: CTrAMP embeds the drawn trajectory and ranks every pool map by cosine
  similarity with its (precomputed) map embedding; top-k indices and scores.
- ``what_if(observer_index, stroke)``: the chosen pool map is the observer's partial map and
  the stroke the peer's trajectory; every shipped method completes it (MapPredictor), so the
  page shows them side by side.

Strokes arrive in map metres, checked by ctramp_viewer.stroke.validate_stroke.
"""
from __future__ import annotations

import hashlib
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ctramp_viewer import render
from ctramp_viewer.pool import MapPool
from ctramp_viewer.stroke import StrokeError, validate_stroke  # noqa: F401 (re-exported)

METHOD_LABELS = {"vae": "baseline VAE", "vae_cl": "VAE+CL (CTrAMP)", "vae_traj_raster": "VAE + rasterized trajectory",
                 "fill_residual": "residual over a nearest fill (default)"}
STROKE_RGB = (255, 90, 90)
POOL_TRAJ_RGB = (255, 255, 255)


@dataclass
class Retrieved:
    indices: np.ndarray  # (k,) pool indices, best first
    scores: np.ndarray   # (k,) cosine similarities
    elapsed_ms: float


class RetrievalEngine:
    def __init__(self, model_dir: str | Path, pool: MapPool, methods: tuple[str, ...] | None = None,
                 num_threads: int = 2, batch_size: int = 64, cache_dir: str | Path | None = None) -> None:
        """``cache_dir``: where the pool's map embeddings are kept between starts (keyed by the
        model's and the pool's bytes); None = computed at every start."""
        from ctramp_inference.models.bundle import load_ctramp
        from ctramp_inference.models.ensemble import METHODS
        from ctramp_inference.predictor import MapPredictor, required_model_files

        torch.set_num_threads(max(1, num_threads))
        self.lock = threading.Lock()  # torch modules are not re-entrant across threads
        self.pool = pool
        self.model = load_ctramp(model_dir)
        self.size_m = float(self.model.cfg.size_m)
        if abs(pool.size_m - self.size_m) > 1e-6:
            raise ValueError(f"pool maps span {pool.size_m} m but the model was trained on {self.size_m} m")
        wanted = methods or tuple(METHODS)
        self.predictors = {m: MapPredictor.load(model_dir, m) for m in wanted
                           if all((Path(model_dir) / f).is_file() for f in required_model_files(m))}
        t0 = time.monotonic()
        self.map_embeddings, self.embeddings_cached = self._cached_embeddings(Path(model_dir), cache_dir, batch_size)
        self.embed_seconds = time.monotonic() - t0

    def _cached_embeddings(self, model_dir: Path, cache_dir: str | Path | None,
                           batch_size: int) -> tuple[torch.Tensor, bool]:
        if cache_dir is None:
            return self._embed_maps(batch_size), False
        digest = hashlib.sha256((model_dir / "ctramp.safetensors").read_bytes())
        digest.update(np.ascontiguousarray(self.pool.heights).tobytes())
        path = Path(cache_dir) / f"ctramp_map_embeddings_{digest.hexdigest()[:16]}.npy"
        if path.is_file():
            try:
                cached = torch.from_numpy(np.load(path))
                if cached.shape[0] == len(self.pool):
                    return cached, True
            except (OSError, ValueError):
                pass  # unreadable: computed again below
        emb = self._embed_maps(batch_size)
        try:
            np.save(path, emb.numpy())
        except OSError:
            pass  # a read-only pool directory: no cache, same answers
        return emb, False

    @torch.no_grad()
    def _embed_maps(self, batch_size: int) -> torch.Tensor:
        from ctramp_inference.models.inputs import map_channels

        out = []
        for start in range(0, len(self.pool), batch_size):
            batch = torch.from_numpy(self.pool.heights[start:start + batch_size])
            out.append(self.model.encode_map(map_channels(batch)).float())
        return torch.cat(out) if out else torch.zeros(0, self.model.cfg.embed_dim)  # (N, E), unit rows

    @torch.no_grad()
    def retrieve(self, stroke_xy: np.ndarray, k: int = 10) -> Retrieved:
        from ctramp_inference.tokenizer import tokenize

        t0 = time.perf_counter()
        tokens, mask = tokenize(stroke_xy, self.size_m)
        with self.lock:
            emb = self.model.encode_trajectory(torch.from_numpy(tokens)[None], torch.from_numpy(mask)[None])
        sims = (self.map_embeddings @ emb[0].float()).numpy()  # (N,)
        k = max(1, min(int(k), len(sims)))
        top = np.argpartition(-sims, k - 1)[:k]
        top = top[np.argsort(-sims[top], kind="stable")]
        return Retrieved(top, sims[top], (time.perf_counter() - t0) * 1e3)

    @torch.no_grad()
    def what_if(self, observer_index: int, stroke_xy: np.ndarray) -> dict[str, render.WorkingMap]:
        """Each method's completion of pool map ``observer_index`` given the stroke as peer trajectory."""
        if not 0 <= observer_index < len(self.pool):
            raise IndexError(f"observer map {observer_index} is not in the pool (0..{len(self.pool) - 1})")
        observer = self.pool.heights[observer_index]
        out = {}
        with self.lock:
            for method, predictor in self.predictors.items():
                pred = predictor.predict(observer, stroke_xy)
                out[method] = render.working_map(observer, pred.height, pred.confidence)
        return out

    # ------------------------------------------------------------------ page answers
    def pool_map_png(self, index: int, size_px: int = 256, with_trajectory: bool = False) -> bytes:
        lines = ((self.pool.trajectories[index], POOL_TRAJ_RGB),) if with_trajectory else ()
        return render.thumbnail_png(self.pool.heights[index], self.size_m, size_px, lines)

    def retrieval_answer(self, stroke_xy: np.ndarray, k: int = 10) -> dict:
        r = self.retrieve(stroke_xy, k)
        results = []
        for rank, (idx, score) in enumerate(zip(r.indices.tolist(), r.scores.tolist()), start=1):
            png = render.thumbnail_png(self.pool.heights[idx], self.size_m, 160, ((stroke_xy, STROKE_RGB),))
            results.append({"rank": rank, "index": idx, "score": round(float(score), 4),
                            "env_seed": int(self.pool.env_seeds[idx]), "image": render.png_data_url(png)})
        return {"k": len(results), "results": results, "retrieval_ms": round(r.elapsed_ms, 2),
                "pool_size": len(self.pool)}

    def what_if_answer(self, observer_index: int, stroke_xy: np.ndarray) -> dict:
        t0 = time.perf_counter()
        maps = self.what_if(observer_index, stroke_xy)
        observer = self.pool.heights[observer_index]
        known = int(np.isfinite(observer).sum())
        panels = []
        for method, wm in maps.items():
            filled = int(np.count_nonzero(~wm.observed & np.isfinite(wm.height)))
            png = render.thumbnail_png(wm.height, self.size_m, 256, ((stroke_xy, STROKE_RGB),), wm.confidence)
            panels.append({"method": method, "label": METHOD_LABELS.get(method, method),
                           "image": render.png_data_url(png), "predicted_cells": filled,
                           "info_gain": round(filled / observer.size, 4)})
        return {"observer_index": observer_index, "observed_cells": known, "panels": panels,
                "elapsed_ms": round((time.perf_counter() - t0) * 1e3, 1)}
