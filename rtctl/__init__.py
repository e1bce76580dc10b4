"""rtctl: a real-time motor-control stack reproducing Huang's five-controller comparison.

Units inside the package are SI: rad, rad/s, rad/s², N·m, s, and integer nanoseconds for
timestamps. Degrees appear only at the edges (CLI, reports, plots).
"""

import os as _os
import tempfile as _tempfile

__version__ = "0.1.0"

# numba's cache=True needs a writable cache folder; without one it fails at import with
# "no locator available". Use the package's folder when writable, else a per-user temp folder.
if "NUMBA_CACHE_DIR" not in _os.environ and not _os.access(_os.path.dirname(__file__), _os.W_OK):
    _os.environ["NUMBA_CACHE_DIR"] = _os.path.join(_tempfile.gettempdir(), "rtctl-numba-cache")
