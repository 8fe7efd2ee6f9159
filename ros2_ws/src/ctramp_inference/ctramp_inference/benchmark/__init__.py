"""Offline benchmark (``ctramp-benchmark``), markdown/PNG report and live-run metrics."""
