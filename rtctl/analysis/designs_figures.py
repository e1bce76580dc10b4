"""designs.png: thesis vs improved max and RMS tracking error per law and rig (log bars), drawn
from :func:`rtctl.analysis.designs.compare_designs`'s dict."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rtctl.analysis.plotting import plt, save

__all__ = ["designs_figure"]


def designs_figure(dd: dict[str, Any], out: Path, names: list[str]) -> None:
    """One panel per (rig, metric): thesis and improved bars side by side for every law."""
    laws = list(dd["laws"])
    rigs = dd["rigs"]
    metrics = (("max_abs_error_deg", "max |e| (°)"), ("rms_error_deg", "RMS e (°)"))
    fig, axes = plt.subplots(
        len(rigs), 2, figsize=(10, 3.2 * len(rigs)), squeeze=False, sharey="col"
    )
    x = np.arange(len(laws))
    for i, rig in enumerate(rigs):
        for j, (key, title) in enumerate(metrics):
            ax = axes[i][j]
            for k, (name, colour) in enumerate((("thesis", "0.6"), ("improved", "C0"))):
                v = [dd["laws"][law]["designs"][name][rig][key] for law in laws]
                ax.bar(x + (k - 0.5) * 0.38, v, 0.38, label=name, color=colour)
            ax.set_yscale("log")
            ax.set_xticks(x, laws, rotation=20, fontsize=8)
            ax.set_title(f"{title}, {rig} rig", fontsize=9)
            ax.grid(True, axis="y", which="both", alpha=0.3)
            if i == 0 and j == 0:
                ax.legend(fontsize=8)
    fig.suptitle("thesis vs improved design (final repetition)")
    save(fig, out, "designs.png", names)
