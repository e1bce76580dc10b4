"""``rtctl compare``: the thesis's chapter-3 comparison of the five laws, measured.

All five laws run the thesis move (0 → 720° in 15 s) in the batch simulator
(:func:`rtctl.assembly.run_batch`, the same compiled law/rig/controller functions as the
fixed-period loop), each with its thesis preset and its default step. From the records this
module computes, per law (angles from the *true* plant angle ``/sim/plant theta``):

- max / RMS position error (deg), max velocity error (deg/s), max / RMS applied torque (N·m,
  ``/sim/plant torque``: after DAC, delay and amplifier limit) and its total variation (N·m/s);
- per-step compute time: a compiled harness replays the recorded ``/ctrl/state`` inputs through
  ``SPEC.step`` (µs per step, median of repeats), and the in-loop ``timing["compute"]`` median of
  a short lockstep :func:`rtctl.run.run` (decode + trajectory + law + DAC encode);
- memory of the law's state and parameter arrays (bytes);
- the learning story: per-repetition errors (FEL, Gaussian), first vs last second and the
  b̂⁻¹ trajectory (adaptive sliding), network share of |u| (FEL, Gaussian);
- the closed-loop bandwidth: a compiled sweep (law + plant, ideal sensors, learning frozen)
  injects a sinusoidal measurement perturbation during a cruise at the move's speed and reads
  the plant angle's response, i.e. the complementary sensitivity |T(j2πf)|; its −3 dB frequency
  is reported next to the design λ;
- the interpretation variants of each law (the thesis's printed values where the law's default
  departs from them), run and measured the same way.

Claims of chapter 3 and §5.1 are judged by :func:`claims` from these numbers only; the
rendering lives in :mod:`rtctl.report_md` and :mod:`rtctl.report_figures`.

``rtctl bench batch`` (:func:`register_bench`) times the batch simulator against python-control
and each law's per-step cost inside the loop and inside compiled code.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from rtctl.assembly import LawInstance, run_batch
from rtctl.batch import BatchResult
from rtctl.config import RIG_PRESETS, RunConfig, make_config
from rtctl.laws.base import INPUT_NAMES, LAW_NAMES, N_INPUTS, get_law
from rtctl.plant import PlantConfig, advance, gravity_torque, inertia
from rtctl.record import TOPIC_CTRL, TOPIC_PLANT
from rtctl.stats import finite_max_abs, finite_rms

TWO_PI = 2.0 * math.pi
DESIGN_BOUND_DEG = math.degrees(0.02 / 2.0)  # Gaussian Φ/λ = 0.01 rad = 0.573°
SHARE_WINDOW_S = 0.01  # s, trailing window of the network-share measure
LEARN_WINDOW_S = 1.0  # s, window of the moving RMS used for "time to learn"

# ------------------------------------------------------------------ progress


class Progress:
    """One line per stage on stderr: ``[3/9] fel: repetition 4/10 ...``."""

    def __init__(self, total: int, stream: Any = None, enabled: bool = True) -> None:
        self.total = total
        self.k = 0
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.t0 = time.perf_counter()

    def stage(self, name: str) -> None:
        self.k += 1
        self.note(name)

    def note(self, text: str) -> None:
        if self.enabled:
            dt = time.perf_counter() - self.t0
            print(f"[{self.k}/{self.total}] {text}  ({dt:.1f} s)", file=self.stream, flush=True)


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
) -> RunConfig:
    """The thesis move for ``law`` on ``rig`` at the law's default step (one repetition)."""
    d: dict[str, Any] = {"controller": law, "rig": {"preset": rig}, "repetitions": 1}
    if duration_s:
        d["duration_s"] = float(duration_s)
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
    note: Callable[[str], None] | None = None,
) -> LawRun:
    """Run ``repetitions`` moves of ``law`` in the batch simulator, weights kept between them."""
    cfg = law_config(law, rig, duration_s=duration_s, overrides=overrides)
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
    return LawRun(law, rig, cfg, inst, results, dict(overrides or {}), time.perf_counter() - t0)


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


def trailing_share(net: np.ndarray, other: np.ndarray, window: int) -> np.ndarray:
    """Share Σ|net| / (Σ|net| + Σ|other|) over a trailing window of ``window`` ticks (NaN for
    the first window - 1 ticks and where the total is zero)."""
    a = np.concatenate(([0.0], np.cumsum(np.abs(net))))
    b = np.concatenate(([0.0], np.cumsum(np.abs(other))))
    w = max(1, int(window))
    out = np.full(net.shape[0], np.nan)
    if net.shape[0] >= w:
        sn = a[w:] - a[:-w]
        so = b[w:] - b[:-w]
        tot = sn + so
        with np.errstate(invalid="ignore", divide="ignore"):
            out[w - 1 :] = np.where(tot > 0, sn / tot, np.nan)
    return out


def first_time_at_least(t: np.ndarray, x: np.ndarray, level: float) -> float | None:
    """The first t where x ≥ level (None if never)."""
    idx = np.nonzero(x >= level)[0]
    return float(t[idx[0]]) if idx.size else None


def time_to_learn(runs: list[BatchResult], factor: float = 1.5) -> float | None:
    """Seconds of movement (repetitions concatenated) until the 1-s moving RMS error first
    falls to within ``factor`` × the last repetition's RMS error."""
    errs = []
    dt = None
    for r in runs:
        s = signals(r)
        errs.append(np.degrees(s["theta_d"] - s["theta"]))
        if dt is None and s["t"].size > 1:
            dt = float(s["t"][1] - s["t"][0])
    if not errs or dt is None:
        return None
    target = factor * finite_rms(errs[-1])
    e2 = np.concatenate(errs) ** 2
    w = max(1, int(round(LEARN_WINDOW_S / dt)))
    if e2.size < w:
        return None
    c = np.concatenate(([0.0], np.cumsum(e2)))
    mrms = np.sqrt((c[w:] - c[:-w]) / w)
    idx = np.nonzero(mrms <= target)[0]
    return float((idx[0] + w - 1) * dt) if idx.size else None


def learning_story(run: LawRun) -> dict[str, Any]:
    """Per-law adaptation/learning measures (see the module docstring)."""
    law = run.law
    dur = run.cfg.move_duration
    out: dict[str, Any] = {}
    first = run.results[0]
    out["first_1s"] = window_metrics(first, 0.0, min(1.0, dur))
    out["last_1s"] = window_metrics(run.last, max(0.0, dur - 1.0), dur + 1e-9)
    if law == "adaptive-sliding":
        c = first.column
        binv = c(TOPIC_CTRL, "b_inv_hat")
        th = c(TOPIC_PLANT, "theta")
        pp = run.cfg.rig.plant.to_array()
        true_i = np.array([inertia(pp, x) for x in th])
        t = c(TOPIC_CTRL, "t")
        rel = np.abs(binv - true_i) / true_i
        out["binv_hat_start"] = float(binv[0])
        out["binv_hat_end"] = float(binv[-1])
        out["binv_hat_min"] = float(np.min(binv))
        out["binv_hat_max"] = float(np.max(binv))
        out["inertia_true_range"] = [float(true_i.min()), float(true_i.max())]
        for name, sel in (("first_1s", t < 1.0), ("last_1s", t >= dur - 1.0)):
            out[f"binv_rel_error_{name}"] = float(np.mean(rel[sel])) if np.any(sel) else None
        out["adapting_fraction"] = float(np.mean(c(TOPIC_CTRL, "adapting")))
    if law in ("fel", "gaussian"):
        shares = []
        for r in run.results:
            net, other = network_torques(law, r)
            tot = float(np.sum(np.abs(net)) + np.sum(np.abs(other)))
            shares.append(float(np.sum(np.abs(net))) / tot if tot > 0 else float("nan"))
        out["network_share_per_repetition"] = shares
        out["time_to_learn_s"] = time_to_learn(run.results)
    if law == "gaussian":
        net, other = network_torques(law, first)
        t = first.column(TOPIC_CTRL, "t")
        w = int(round(SHARE_WINDOW_S / run.cfg.period))
        sh = trailing_share(net, other, w)
        for lvl in (0.5, 0.9):
            out[f"t_share_{int(lvl * 100)}_s"] = first_time_at_least(t, sh, lvl)
        t50 = out["t_share_50_s"]
        if t50 is not None:
            after = sh[t >= t50]
            after = after[np.isfinite(after)]
            out["share_after_t50_above_50_fraction"] = float(np.mean(after >= 0.5))
        m = first.column(TOPIC_CTRL, "m")
        out["m_max_first_rep"] = float(np.max(m))
        out["m_positive_fraction_first_rep"] = float(np.mean(m > 0))
        out["m_positive_fraction_last_rep"] = float(np.mean(run.last.column(TOPIC_CTRL, "m") > 0))
    return out


