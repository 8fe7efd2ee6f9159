"""What machine a number came from (the model card and the report quote it)."""
from __future__ import annotations

from ctramp_common.sysinfo import cpu_model

__all__ = ["cpu_model"]
