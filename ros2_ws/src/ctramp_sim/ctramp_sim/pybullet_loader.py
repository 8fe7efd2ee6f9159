"""pybullet, loaded on first use, with its start-up banner sent to the log instead of stdout.

pybullet's C module prints "pybullet build time: <date>" when it is imported, straight to the
process's file descriptors (fd 2 in the PyPI wheel; some builds use printf on fd 1), past
sys.stdout/sys.stderr, so `ctramp-nav-eval --help` once started with it. Here the import runs
with fds 1 and 2 pointed at a temporary file (C's stdio buffers flushed before they are put back:
under a pipe printf buffers) and what was captured goes to the ``ctramp_sim.pybullet`` logger at
debug level; ``banner()`` returns it for a node's own logger.

``pb`` stands in for the module: ``from ctramp_sim.pybullet_loader import pb`` costs nothing, and
pybullet loads when code first reads an attribute (``pb.connect(...)``), so a tool that only
reads a config or prints its help never loads it. After that first read the module's attributes
are copied onto the stand-in, so ``pb.rayTestBatch`` costs what a module attribute costs.
"""
from __future__ import annotations

import ctypes
import logging
import os
import sys
import tempfile
import threading
from types import ModuleType

_log = logging.getLogger("ctramp_sim.pybullet")
_lock = threading.Lock()
_banner = ""


def _flush_c_stdout() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):   # no C library to ask (not Linux/macOS): nothing buffered we can reach
        pass


def import_pybullet() -> ModuleType:
    """The pybullet module; on the first call it is imported with its banner kept off stdout.

    While the import runs, anything else this process writes to fd 1 or 2 lands in the log too
    (the import takes a few milliseconds, once); an import error is raised after both are back."""
    global _banner
    with _lock:
        if "pybullet" in sys.modules:
            return sys.modules["pybullet"]
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        saved = {fd: os.dup(fd) for fd in (1, 2)}
        with tempfile.TemporaryFile(mode="w+b") as capture:
            for fd in saved:
                os.dup2(capture.fileno(), fd)
            try:
                import pybullet
            finally:
                _flush_c_stdout()
                for fd, copy in saved.items():
                    os.dup2(copy, fd)
                    os.close(copy)
            capture.seek(0)
            _banner = capture.read().decode(errors="replace").strip()
        if _banner:
            _log.debug("%s", _banner)
        return pybullet


def banner() -> str:
    """What pybullet printed when it was imported ("pybullet build time: ..."); "" before."""
    return _banner


class _LazyModule:
    """Attribute access imports pybullet (import_pybullet) and then reads from it directly."""

    def __getattr__(self, name: str):
        module = import_pybullet()
        self.__dict__.update(vars(module))
        return getattr(module, name)

    def __repr__(self) -> str:
        return "<pybullet, loaded on first use>" if "connect" not in self.__dict__ else repr(sys.modules["pybullet"])


pb = _LazyModule()