def network_torques(law: str, res: BatchResult) -> tuple[np.ndarray, np.ndarray]:
    """(network torque, all other torque) per tick, N·m, from the law's logged signals.

    FEL: ``u_ff`` vs ``u_fb``. Gaussian: ``(1 - m) u_ad`` vs ``u_pd + u_m2`` and ``m u_sl``
    (|other| = |u_pd + u_m2| + |m u_sl|).
    """
    c = res.column
    if law == "fel":
        return c(TOPIC_CTRL, "u_ff"), c(TOPIC_CTRL, "u_fb")
    m = c(TOPIC_CTRL, "m")
    net = (1.0 - m) * c(TOPIC_CTRL, "u_ad")
    pd = c(TOPIC_CTRL, "u_pd") + c(TOPIC_CTRL, "u_m2")
    other = np.abs(pd) + np.abs(m * c(TOPIC_CTRL, "u_sl"))
    return net, other


def pid_nonlinearity_correlation(
    res: BatchResult, pp: np.ndarray, t0: float, t1: float, rate: bool = False
) -> float:
    """Pearson correlation of |e| with |G(θ)| (gravity torque) over move time [t0, t1).

    With ``rate``, with |dG/dt| = |G'(θ) ω| instead: a PID's integrator follows a changing load
    torque with a lag, so its error tracks how fast the nonlinear term changes.
    """
    s = signals(res)
    sel = (s["t"] >= t0) & (s["t"] < t1)
    if np.count_nonzero(sel) < 3:
        return float("nan")
    e = np.abs(s["theta_d"][sel] - s["theta"][sel])
    th = s["theta"][sel]
    g = np.array([gravity_torque(pp, x) for x in th])
    if rate:
        h = 1e-6
        dg = np.array(
            [(gravity_torque(pp, x + h) - gravity_torque(pp, x - h)) / (2 * h) for x in th]
        )
        g = dg * s["omega"][sel]
    g = np.abs(g)
    if np.std(e) == 0 or np.std(g) == 0:
        return float("nan")
    return float(np.corrcoef(e, g)[0, 1])


# ------------------------------------------------------------------ compute cost


@njit
def _replay(step, lp, ls0, inputs, out, n_rep):  # pragma: no cover - compiled
    """Run the recorded inputs through ``step`` n_rep times from a copy of ls0; returns a
    checksum so the work cannot be optimised away."""
    ls = ls0.copy()
    acc = 0.0
    for _ in range(n_rep):
        ls[:] = ls0
        for k in range(inputs.shape[0]):
            step(lp, ls, inputs[k], out)
            acc += out[0]
    return acc


@njit
def _replay_chunk(step, lp, ls, inputs, k0, k1, out):  # pragma: no cover - compiled
    acc = 0.0
    for k in range(k0, k1):
        step(lp, ls, inputs[k], out)
        acc += out[0]
    return acc


def recorded_inputs(res: BatchResult) -> np.ndarray:
    """The law inputs of every tick, (ticks, N_INPUTS), as logged on /ctrl/state."""
    return np.ascontiguousarray(np.stack([res.column(TOPIC_CTRL, n) for n in INPUT_NAMES], axis=1))


def _fresh(run: LawRun) -> tuple[np.ndarray, np.ndarray]:
    spec = run.instance.spec
    p = run.instance.params
    lp = spec.pack(spec.repetition_params(p, 0) if spec.repetition_params else p)
    return lp, spec.init_state(p)


