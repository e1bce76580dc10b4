"""rtctl: a real-time motor-control stack reproducing Huang's five-controller comparison.

Units inside the package are SI: rad, rad/s, rad/s², N·m, s, and integer nanoseconds for
timestamps. Degrees appear only at the edges (CLI, reports, plots).
"""

import hashlib as _hashlib
import os as _os
import sys as _sys
import tempfile as _tempfile
from pathlib import Path as _Path

__version__ = "0.1.0"

_PACKAGES = ("rtctl", "hal", "firmware_sim")


def source_key(root: _Path | None = None) -> str:
    """A key that changes whenever any source file of rtctl, hal or firmware_sim changes.

    numba's on-disk cache invalidates a function only when *its own* file changes: a cached
    function that calls or inlines compiled code from another file (``rig_read`` inlines the
    plant, the sensors and the DAC) would keep running the old code after that file is edited or
    the package is upgraded in place. Keying the cache directory on every source file's path,
    size and modification time makes any change start from a fresh cache.
    """
    root = root or _Path(__file__).resolve().parent.parent
    h = _hashlib.sha1()
    for pkg in _PACKAGES:
        for p in sorted((root / pkg).rglob("*.py")):
            try:
                st = p.stat()
            except OSError:
                continue
            h.update(f"{p.relative_to(root)}:{st.st_size}:{st.st_mtime_ns}\n".encode())
    return h.hexdigest()[:16]


def _cache_dir() -> str:
    """NUMBA_CACHE_DIR (or a per-user default) / rtctl-<source key>.

    numba's cache=True also needs a writable folder; without one it fails at import with "no
    locator available".
    """
    base = _os.environ.get("RTCTL_NUMBA_CACHE_BASE") or _os.environ.get("NUMBA_CACHE_DIR")
    if not base:
        home = _Path.home() / ".cache" / "rtctl"
        base = str(home if _os.access(_Path.home(), _os.W_OK) else _tempfile.gettempdir())
    _os.environ["RTCTL_NUMBA_CACHE_BASE"] = base  # children (spawned writer, tests) agree
    return _os.path.join(base, f"rtctl-{source_key()}")


_os.environ["NUMBA_CACHE_DIR"] = _cache_dir()
if "numba" in _sys.modules:  # numba already read its config: point it at the keyed folder too
    _sys.modules["numba"].config.CACHE_DIR = _os.environ["NUMBA_CACHE_DIR"]
