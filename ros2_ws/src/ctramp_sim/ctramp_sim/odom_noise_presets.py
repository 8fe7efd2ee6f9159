"""Named odometry noise presets: values of the sim's ``odom_*`` noise parameters.

Used by ``run_stack.py --odom-noise PRESET`` (passed to the sim node as parameters) and by
``ctramp-generate-dataset --odom-noise PRESET`` (the same model applied in-process), so live
runs and datasets drift alike. Standard library only: run_stack.py imports it without pybullet.

The figures are assumptions, not measurements on a Jackal:
- ``none``: the true pose (the default everywhere; every shipped model was trained on it).
- ``jackal-wheel``: wheel odometry fused with an IMU on rough ground: 1 cm / 0.3 deg white
  noise, x/y drift 2 cm per sqrt(m) travelled (about 14 cm after 50 m) and yaw drift
  0.005 rad per sqrt(m) (about 2 deg after 50 m).
- ``bad``: slipping wheels, no IMU: 5 cm / 1 deg white noise, 10 cm per sqrt(m) (70 cm after
  50 m) and 0.03 rad per sqrt(m) (12 deg after 50 m).
"""
from __future__ import annotations

ODOM_NOISE_PRESETS: dict[str, dict[str, float]] = {
    "none": {"odom_position_sigma_m": 0.0, "odom_yaw_sigma_rad": 0.0,
             "odom_drift_m_per_sqrt_m": 0.0, "odom_yaw_drift_rad_per_sqrt_m": 0.0},
    "jackal-wheel": {"odom_position_sigma_m": 0.01, "odom_yaw_sigma_rad": 0.005,
                     "odom_drift_m_per_sqrt_m": 0.02, "odom_yaw_drift_rad_per_sqrt_m": 0.005},
    "bad": {"odom_position_sigma_m": 0.05, "odom_yaw_sigma_rad": 0.017,
            "odom_drift_m_per_sqrt_m": 0.10, "odom_yaw_drift_rad_per_sqrt_m": 0.03},
}


def odom_noise_parameters(preset: str) -> dict[str, float]:
    """The sim parameters of a preset; ValueError naming the choices for an unknown one."""
    try:
        return dict(ODOM_NOISE_PRESETS[preset])
    except KeyError:
        raise ValueError(f"unknown odometry noise preset {preset!r}; choose one of "
                         f"{', '.join(ODOM_NOISE_PRESETS)}") from None
