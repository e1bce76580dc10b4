"""rtctl: a real-time motor-control stack reproducing Huang's five-controller comparison.

Units inside the package are SI: rad, rad/s, rad/s², N·m, s, and integer nanoseconds for
timestamps. Degrees appear only at the edges (CLI, reports, plots).
"""

__version__ = "0.1.0"