def compiled_step_time(run: LawRun, repeats: int = 5, min_steps: int = 20000) -> dict[str, Any]:
    """µs per ``SPEC.step`` call replaying repetition 0's recorded inputs in compiled code.

    Each repeat runs the recording ``n_rep`` times (≥ ``min_steps`` calls) from a copy of the
    initial state; reports the median and spread of the repeats' per-step means.
    """
    spec = run.instance.spec
    lp, ls0 = _fresh(run)
    inputs = recorded_inputs(run.results[0])
    out = np.zeros(spec.n_out)
    n_rep = max(1, int(math.ceil(min_steps / inputs.shape[0])))
    _replay(spec.step, lp, ls0, inputs[:2], out, 1)  # compile
    per = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        _replay(spec.step, lp, ls0, inputs, out, n_rep)
        per.append((time.perf_counter() - t0) / (n_rep * inputs.shape[0]) * 1e6)
    per.sort()
    return {
        "median_us": per[len(per) // 2],
        "min_us": per[0],
        "max_us": per[-1],
        "repeats": repeats,
        "steps_per_repeat": n_rep * inputs.shape[0],
    }


def compiled_step_distribution(run: LawRun, chunk: int = 256) -> dict[str, float]:
    """Median / p99 of per-step means over ``chunk``-step blocks of one replay (each block
    timed from Python around a compiled call; the ~1 µs call overhead is divided by chunk)."""
    spec = run.instance.spec
    lp, ls = _fresh(run)
    inputs = recorded_inputs(run.results[0])
    out = np.zeros(spec.n_out)
    _replay_chunk(spec.step, lp, ls.copy(), inputs, 0, 1, out)
    vals = []
    for k0 in range(0, inputs.shape[0] - chunk + 1, chunk):
        t0 = time.perf_counter_ns()
        _replay_chunk(spec.step, lp, ls, inputs, k0, k0 + chunk, out)
        vals.append((time.perf_counter_ns() - t0) / chunk / 1e3)
    v = np.array(vals)
    return {
        "median_us": float(np.median(v)),
        "p99_us": float(np.percentile(v, 99)),
        "chunk": chunk,
        "chunks": int(v.size),
    }


def in_loop_compute(law: str, rig: str, duration_s: float = 1.0) -> dict[str, Any]:
    """``timing["compute"]`` of a short lockstep :func:`rtctl.run.run` (no log)."""
    from rtctl.loop import NullSink
    from rtctl.run import run

    cfg = make_config(
        {
            "controller": law,
            "rig": {"preset": rig},
            "duration_s": duration_s,
            "log": {"enabled": False},
        }
    )
    s = run(cfg, sink=NullSink()).summary
    return dict(s["timing"]["compute"])


def memory(run: LawRun) -> dict[str, int]:
    """Bytes of the law's state and parameter arrays (and of the persistent part)."""
    inst = run.instance
    spec = inst.spec
    pers = 0
    if spec.persistent is not None:
        pers = int(inst.ls[spec.persistent(inst.params)].nbytes)
    return {
        "state_bytes": int(inst.ls.nbytes),
        "params_bytes": int(inst.lp.nbytes),
        "persistent_bytes": pers,
    }


# ------------------------------------------------------------------ bandwidth sweep


@njit
def _sweep_point(
    step, lp, ls, pp, dt, n_settle, n_meas, freq, amp, theta0, v, n_out, res
):  # pragma: no cover - compiled
    """Differential frequency response at ``freq`` Hz during a cruise at speed v (rad/s).

    Two copies of the loop run side by side from the same state: one with a sinusoidal
    perturbation ``amp`` (rad) added to the measured angle (and its derivative to the measured
    rate), one without. The difference of their true plant angles, Δθ, removes the
    tracking error of the move; its lock-in amplitude over n_meas ticks gives
    res[0] = |T| = |Δθ|/amp and res[1] = |S| = |Δθ + n|/amp (the measured error's response).
    """
    xa = np.zeros(2)
    xb = np.zeros(2)
    xa[0] = theta0
    xa[1] = v
    xb[0] = theta0
    xb[1] = v
    lsa = ls.copy()
    lsb = ls.copy()
    inp = np.zeros(8)
    out = np.zeros(n_out)
    w = 2.0 * math.pi * freq
    ts = 0.0
    tc = 0.0
    ss = 0.0
    sc = 0.0
    res[0] = math.nan
    res[1] = math.nan
    for k in range(n_settle + n_meas):
        t = k * dt
        th_d = theta0 + v * t
        sn = math.sin(w * t)
        cs = math.cos(w * t)
        inp[0] = t
        inp[1] = dt
        inp[4] = th_d
        inp[5] = v
        inp[6] = 0.0
        inp[7] = 0.0
        inp[2] = xa[0] + amp * sn
        inp[3] = xa[1] + amp * w * cs
        step(lp, lsa, inp, out)
        ua = out[0]
        inp[2] = xb[0]
        inp[3] = xb[1]
        step(lp, lsb, inp, out)
        ub = out[0]
        if not (math.isfinite(ua) and math.isfinite(ub)):
            return
        if k >= n_settle:
            d = xa[0] - xb[0]
            ts += d * sn
            tc += d * cs
            ss += (d + amp * sn) * sn
            sc += (d + amp * sn) * cs
        advance(pp, xa, ua, dt)
        advance(pp, xb, ub, dt)
    res[0] = 2.0 * math.sqrt(ts * ts + tc * tc) / n_meas / amp
    res[1] = 2.0 * math.sqrt(ss * ss + sc * sc) / n_meas / amp


def bandwidth_sweep(run: LawRun, freqs: np.ndarray | None = None) -> dict[str, Any]:
    """|T(j2πf)| of the law's loop (plant of the run's rig without friction, ideal sensors,
    learning frozen, the run's final law state) and its −3 dB frequency (Hz)."""
    spec = run.instance.spec
    dt = run.cfg.period
    p = run.instance.params
    lp = spec.pack(spec.repetition_params(p, 0) if spec.repetition_params else p)
    if freqs is None:
        freqs = np.geomspace(0.3, 120.0, 16)
    freqs = np.asarray([f for f in freqs if f < 0.4 / dt])
    pp = PlantConfig().to_array()
    v = float(run.cfg.trajectory.to_array()[3])  # cruise speed, rad/s
    mags = []
    smags = []
    res = np.zeros(2)
    for f in freqs:
        ls = run.instance.ls.copy()
        if spec.name == "sliding":
            ls[:] = spec.init_state(p)  # Φ re-initialised from (2.34)
        if spec.name == "pid":
            ls[:] = 0.0
        per = 1.0 / f
        n_settle = int(round(max(0.6, 3 * per) / dt))
        n_per = max(1, int(round(per / dt)))
        n_meas = n_per * max(5, int(math.ceil(0.5 / (n_per * dt))))
        amp = min(0.002, 0.02 / (TWO_PI * f))  # rad; rate ≤ 0.02 rad/s = 0.2 mesh
        _sweep_point(
            spec.step, lp, ls, pp, dt, n_settle, n_meas, float(f), amp, 3.0, v, spec.n_out, res
        )
        mags.append(float(res[0]))
        smags.append(float(res[1]))
    mags_a = np.array(mags)
    return {
        "freq_hz": [float(f) for f in freqs],
        "mag": [float(m) for m in mags_a],
        "sensitivity_mag": smags,
        "f_3db_hz": minus3db(freqs, mags_a),
        "f_sensitivity_hz": sensitivity_bandwidth(freqs, np.array(smags)),
        "peak_mag": float(np.nanmax(mags_a)) if mags_a.size else float("nan"),
        "method": "sinusoidal measurement perturbation during a cruise at the move's speed, "
        "ideal sensors, learning frozen, final law state; |T| from the difference of the true "
        "plant angle with and without the perturbation, |S| from the measured error",
    }


def minus3db(freqs: np.ndarray, mags: np.ndarray) -> dict[str, Any]:
    """First frequency where |T| falls below 1/√2 (log-interpolated); bounds when outside."""
    lvl = 1.0 / math.sqrt(2.0)
    f = np.asarray(freqs, dtype=float)
    m = np.asarray(mags, dtype=float)
    if f.size == 0:
        return {"hz": None, "bound": "none"}
    if not np.isfinite(m[0]) or m[0] < lvl:
        return {"hz": float(f[0]), "bound": "below"}
    for i in range(1, f.size):
        if not np.isfinite(m[i]):
            return {"hz": float(f[i - 1]), "bound": "unstable_above"}
        if m[i] < lvl:
            a, b = math.log(m[i - 1]), math.log(m[i])
            x = (math.log(lvl) - a) / (b - a) if b != a else 0.0
            hz = math.exp(math.log(f[i - 1]) + x * (math.log(f[i]) - math.log(f[i - 1])))
            return {"hz": float(hz), "bound": "exact"}
    return {"hz": float(f[-1]), "bound": "above"}


def sensitivity_bandwidth(freqs: np.ndarray, smags: np.ndarray) -> dict[str, Any]:
    """ω_B: first frequency where |S| rises to 1/√2 (log-interpolated); bounds when outside."""
    lvl = 1.0 / math.sqrt(2.0)
    f = np.asarray(freqs, dtype=float)
    m = np.asarray(smags, dtype=float)
    if f.size == 0:
        return {"hz": None, "bound": "none"}
    if not np.isfinite(m[0]) or m[0] >= lvl:
        return {"hz": float(f[0]), "bound": "below"}
    for i in range(1, f.size):
        if not np.isfinite(m[i]):
            return {"hz": float(f[i - 1]), "bound": "unstable_above"}
        if m[i] >= lvl:
            a, b = math.log(max(m[i - 1], 1e-12)), math.log(m[i])
            x = (math.log(lvl) - a) / (b - a) if b != a else 0.0
            hz = math.exp(math.log(f[i - 1]) + x * (math.log(f[i]) - math.log(f[i - 1])))
            return {"hz": float(hz), "bound": "exact"}
    return {"hz": float(f[-1]), "bound": "above"}


def design_bandwidth(law: str, params: Any) -> dict[str, Any]:
    """The law's design λ (rad/s) and what it means, from its parameters."""
    lam = float(params.lam)
    notes = {
        "pid": "closed-loop bandwidth λ of (3.8)–(3.11)",
        "sliding": "sliding-surface bandwidth λ of s = θ̃' + λθ̃",
        "adaptive-sliding": "sliding-surface bandwidth λ",
        "fel": "feedback bandwidth λ (PID of (3.8)–(3.11) at λ; PD option K_p = Jλ², K_d = 2ζJλ)",
        "gaussian": "λ of s = θ̃' + λθ̃ (k_D = λ = 2 in the thesis)",
    }
    return {"lam_rad_s": lam, "lam_hz": lam / TWO_PI, "meaning": notes[law]}


# ------------------------------------------------------------------ interpretations


def docstring_interpretations(law: str) -> list[str]:
    """The bullets under 'Interpretations' in the law module's docstring."""
    import importlib

    mod = importlib.import_module(get_law(law).step.__module__)
    doc = mod.__doc__ or ""
    i = doc.find("Interpretations")
    if i < 0:
        return []
    body = doc[i:].split("\n", 1)[1] if "\n" in doc[i:] else ""
    bullets: list[str] = []
    for line in body.splitlines():
        if line.startswith("- "):
            bullets.append(line[2:].strip())
        elif line.startswith("  ") and bullets:
            bullets[-1] += " " + line.strip()
        elif line.strip() == "":
            continue
        else:
            break
    return [re.sub(r"\s+", " ", b) for b in bullets]


@dataclass(frozen=True)
class Variant:
    """An alternative reading of the thesis, run next to the law's default."""

    id: str
    law: str
    overrides: dict[str, Any]
    topic: str  # what is being interpreted
    default_reading: str  # what the law's default does
    alternative: str  # what this variant does
    repetitions_from: str = "law"  # "law" (same as the default run) or "one"


VARIANTS: tuple[Variant, ...] = (
    Variant(
        "pid-lam20rad",
        "pid",
        {"lam": 20.0},
        "bandwidth unit of 'λ = 20 hz'",
        "λ = 2π·20 = 125.7 rad/s (20 Hz)",
        "λ = 20 rad/s (3.2 Hz)",
    ),
    Variant(
        "sliding-lam2pi20",
        "sliding",
        {"lam": TWO_PI * 20.0},
        "sliding λ: printed 120 vs '20 hz'",
        "λ = 120 rad/s as printed in §3.2.2",
        "λ = 2π·20 = 125.7 rad/s",
    ),
    Variant(
        "sliding-euler",
        "sliding",
        {"phi_method": "euler"},
        "integration of the balance condition (2.32)/(2.33)",
        "exact exponential update of Φ",
        "explicit Euler update of Φ",
    ),
    Variant(
        "adaptive-ustar-printed",
        "adaptive-sliding",
        {"ustar": "printed"},
        "u* of (3.24)",
        "corrected u* = -θ̈_d + λθ̃'",
        "printed u* = -θ̈ + λθ̇ (θ̈ by differencing)",
    ),
    Variant(
        "adaptive-poor-start",
        "adaptive-sliding",
        {"b_hat0": 250.0},
        "initial estimate b̂(0)",
        "b̂(0) = 400 (the sliding design's b̂)",
        "b̂(0) = 250 (a deliberately poor start, outside [325, 500])",
    ),
    Variant(
        "adaptive-thin-layer",
        "adaptive-sliding",
        {"phi": 0.1},
        "constant boundary layer Φ of adaptive sliding",
        "Φ = 0.98 rad/s (the sliding design's Φ(0))",
        "Φ = 0.1 rad/s (thin enough that s leaves the layer and b̂⁻¹ adapts)",
    ),
    Variant(
        "adaptive-thin-layer-adapt-h",
        "adaptive-sliding",
        {"phi": 0.1, "adapt_h": True},
        "which parameters adapt",
        "only b̂⁻¹ (3.23), Φ = 0.98",
        "b̂⁻¹ and ĥ (2.43) with Φ = 0.1 rad/s",
    ),
    Variant(
        "fel-lam2pi20",
        "fel",
        {"lam": TWO_PI * 20.0},
        "FEL feedback bandwidth at the 6 ms step",
        "λ = 2π·8 rad/s (stable discrete design at 6 ms)",
        "λ = 2π·20 rad/s (the thesis's common 20 Hz)",
    ),
    Variant(
        "fel-lam2pi4",
        "fel",
        {"lam": TWO_PI * 4.0},
        "FEL feedback bandwidth at the 6 ms step",
        "λ = 2π·8 rad/s",
        "λ = 2π·4 rad/s (the 4 Hz the thesis's experiment reached)",
    ),
    Variant(
        "fel-linear-output",
        "fel",
        {"output": "linear"},
        "FEL output scaling to torque",
        "sigmoid output, U_i = 0.5 N·m·(2y − 1)",
        "linear output unit, U_i = 0.5 N·m·x^O",
    ),
    Variant(
        "fel-init-centered",
        "fel",
        {"init_low": -0.5, "init_high": 0.5},
        "FEL initial weights",
        "uniform [0, 1] (thesis)",
        "uniform [-0.5, 0.5] (unsaturated output at the start)",
    ),
    Variant(
        "fel-pd-feedback",
        "fel",
        {"feedback": "pd"},
        "FEL feedback controller",
        "PID feedback (the thesis's Figs. 3-17/3-19; pid.py's gains at the same λ)",
        "PD feedback (2.48)",
    ),
    Variant(
        "gaussian-thesis-gains",
        "gaussian",
        {"k_D": 2.0, "k_a1": 200.0, "k_a2": 200.0},
        "Gaussian gains k_D, k_a1, k_a2",
        "k_D = 0.2, k_a = 2 (ω_a = 50 rad/s, ζ = 1; scaled down by the law author)",
        "thesis k_D = 2, k_a1 = k_a2 = 200",
    ),
    Variant(
        "gaussian-full",
        "gaussian",
        {"evaluation": "full"},
        "Gaussian network evaluation",
        "local 9×9 patch of nodes",
        "all 3973 nodes (the thesis's literal evaluation), first repetition only",
        repetitions_from="one",
    ),
)


# ------------------------------------------------------------------ verdicts


REPRODUCED = "reproduced"
PARTLY = "partly"
NOT_REPRODUCED = "not reproduced"
NOT_EVALUATED = "not evaluated"


def verdict(value: float | None, reproduced: Callable[[float], bool], partly: Callable) -> str:
    """The verdict of a claim from one measured number: reproduced / partly / not reproduced
    (not evaluated when the number is missing or not finite)."""
    if value is None or not math.isfinite(value):
        return NOT_EVALUATED
    if reproduced(value):
        return REPRODUCED
    if partly(value):
        return PARTLY
    return NOT_REPRODUCED


def ordering_agreement(values: dict[str, float], order: list[str]) -> float:
    """Fraction of pairs (a before b in ``order``) with values[a] < values[b]."""
    pairs = [(a, b) for i, a in enumerate(order) for b in order[i + 1 :]]
    pairs = [(a, b) for a, b in pairs if a in values and b in values]
    if not pairs:
        return float("nan")
    return sum(values[a] < values[b] for a, b in pairs) / len(pairs)


def claims(
    laws: dict[str, dict[str, Any]], experimental: dict[str, dict[str, Any]] | None
) -> list[dict[str, Any]]:
    """Every checked claim of chapter 3 / §5.1 with its evidence and a verdict from numbers.

    ``laws`` are the per-law result dicts of the simulation rig (nominal or ideal);
    ``experimental`` those of the experimental rig, or None when it was not run.
    """
    out: list[dict[str, Any]] = []

    def add(
        cid: str, source: str, claim: str, value: float | None, v: str, evidence: str, rule: str
    ) -> None:
        out.append(
            {
                "id": cid,
                "source": source,
                "claim": claim,
                "value": value,
                "verdict": v,
                "evidence": evidence,
                "rule": rule,
            }
        )

    def rms(law: str) -> float:
        return float(laws[law]["rms_error_deg"])

    have = set(laws)
    if {"pid", "sliding"} <= have:
        r = rms("sliding") / rms("pid")
        add(
            "sliding-slightly-worse-than-pid",
            "§3.3",
            "sliding tracking error is slightly larger than PID's",
            r,
            verdict(r, lambda x: 1.0 < x <= 2.0, lambda x: x > 2.0),
            f"RMS error sliding {rms('sliding'):.4f}° vs PID {rms('pid'):.4f}° (ratio {r:.2f}); "
            f"max {laws['sliding']['max_abs_error_deg']:.4f}° vs "
            f"{laws['pid']['max_abs_error_deg']:.4f}°",
            "ratio in (1, 2] reproduced; > 2 partly (worse, but not slightly); ≤ 1 not",
        )
    if "pid" in have and "pid_nonlinearity_correlation" in laws["pid"]:
        c = laws["pid"]["pid_nonlinearity_correlation"]
        c2 = laws["pid"].get("pid_nonlinearity_rate_correlation", float("nan"))
        v = verdict(c, lambda x: x >= 0.5, lambda x: x >= 0.2)
        if v == NOT_REPRODUCED and math.isfinite(c2) and c2 >= 0.5:
            v = PARTLY
        add(
            "pid-error-grows-with-nonlinearity",
            "§5.1 (Fig. 4-1)",
            "PID tracking error gets bigger where the nonlinearity is large",
            c,
            v,
            f"Pearson correlation of |e| with |G(θ)| during the cruise: {c:.2f}; with the "
            f"rate of the nonlinear term |dG/dt|: {c2:.2f} (the integrator lags a changing load)",
            "|G| correlation ≥ 0.5 reproduced; ≥ 0.2, or |dG/dt| correlation ≥ 0.5, partly",
        )
    if {"adaptive-sliding", "sliding"} <= have and "learning" in laws["sliding"]:
        a = laws["adaptive-sliding"]["learning"]
        s = laws["sliding"]["learning"]
        ra = a["first_1s"]["rms_error_deg"] / a["last_1s"]["rms_error_deg"]
        rs = s["first_1s"]["rms_error_deg"] / s["last_1s"]["rms_error_deg"]
        imp = ra / rs
        vs = laws["adaptive-sliding"].get("variants", {})
        extra = f"; adapting on {a.get('adapting_fraction', 0):.0%} of ticks"
        for vid, lab in (
            ("adaptive-poor-start", "poor start b̂(0)=250"),
            ("adaptive-thin-layer", "thin layer Φ=0.1"),
        ):
            if vid in vs:
                pl = vs[vid]["learning"]
                extra += (
                    f"; {lab}: first 1 s {pl['first_1s']['rms_error_deg']:.4f}°, last 1 s "
                    f"{pl['last_1s']['rms_error_deg']:.4f}°, b̂⁻¹ {pl['binv_hat_start']:.4f} → "
                    f"{pl['binv_hat_end']:.4f} kg·m², adapting {pl['adapting_fraction']:.0%}"
                )
        add(
            "adaptive-improves-after-adaptation",
            "§3.3, §5.1",
            "adaptive sliding's tracking improves a lot after the parameters adapt",
            imp,
            verdict(imp, lambda x: x >= 2.0, lambda x: x >= 1.2),
            f"RMS error first 1 s / last 1 s: adaptive {ra:.2f}, sliding (no adaptation, same "
            f"move) {rs:.2f}; improvement attributable to adaptation {imp:.2f}×; adaptive overall "
            f"RMS {rms('adaptive-sliding'):.4f}° vs sliding {rms('sliding'):.4f}°{extra}",
            "(adaptive first/last) / (sliding first/last) ≥ 2 reproduced; ≥ 1.2 partly",
        )
    if {"fel", "pid", "sliding", "adaptive-sliding"} <= have:
        best = min(rms("pid"), rms("sliding"), rms("adaptive-sliding"))
        r = rms("fel") / best
        add(
            "fel-much-better-after-learning",
            "§3.3",
            "FEL is much better than PID, sliding and adaptive sliding after learning",
            r,
            verdict(r, lambda x: x <= 0.5, lambda x: x < 1.0),
            f"FEL RMS error after {laws['fel']['repetitions']} repetitions {rms('fel'):.4f}° vs "
            f"best of the other three {best:.4f}° (ratio {r:.1f}); FEL runs its "
            f"{laws['fel']['params']['feedback'].upper()} feedback at "
            f"λ = {laws['fel']['params']['lam']:.1f} rad/s and a 6 ms step",
            "ratio ≤ 0.5 reproduced; < 1 partly; ≥ 1 not",
        )
    if "fel" in have and "learning" in laws["fel"]:
        sh = laws["fel"]["learning"]["network_share_per_repetition"]
        v = sh[-1]
        add(
            "fel-network-takes-over",
            "§3.2.4, §5.1",
            "the FEL network takes the place of the feedback and produces most of the torque",
            v,
            verdict(v, lambda x: x >= 0.5, lambda x: x >= 0.3),
            f"network share Σ|U_i|/(Σ|U_i|+Σ|U_f|): first repetition {sh[0]:.2f}, last {v:.2f}",
            "last-repetition share ≥ 0.5 reproduced; ≥ 0.3 partly",
        )
    if "gaussian" in have and "learning" in laws["gaussian"]:
        g = laws["gaussian"]["learning"]
        t50 = g.get("t_share_50_s")
        add(
            "gaussian-takes-over-quickly",
            "§3.3 (Fig. 3-25), §5.1",
            "the Gaussian network takes most of the control action after about 0.05 s "
            "(§5.1: within the first 0.1 s)",
            t50,
            verdict(t50, lambda x: x <= 0.1, lambda x: x <= 0.5),
            f"first time the network's share of |u| over a trailing {SHARE_WINDOW_S * 1e3:.0f} ms "
            f"window reaches 50 %: {_fmt_s(t50)}, 90 %: {_fmt_s(g.get('t_share_90_s'))} "
            f"(first repetition)",
            "t50 ≤ 0.1 s reproduced; ≤ 0.5 s partly; later or never not",
        )
        sh = g["network_share_per_repetition"]
        add(
            "gaussian-provides-almost-all",
            "§5.1 (Fig. 3-23)",
            "the Gaussian network provides almost all of the required control action",
            sh[0],
            verdict(sh[0], lambda x: x >= 0.9, lambda x: x >= 0.5),
            f"network share of Σ|u| over the move: first repetition {sh[0]:.2f}, last {sh[-1]:.2f}",
            "first-repetition share ≥ 0.9 reproduced; ≥ 0.5 partly",
        )
        per = laws["gaussian"]["per_repetition"]
        e0 = per[0]["max_abs_error_deg"]
        el = per[-1]["max_abs_error_deg"]
        late = g.get("first_rep_after_1s_max_deg")
        ok_part = (el <= DESIGN_BOUND_DEG) or (late is not None and late <= DESIGN_BOUND_DEG)
        v = verdict(
            e0,
            lambda x: x <= DESIGN_BOUND_DEG,
            lambda x: ok_part,
        )
        add(
            "gaussian-within-design-bound",
            "§3.2.5, §5.1 (Fig. 3-21)",
            "the Gaussian tracking error is within the design bound "
            f"(0.5°; Φ/λ = {DESIGN_BOUND_DEG:.3f}°)",
            e0,
            v,
            f"max |e| first repetition {e0:.3f}° (after 1 s: {_fmt_deg(late)}), last repetition "
            f"({len(per)}) {el:.3f}°",
            "first repetition ≤ bound reproduced; last repetition or first after 1 s ≤ bound "
            "partly",
        )
        if {"pid", "sliding", "adaptive-sliding"} <= have:
            r0 = per[0]["rms_error_deg"]
            others = [rms("pid"), rms("sliding"), rms("adaptive-sliding")]
            add(
                "gaussian-good-vs-first-three",
                "§3.3",
                "Gaussian performance is good compared to the first three controllers",
                r0 / min(others),
                verdict(
                    r0 / min(others), lambda x: x <= 1.0, lambda x: x <= max(others) / min(others)
                ),
                f"Gaussian RMS error first repetition {r0:.4f}°, last "
                f"{per[-1]['rms_error_deg']:.4f}°; PID/sliding/adaptive "
                f"{others[0]:.4f}/{others[1]:.4f}/{others[2]:.4f}°",
                "first-repetition RMS ≤ best of three reproduced; ≤ worst of three partly",
            )
        if "fel" in have and "learning" in laws["fel"]:
            tg = g.get("time_to_learn_s")
            tf = laws["fel"]["learning"].get("time_to_learn_s")
            ratio = (tg / tf) if (tg is not None and tf) else None
            if tg is not None and tf is None:
                ratio = 0.0
            add(
                "gaussian-adapts-faster-than-fel",
                "§3.3, §5.1",
                "the Gaussian network adapts much more quickly than the backpropagation network",
                ratio,
                verdict(ratio, lambda x: x <= 0.5, lambda x: x < 1.0),
                f"movement time until the 1-s moving RMS error is within 1.5× the law's final "
                f"repetition RMS: Gaussian {_fmt_s(tg)}, FEL {_fmt_s(tf)}",
                "ratio ≤ 0.5 reproduced; < 1 partly",
            )
    bw = {k: v.get("bandwidth", {}).get("f_3db_hz", {}).get("hz") for k, v in laws.items()}
    bw = {k: x for k, x in bw.items() if x is not None}
    if bw:
        within = [k for k, x in bw.items() if 15.0 <= x <= 25.0]
        frac = len(within) / len(bw)
        add(
            "bandwidth-20hz-all",
            "§3.2, §3.3",
            "all five controllers have the same closed-loop bandwidth, 20 Hz",
            frac,
            verdict(frac, lambda x: x == 1.0, lambda x: x > 0.0),
            "measured −3 dB of |T|: "
            + ", ".join(f"{k} {_fmt_hz(laws[k]['bandwidth']['f_3db_hz'])}" for k in bw)
            + "; |S| reaches −3 dB at: "
            + ", ".join(
                f"{k} {_fmt_hz(laws[k]['bandwidth'].get('f_sensitivity_hz', {}))}" for k in bw
            ),
            "all within 15–25 Hz reproduced; some partly; none not",
        )
    order = ["pid", "sliding", "fel", "gaussian"]
    cu = {k: v["compute_us_per_step"] for k, v in laws.items() if "compute_us_per_step" in v}
    if len(cu) >= 3:
        agree = ordering_agreement(cu, order)
        add(
            "computation-order",
            "§3.3, §5.1",
            "computation: PID fastest, sliding/adaptive more, FEL more still, Gaussian most",
            agree,
            verdict(agree, lambda x: x >= 0.99, lambda x: x >= 0.5),
            "compiled µs per step: " + ", ".join(f"{k} {x:.3f}" for k, x in cu.items()),
            "fraction of the thesis's ordered pairs (pid<sliding<fel<gaussian) that hold: "
            "1 reproduced; ≥ 0.5 partly",
        )
    mem = {k: v["state_bytes"] + v["params_bytes"] for k, v in laws.items() if "state_bytes" in v}
    if len(mem) >= 3:
        order_m = ["pid", "sliding", "adaptive-sliding", "fel", "gaussian"]
        agree = ordering_agreement(mem, order_m)
        add(
            "memory-order",
            "§3.3, §5.1",
            "memory: PID small, adaptive more than sliding, FEL larger, Gaussian largest",
            agree,
            verdict(agree, lambda x: x >= 0.99, lambda x: x >= 0.5),
            "state + params bytes: " + ", ".join(f"{k} {x}" for k, x in mem.items()),
            "fraction of ordered pairs that hold: 1 reproduced; ≥ 0.5 partly",
        )
    if experimental:
        ratios = {
            k: experimental[k]["rms_error_deg"] / laws[k]["rms_error_deg"]
            for k in experimental
            if k in laws and laws[k]["rms_error_deg"] > 0
        }
        if "fel" in ratios:
            worst = max(ratios, key=lambda k: ratios[k])
            rank = sorted(ratios.values(), reverse=True).index(ratios["fel"]) + 1
            add(
                "fel-suffers-most-from-noise",
                "§4.2.3",
                "FEL suffers most from the real rig's noise (its performance degrades most)",
                float(rank),
                verdict(float(rank), lambda x: x == 1.0, lambda x: x <= 2.0),
                "RMS error experimental/nominal: "
                + ", ".join(f"{k} {x:.2f}×" for k, x in ratios.items())
                + f"; worst: {worst}",
                "FEL degrades most (rank 1) reproduced; rank 2 partly",
            )
            fe = experimental["fel"]["per_repetition"]
            fn = laws["fel"]["per_repetition"]
            ie = fe[0]["rms_error_deg"] / fe[-1]["rms_error_deg"]
            inn = fn[0]["rms_error_deg"] / fn[-1]["rms_error_deg"]
            rel = ie / inn
            add(
                "fel-no-improvement-with-noise",
                "§4.2.3",
                "on the real rig FEL does not improve much with more learning iterations",
                rel,
                verdict(rel, lambda x: x <= 0.5, lambda x: x <= 0.8),
                f"RMS error improvement first→last repetition: experimental {ie:.2f}×, nominal "
                f"{inn:.2f}×",
                "experimental improvement ≤ 0.5 × nominal reproduced; ≤ 0.8 × partly",
            )
    return out


def _fmt_s(x: float | None) -> str:
    return "never" if x is None else f"{x:.3f} s"


def _fmt_deg(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.3f}°"


def _fmt_hz(d: dict[str, Any]) -> str:
    hz = d.get("hz")
    if hz is None:
        return "n/a"
    pre = {"below": "< ", "above": "> ", "unstable_above": "unstable above "}.get(d["bound"], "")
    return f"{pre}{hz:.1f} Hz"


# ------------------------------------------------------------------ the comparison


def _json_params(params: Any) -> dict[str, Any]:
    return {k: (v if not isinstance(v, tuple) else list(v)) for k, v in asdict(params).items()}


def default_repetitions(law: str, fel_repetitions: int, gaussian_repetitions: int) -> int:
    return {"fel": fel_repetitions, "gaussian": gaussian_repetitions}.get(law, 1)


def law_result(run: LawRun) -> dict[str, Any]:
    """The per-law result dict (tracking, effort, memory, params, per-repetition, learning)."""
    expected = run.cfg.ticks_per_repetition
    per = [rep_metrics(r, expected) for r in run.results]
    d: dict[str, Any] = {"law": run.law, "rig": run.rig}
    d.update(per[-1])
    d["metrics_from"] = (
        f"repetition {len(per)} of {len(per)}" if len(per) > 1 else "the single repetition"
    )
    d["step_s"] = run.cfg.period
    d["repetitions"] = len(per)
    d["params"] = _json_params(run.instance.params)
    d["per_repetition"] = per
    d["learning"] = learning_story(run)
    d["learning"]["first_rep_after_1s_max_deg"] = window_metrics(
        run.results[0], 1.0, run.cfg.move_duration + 1e-9
    )["max_abs_error_deg"]
    d.update(memory(run))
    d["sim_wall_s"] = run.wall_s
    if run.law == "pid":
        dur = run.cfg.move_duration
        d["pid_nonlinearity_correlation"] = pid_nonlinearity_correlation(
            run.last, run.cfg.rig.plant.to_array(), 0.5, max(0.6, dur - 0.5)
        )
        d["pid_nonlinearity_rate_correlation"] = pid_nonlinearity_correlation(
            run.last, run.cfg.rig.plant.to_array(), 0.5, max(0.6, dur - 0.5), rate=True
        )
    return d


def _variant_result(var: Variant, run: LawRun) -> dict[str, Any]:
    expected = run.cfg.ticks_per_repetition
    per = [rep_metrics(r, expected) for r in run.results]
    return {
        "id": var.id,
        "law": var.law,
        "overrides": dict(var.overrides),
        "topic": var.topic,
        "default_reading": var.default_reading,
        "alternative": var.alternative,
        "repetitions": len(per),
        "first": per[0],
        "last": per[-1],
        "per_repetition": per,
        "learning": learning_story(run),
        "completed": all(p["completed"] for p in per) and len(per) == len(run.results),
    }


def compare(
    rig: str,
    out_dir: str | Path,
    *,
    duration_s: float | None = None,
    fel_repetitions: int = 10,
    gaussian_repetitions: int = 5,
    variants: bool = True,
    bandwidth: bool = True,
    figures: bool = True,
    timing_repeats: int = 5,
    in_loop_s: float = 1.0,
    laws: tuple[str, ...] = LAW_NAMES,
    progress: bool = True,
    stream: Any = None,
) -> dict[str, Any]:
    """Run the comparison on ``rig`` and write report.md, results.json and figures to out_dir.

    With ``rig="experimental"`` the nominal rig is run as well and the report compares them.
    ``duration_s`` shortens every move (tests); the repetition counts apply to FEL/Gaussian.
    Returns the results dict that results.json holds.
    """
    if rig not in RIG_PRESETS:
        from rtctl.errors import ConfigError

        raise ConfigError("--rig", rig, f"one of {', '.join(RIG_PRESETS)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    rigs = [rig] if rig != "experimental" else ["nominal", "experimental"]
    sim_rig = rigs[0]
    n_var = len([v for v in VARIANTS if v.law in laws]) if variants else 0
    total = len(laws) * len(rigs) + n_var + len(laws) + (len(laws) if bandwidth else 0) + 2
    pg = Progress(total, stream, progress)

    runs: dict[str, dict[str, LawRun]] = {r: {} for r in rigs}
    results: dict[str, dict[str, dict[str, Any]]] = {r: {} for r in rigs}
    for r in rigs:
        for law in laws:
            pg.stage(f"{law} on the {r} rig ...")
            reps = default_repetitions(law, fel_repetitions, gaussian_repetitions)
            lr = run_law(law, r, reps, duration_s=duration_s, note=pg.note)
            runs[r][law] = lr
            results[r][law] = law_result(lr)
    main = results[sim_rig]
    variant_runs: dict[str, LawRun] = {}
    if variants:
        for var in VARIANTS:
            if var.law not in laws:
                continue
            pg.stage(f"variant {var.id}: {var.alternative} ...")
            reps = 1
            if var.repetitions_from == "law":
                reps = default_repetitions(var.law, fel_repetitions, gaussian_repetitions)
            lr = run_law(
                var.law,
                sim_rig,
                reps,
                duration_s=duration_s,
                overrides=var.overrides,
                note=pg.note,
            )
            variant_runs[var.id] = lr
            main[var.law].setdefault("variants", {})[var.id] = _variant_result(var, lr)
    for law in laws:
        pg.stage(f"{law}: compute time (compiled replay, in-loop lockstep) ...")
        lr = runs[sim_rig][law]
        ct = compiled_step_time(lr, repeats=timing_repeats)
        main[law]["compute_us_per_step"] = ct["median_us"]
        main[law]["compute_compiled"] = ct
        il = in_loop_compute(law, sim_rig, in_loop_s)
        main[law]["compute_us_in_loop"] = il.get("median_us", float("nan"))
        main[law]["compute_in_loop"] = il
        main[law]["cpu_load_at_step"] = ct["median_us"] * 1e-6 / lr.cfg.period
        if rig == "experimental":
            for k in ("compute_us_per_step", "compute_us_in_loop", "cpu_load_at_step"):
                results["experimental"][law][k] = main[law][k]
    sweeps: dict[str, dict[str, Any]] = {}
    for law in laws:
        main[law]["design_bandwidth"] = design_bandwidth(law, runs[sim_rig][law].instance.params)
        if bandwidth:
            pg.stage(f"{law}: closed-loop bandwidth sweep ...")
            sweeps[law] = bandwidth_sweep(runs[sim_rig][law])
            main[law]["bandwidth"] = sweeps[law]
    exp = results.get("experimental") if rig == "experimental" else None
    interp = interpretations(main, laws)
    data: dict[str, Any] = {
        "rig": rig,
        "simulation_rig": sim_rig,
        "rigs_run": rigs,
        "duration_s": duration_s or 15.0,
        "laws": results[rig],
        "interpretations": interp,
        "claims": claims(main, exp),
    }
    if rig == "experimental":
        data["nominal"] = results["nominal"]
        data["degradation"] = degradation(results["nominal"], results["experimental"])
    pg.stage("figures ...")
    figs: list[str] = []
    if figures:
        from rtctl.report_figures import make_figures

        figs = make_figures(runs, variant_runs, sweeps, out, sim_rig)
    data["figures"] = figs
    pg.stage("report.md, results.json ...")
    data["wall_s"] = time.perf_counter() - t_start
    from rtctl.report_md import render

    (out / "results.json").write_text(json.dumps(_jsonable(data), indent=1, allow_nan=False))
    (out / "report.md").write_text(render(data))
    pg.note(f"done: {out / 'report.md'} in {data['wall_s']:.1f} s")
    return data


def degradation(nom: dict[str, Any], exp: dict[str, Any]) -> dict[str, dict[str, float]]:
    """experimental / nominal ratios of the final-repetition metrics, per law."""
    keys = ("rms_error_deg", "max_abs_error_deg", "rms_torque_Nm", "torque_variation_Nm_s")
    out = {}
    for law in exp:
        if law in nom:
            out[law] = {
                k: (exp[law][k] / nom[law][k]) if nom[law][k] else float("nan") for k in keys
            }
    return out


def interpretations(main: dict[str, Any], laws: tuple[str, ...]) -> list[dict[str, Any]]:
    """Each interpretation: the law's docstring bullets, plus every variant with the default's
    and the alternative's measured result."""
    out: list[dict[str, Any]] = []
    for law in laws:
        d = main[law]
        for text in docstring_interpretations(law):
            out.append({"law": law, "kind": "docstring", "text": text})
        for vid, v in d.get("variants", {}).items():
            if v["repetitions"] == 1 and d["repetitions"] > 1:
                default = d["per_repetition"][0]
                which = "first repetition"
            else:
                default = d["per_repetition"][-1]
                which = "final repetition" if v["repetitions"] > 1 else "the run"
            out.append(
                {
                    "law": law,
                    "kind": "variant",
                    "id": vid,
                    "topic": v["topic"],
                    "chosen": v["default_reading"],
                    "alternative": v["alternative"],
                    "compared": which,
                    "chosen_result": _brief(default),
                    "alternative_result": _brief(v["last"]),
                    "alternative_completed": v["completed"],
                }
            )
    return out


def _brief(m: dict[str, Any]) -> dict[str, Any]:
    return {
        k: m[k]
        for k in (
            "max_abs_error_deg",
            "rms_error_deg",
            "max_abs_torque_Nm",
            "rms_torque_Nm",
            "torque_variation_Nm_s",
            "completed",
        )
    }


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


# ------------------------------------------------------------------ CLI


def cmd_compare(args: argparse.Namespace) -> int:
    data = compare(
        args.rig,
        args.out,
        duration_s=args.duration,
        fel_repetitions=args.fel_repetitions,
        gaussian_repetitions=args.gaussian_repetitions,
        variants=not args.no_variants,
        progress=not args.quiet,
    )
    if args.json:
        print(json.dumps(_jsonable(data), allow_nan=False))
        return 0
    print(f"rig {data['rig']} (compare took {data['wall_s']:.1f} s); report: {args.out}/report.md")
    print(
        f"{'law':<18}{'max e °':>9}{'rms e °':>9}{'max ė °/s':>11}{'max u':>8}{'rms u':>8}"
        f"{'step ms':>9}{'µs/step':>9}{'µs loop':>9}{'state B':>9}"
    )
    for law, d in data["laws"].items():
        print(
            f"{law:<18}{d['max_abs_error_deg']:>9.4f}{d['rms_error_deg']:>9.4f}"
            f"{d['max_abs_velocity_error_deg_s']:>11.3f}{d['max_abs_torque_Nm']:>8.3f}"
            f"{d['rms_torque_Nm']:>8.3f}{d['step_s'] * 1e3:>9.1f}"
            f"{d.get('compute_us_per_step', float('nan')):>9.3f}"
            f"{d.get('compute_us_in_loop', float('nan')):>9.2f}{d['state_bytes']:>9d}"
        )
    for c in data["claims"]:
        print(f"  [{c['verdict']}] {c['claim']}")
    return 0


def _positive_int(text: str) -> int:
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text}: an integer >= 1")
    return v


def register(sub: Any) -> None:
    """Add ``rtctl compare`` to the CLI's subparsers."""
    p = sub.add_parser(
        "compare",
        help="run all five laws on the thesis move; write report.md, results.json, figures",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--rig", choices=RIG_PRESETS, default="nominal", help="rig model")
    p.add_argument("--json", action="store_true", help="print results.json to stdout")
    p.add_argument("--fel-repetitions", type=_positive_int, default=10, metavar="N")
    p.add_argument(
        "--gaussian-repetitions",
        type=_positive_int,
        default=5,
        metavar="N",
        help="Gaussian repetitions (default 5: its error reaches the 0.573° bound by the 5th)",
    )
    p.add_argument("--duration", type=float, default=None, metavar="S", help="shorten each move")
    p.add_argument("--no-variants", action="store_true", help="skip the interpretation variants")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=cmd_compare)


# ------------------------------------------------------------------ bench batch


def bench_batch(repeats: int = 7, baseline: bool = True, loop_s: float = 1.0) -> dict[str, Any]:
    """Batch PID 15 s move at 2 kHz (median of ``repeats``) vs python-control, and every law's
    per-step compute time in the loop and in compiled code."""
    cfg = make_config({"controller": "pid"})
    run_batch(cfg)  # compile
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run_batch(cfg)
        walls.append(time.perf_counter() - t0)
    walls.sort()
    med = walls[len(walls) // 2]
    out: dict[str, Any] = {
        "batch_pid": {
            "move_s": cfg.move_duration,
            "ticks": cfg.ticks_per_repetition,
            "median_s": med,
            "min_s": walls[0],
            "max_s": walls[-1],
            "realtime_ratio": cfg.move_duration / med,
            "goal_realtime_ratio": 2000.0,
        }
    }
    if baseline:
        try:
            from rtctl.baselines import pycontrol_pid

            pc_s, pc_err = pycontrol_pid()
            out["pycontrol"] = {
                "wall_s": pc_s,
                "max_err_deg": pc_err,
                "speedup": pc_s / med,
                "goal_speedup": 50.0,
            }
        except ModuleNotFoundError as err:
            out["pycontrol"] = {"error": f"python-control not installed ({err.name})"}
    laws = {}
    for law in LAW_NAMES:
        lr = run_law(law, "nominal", 1, duration_s=2.0)
        cc = compiled_step_distribution(lr)
        ct = compiled_step_time(lr, repeats=5)
        il = in_loop_compute(law, "nominal", loop_s)
        laws[law] = {
            "step_s": lr.cfg.period,
            "compiled_median_us": ct["median_us"],
            "compiled_chunk_median_us": cc["median_us"],
            "compiled_chunk_p99_us": cc["p99_us"],
            "in_loop_median_us": il.get("median_us"),
            "in_loop_p99_us": il.get("p99_us"),
        }
    out["laws"] = laws
    return out


def cmd_bench_batch(args: argparse.Namespace) -> int:
    out = bench_batch(args.repeats, not args.no_baseline)
    if args.json:
        print(json.dumps(_jsonable(out)))
        return 0
    b = out["batch_pid"]
    print(
        f"batch simulator, PID, {b['move_s']:.0f} s move at 2 kHz ({b['ticks']} ticks), "
        f"{args.repeats} runs: median {b['median_s'] * 1e3:.2f} ms "
        f"(min {b['min_s'] * 1e3:.2f}, max {b['max_s'] * 1e3:.2f}) = "
        f"{b['realtime_ratio']:.0f}× real time (goal ≥ {b['goal_realtime_ratio']:.0f}×)"
    )
    pc = out.get("pycontrol")
    if pc and "wall_s" in pc:
        print(
            f"python-control input_output_response, same PID loop: {pc['wall_s']:.2f} s "
            f"(max err {pc['max_err_deg']:.3f}°): batch is {pc['speedup']:.0f}× faster "
            f"(goal ≥ {pc['goal_speedup']:.0f}×)"
        )
    elif pc:
        print(f"python-control: {pc['error']}")
    print(
        "per-step law compute (µs)      compiled: median  chunk-med  chunk-p99   "
        "in loop: median     p99"
    )
    for law, d in out["laws"].items():
        print(
            f"  {law:<18} step {d['step_s'] * 1e3:4.1f} ms  {d['compiled_median_us']:>9.3f}"
            f"{d['compiled_chunk_median_us']:>11.3f}{d['compiled_chunk_p99_us']:>11.3f}"
            f"{d['in_loop_median_us']:>18.3f}{d['in_loop_p99_us']:>8.3f}"
        )
    print(
        "  (compiled: SPEC.step replaying recorded inputs; chunk = per-step mean of 256-step "
        "blocks; in loop: timing['compute'] = decode + trajectory + law + DAC encode)"
    )
    return 0


def register_bench(bsub: Any) -> None:
    """Add ``rtctl bench batch`` to the ``rtctl bench`` subparsers."""
    p = bsub.add_parser(
        "batch", help="batch simulator vs python-control; per-step compute of every law"
    )
    p.add_argument("--repeats", type=_positive_int, default=7, help="batch runs (median)")
    p.add_argument("--no-baseline", action="store_true", help="skip python-control")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_bench_batch)


__all__ = [
    "compare",
    "claims",
    "verdict",
    "register",
    "register_bench",
    "bench_batch",
    "run_law",
    "N_INPUTS",
]
