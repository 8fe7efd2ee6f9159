"""Costmap from the robot's own obstacle map plus a predicted heightmap with per-cell confidence.

The rule (docs/interfaces.md, "Planning with predictions"):
1. Observed cells always win: a cell the robot's own map knows keeps its class (obstacle or
   free), whatever the prediction says there.
2. A cell the robot has not observed but the prediction fills with confidence c >= min_confidence
   takes the prediction's class (height > 0.6 m above its local ground = obstacle):
   - predicted obstacle: costed by its probability p = c. p >= lethal_probability makes it an
     obstacle like an observed one (lethal, inflated); below that it adds obstacle_cost * p to the
     cell's soft cost (a risky shortcut, not a wall).
   - predicted free (where the peer drove and saw): cheap, the unknown cost scaled by (1 - c),
     so never dearer than unknown; with unknown_is_obstacle these cells stay open when
     c >= lethal_probability (a pessimistic planner may cross where the peer was).
3. Every other cell is unknown and keeps today's optimistic rule (CostmapConfig.unknown_cost,
   0 = free; unknown_is_obstacle for pessimistic planning).

The confidence of ctramp_inference's predictions is region_prob * max(p_obs, 1 - p_obs): for a
predicted obstacle it is the probability that the cell is in the peer-seen region and an obstacle.
A peer's whole map (map sharing) enters the same way with confidence 1.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ctramp_navigation.costmap import Costmap, CostmapConfig, build_costmap, obstacle_layer_from_elevation


@dataclass(frozen=True)
class PredictionCostConfig:
    min_confidence: float = 0.05      # predicted cells below this confidence count as unknown
    lethal_probability: float = 0.5   # predicted obstacles this probable are walls (lethal, inflated)
    obstacle_cost: float = 4.0        # soft cost of a predicted obstacle cell per unit probability

    def validate(self) -> None:
        if not 0.0 <= self.min_confidence <= 1.0 or not 0.0 < self.lethal_probability <= 1.0:
            raise ValueError("min_confidence must be in [0, 1] and lethal_probability in (0, 1]")
        if self.obstacle_cost < 0.0:
            raise ValueError(f"obstacle_cost must be >= 0, got {self.obstacle_cost}")


@dataclass
class PlanningLayers:
    """Per-cell inputs of the planning rule, all [j, i] on the robot's map grid."""

    observed_obstacle: np.ndarray   # bool: obstacle in the robot's own map
    observed: np.ndarray            # bool: known in the robot's own map
    predicted_obstacle_p: np.ndarray  # float32: p of predicted obstacle cells, 0 elsewhere
    predicted_free_c: np.ndarray    # float32: confidence of predicted free cells, 0 elsewhere

    @property
    def unknown(self) -> np.ndarray:
        """Neither observed nor predicted."""
        return ~self.observed & (self.predicted_obstacle_p <= 0.0) & (self.predicted_free_c <= 0.0)


def planning_layers(observed_obstacle: np.ndarray, observed_unknown: np.ndarray,
                    predicted_height: np.ndarray | None, predicted_confidence: np.ndarray | None,
                    resolution_m: float, cfg: PredictionCostConfig = PredictionCostConfig()
                    ) -> PlanningLayers:
    """Combine the own map's classes with a prediction (None = no prediction) per the rule above."""
    obs = np.asarray(observed_obstacle, bool)
    observed = ~np.asarray(observed_unknown, bool)
    zeros = np.zeros(obs.shape, np.float32)
    if predicted_height is None or predicted_confidence is None:
        return PlanningLayers(obs, observed, zeros, zeros.copy())
    h = np.asarray(predicted_height, np.float32)
    c = np.nan_to_num(np.asarray(predicted_confidence, np.float32), nan=0.0)
    if h.shape != obs.shape or c.shape != obs.shape:
        raise ValueError(f"prediction shape {h.shape} / confidence {c.shape} != map shape {obs.shape}")
    # local ground over observed + predicted heights: a predicted block next to observed
    # ground reads as an obstacle
    pred_obs, pred_unknown = obstacle_layer_from_elevation(h, resolution_m)
    use = ~observed & ~pred_unknown & (c >= cfg.min_confidence)
    c = np.clip(c, 0.0, 1.0)
    p_obs = np.where(use & pred_obs, c, 0.0).astype(np.float32)
    c_free = np.where(use & ~pred_obs, c, 0.0).astype(np.float32)
    return PlanningLayers(obs & observed, observed, p_obs, c_free)


def costmap_with_prediction(layers: PlanningLayers, resolution_m: float,
                            cfg: CostmapConfig = CostmapConfig(),
                            pcfg: PredictionCostConfig = PredictionCostConfig(),
                            origin_xy: tuple[float, float] = (0.0, 0.0),
                            extra_obstacle: np.ndarray | None = None) -> Costmap:
    """The planning costmap of the rule; extra_obstacle (virtual marks) is OR-ed into the walls."""
    pcfg.validate()
    walls = layers.observed_obstacle | (layers.predicted_obstacle_p >= pcfg.lethal_probability)
    if extra_obstacle is not None:
        walls = walls | extra_obstacle
    unknown = layers.unknown
    if cfg.unknown_is_obstacle:
        # pessimistic: only confidently predicted free cells open up
        open_free = layers.predicted_free_c >= pcfg.lethal_probability
        unknown = ~layers.observed & ~open_free & ~walls
    cm = build_costmap(walls, resolution_m, cfg, unknown, origin_xy)
    soft = pcfg.obstacle_cost * np.where(layers.predicted_obstacle_p < pcfg.lethal_probability,
                                         layers.predicted_obstacle_p, 0.0)
    if cfg.unknown_cost > 0.0:
        soft = soft + cfg.unknown_cost * np.where(layers.predicted_free_c > 0.0,
                                                  1.0 - layers.predicted_free_c, 0.0)
    cm.cost = (cm.cost + soft).astype(np.float32)
    return cm
