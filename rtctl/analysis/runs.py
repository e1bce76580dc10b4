"""Running a law for analysis: the thesis move in the batch simulator, one BatchResult per
repetition, and the per-repetition tracking metrics (angles from the true plant angle).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rtctl.core.assembly import LawInstance, run_batch
from rtctl.core.batch import BatchResult
from rtctl.core.config import RunConfig, make_config
from rtctl.core.progress import ProgressBar
from rtctl.core.stats import finite_max_abs, finite_rms
from rtctl.recorder.record import TOPIC_CTRL, TOPIC_PLANT

TWO_PI = 2.0 * math.pi
DESIGN_BOUND_DEG = math.degrees(0.02 / 2.0)  # Gaussian Φ/λ = 0.01 rad = 0.573°
SHARE_WINDOW_S = 0.01  # s, trailing window of the network-share measure
LEARN_WINDOW_S = 1.0  # s, window of the moving RMS used for "time to learn"


# ------------------------------------------------------------------ progress


class Progress:
    """Stage progress of ``rtctl compare`` on stderr (:class:`rtctl.core.progress.ProgressBar`:
    a bar on a terminal, else one line per stage ``[3/9] compare: fel: repetition 4/10 ...``)."""

    def __init__(self, total: int, stream: Any = None, enabled: bool = True) -> None:
        self.total = total
        self.k = 0
        self.bar = ProgressBar(total, "compare", unit="stage", enabled=enabled, stream=stream)

    def stage(self, name: str) -> None:
        self.k += 1
        self.bar.set(self.k, name)

    def note(self, text: str) -> None:
        self.bar.note(text)

    def close(self) -> None:
        self.bar.close()


# ------------------------------------------------------------------ running a law


class _RepLaw(LawInstance):
    """A LawInstance whose ``first_repetition_params`` applies repetition ``rep``'s parameters,
    so :func:`run_batch` can be called once per repetition (for progress) with the same result
    as one multi-repetition call: before repetition k > 0 the caller runs
    ``start_repetition(k)`` (reset the non-persistent state, apply k's parameters)."""

    rep: int = 0

    def first_repetition_params(self) -> None:
        if self.spec.repetition_params is not None:
            self.lp[:] = self.spec.pack(self.spec.repetition_params(self.params, self.rep))


@dataclass
class LawRun:
    """One law's run on one rig: the config, the law instance and one BatchResult per rep."""

    law: str
    rig: str
    cfg: RunConfig
    instance: LawInstance
    results: list[BatchResult]
    overrides: dict[str, Any] = field(default_factory=dict)
    wall_s: float = 0.0

    @property
    def last(self) -> BatchResult:
        return self.results[-1]


def law_config(
    law: str,
    rig: str,
    *,
    duration_s: float | None = None,
    overrides: dict[str, Any] | None = None,
    rig_overrides: dict[str, Any] | None = None,
    period_s: float | None = None,
) -> RunConfig:
    """The thesis move for ``law`` on ``rig`` at the law's default step (one repetition);
    ``rig_overrides`` is merged into the ``[rig]`` table (it may name another preset). The thesis
    move starts at 0° (the simulated rig starts there too). ``period_s`` (s) replaces the law's
    default step."""
    d: dict[str, Any] = {
        "controller": law,
        "rig": {"preset": rig, **(rig_overrides or {})},
        "repetitions": 1,
        "trajectory": {"start": 0.0},
    }
    if duration_s:
        d["duration_s"] = float(duration_s)
    if period_s:
        d["period_s"] = float(period_s)
    if overrides:
        d["law"] = {law: dict(overrides)}
    return make_config(d)


def run_law(
    law: str,
    rig: str,
    repetitions: int,
    *,
    duration_s: float | None = None,
    overrides: dict[str, Any] | None = None,
    rig_overrides: dict[str, Any] | None = None,
    note: Callable[[str], None] | None = None,
    period_s: float | None = None,
) -> LawRun:
    """Run ``repetitions`` moves of ``law`` in the batch simulator, weights kept between them."""
    cfg = law_config(
        law,
        rig,
        duration_s=duration_s,
        overrides=overrides,
        rig_overrides=rig_overrides,
        period_s=period_s,
    )
    inst = _RepLaw.build(cfg)
    results: list[BatchResult] = []
    t0 = time.perf_counter()
    for rep in range(repetitions):
        if rep > 0:
            inst.start_repetition(rep)
        inst.rep = rep
        if note is not None and repetitions > 1:
            note(f"{law}: repetition {rep + 1}/{repetitions} ...")
        res = run_batch(cfg, inst)[0]
        results.append(res)
        if res.ticks < cfg.ticks_per_repetition:
            break  # non-finite law output: the run stopped with zero torque
    rig_name = str((rig_overrides or {}).get("preset", rig))
    return LawRun(
        law, rig_name, cfg, inst, results, dict(overrides or {}), time.perf_counter() - t0
    )


# ------------------------------------------------------------------ metrics


def signals(res: BatchResult) -> dict[str, np.ndarray]:
    """The per-tick arrays the metrics use (SI units)."""
    c = res.column
    return {
        "t": c(TOPIC_CTRL, "t"),
        "theta": c(TOPIC_PLANT, "theta"),
        "omega": c(TOPIC_PLANT, "omega"),
        "torque": c(TOPIC_PLANT, "torque"),
        "theta_d": c(TOPIC_CTRL, "theta_d"),
        "omega_d": c(TOPIC_CTRL, "omega_d"),
        "u": c(TOPIC_CTRL, "u"),
    }


def rep_metrics(res: BatchResult, expected_ticks: int) -> dict[str, Any]:
    """Tracking and effort metrics of one repetition (deg, deg/s, N·m, N·m/s)."""
    s = signals(res)
    e = np.degrees(s["theta_d"] - s["theta"])
    ev = np.degrees(s["omega_d"] - s["omega"])
    tq = s["torque"]
    dur = float(s["t"][-1] - s["t"][0]) if s["t"].size > 1 else 0.0
    tv = float(np.sum(np.abs(np.diff(tq)))) / dur if dur > 0 else float("nan")
    return {
        "max_abs_error_deg": finite_max_abs(e),
        "rms_error_deg": finite_rms(e),
        "max_abs_velocity_error_deg_s": finite_max_abs(ev),
        "rms_velocity_error_deg_s": finite_rms(ev),
        "max_abs_torque_Nm": finite_max_abs(tq),
        "rms_torque_Nm": finite_rms(tq),
        "torque_variation_Nm_s": tv,
        "ticks": int(res.ticks),
        "completed": bool(res.ticks >= expected_ticks),
    }


def window_metrics(res: BatchResult, t0: float, t1: float) -> dict[str, float]:
    """max / RMS position error (deg) over move time [t0, t1)."""
    s = signals(res)
    sel = (s["t"] >= t0) & (s["t"] < t1)
    e = np.degrees(s["theta_d"][sel] - s["theta"][sel])
    return {
        "t0_s": t0,
        "t1_s": t1,
        "max_abs_error_deg": finite_max_abs(e),
        "rms_error_deg": finite_rms(e),
    }
