"""The names and valid ranges of the world and sensor options, shared by every place that takes them.

The sim node's parameters (sim_config), ctramp-generate-dataset's randomisation spec (world_draw)
and the generators (terrain, terrain_families, obstacles) check against the same LIMITS, so a
value refused in one is refused in all, with the same message: the option, its range and what was
given. Plain Python, no numpy.
"""
from __future__ import annotations

# Ground generators (terrain_families): the thesis's fractal first; "dem" crops a real elevation model.
TERRAIN_FAMILIES = ("diamond_square", "hills", "ridged", "terraces", "dem")
# Obstacle shapes (obstacles): the thesis's thresholded blobs first.
OBSTACLE_KINDS = ("blobs", "walls", "crates", "rocks", "clusters")
# Ring counts of common spinning LiDARs (VLP-16, VLP-32C / OS-32, OS-64, OS-128); any count in
# LIMITS["lidar_rings"] works, these are what a randomised draw picks from by default.
LIDAR_RINGS = (16, 32, 64, 128)

# Today's sensor mount: the VLP-16's optical centre above level ground under a Jackal
# (chassis top 0.25 m + 0.04 m, ctramp_sim.jackal.JackalSpec).
DEFAULT_LIDAR_HEIGHT_M = 0.29

# option -> (low, high, unit), both ends included
LIMITS: dict[str, tuple[float, float, str]] = {
    "relief_m": (0.0, 3.0, "m"),                   # ground height range (TerrainConfig.terrain_max_m)
    "obstacle_density": (0.0, 0.6, ""),            # share of cells under an obstacle's footprint
    "obstacle_height_m": (0.0, 3.0, "m"),          # obstacle top above its ground
    "lidar_rings": (1, 128, ""),
    "lidar_vertical_fov_deg": (0.0, 179.0, "deg"),
    "lidar_mount_height_m": (0.25, 2.0, "m"),      # optical centre above level ground; >= chassis top
    "lidar_mount_pitch_deg": (-45.0, 45.0, "deg"),  # + = front down
    "lidar_range_m": (1.0, 200.0, "m"),
    "lidar_noise_sigma_m": (0.0, 0.5, "m"),
    "lidar_dropout": (0.0, 0.95, ""),              # probability that a return is lost
    "speed_mps": (0.1, 2.0, "m/s"),                # navigator cruise speed; the Jackal's top is 2.0
}


class OptionError(ValueError):
    """An option outside its range or set; ``name`` is the option as the caller spells it."""

    def __init__(self, name: str, message: str) -> None:
        super().__init__(f"{name}: {message}")
        self.name = name
        self.message = message


def range_text(option: str) -> str:
    lo, hi, unit = LIMITS[option]
    return f"[{lo:g}, {hi:g}]" + (f" {unit}" if unit else "")


def check_range(name: str, value: float, option: str | None = None) -> float:
    """value if it lies in LIMITS[option or name], else OptionError naming ``name`` and the range."""
    lo, hi, _ = LIMITS[option or name]
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise OptionError(name, f"must be a number in {range_text(option or name)}, got {value!r}") from None
    if not lo <= v <= hi:      # also refuses NaN
        raise OptionError(name, f"must be in {range_text(option or name)}, got {value!r}")
    return v


def check_names(name: str, values: tuple[str, ...] | list[str], allowed: tuple[str, ...],
                allow_empty: bool = False) -> tuple[str, ...]:
    """values as a tuple in the order of ``allowed`` (duplicates dropped); OptionError on an unknown name."""
    if isinstance(values, str):
        values = [values]
    unknown = [v for v in values if v not in allowed]
    if unknown:
        raise OptionError(name, f"unknown {', '.join(map(repr, unknown))}; choose from {', '.join(allowed)}")
    if not values and not allow_empty:
        raise OptionError(name, f"needs at least one of {', '.join(allowed)}")
    return tuple(a for a in allowed if a in values)
