"""Replay of rtctl MCAP logs: the run's story, figures, export, and deterministic re-execution.

``rtctl replay RUN.mcap`` reads a log (finished, or cut short and recovered up to its last
complete chunk) and prints what happened: configuration, tracking, timing, overruns, faults,
events and link statistics. ``--check`` re-executes the logged law on the logged samples with
the logged timestamps and the configuration stored in the log — :class:`hal.replay.ReplayHal`
and :class:`hal.replay.ReplayClock` behind the unchanged :func:`rtctl.run.run` — and verifies
every command and law output is identical to the logged one, bit for bit. ``--controller``
runs another law (or other parameters) open-loop on the same samples, side by side.

Python API::

    load_arrays(path)     -> {topic: {field: ndarray}}   (DataFrame-friendly)
    replay(log, ...)      -> ReplayResult                (re-executed records per topic)
    check(log)            -> CheckResult                 (identical ticks, first divergence)
    story(log)            -> dict                        (what ``rtctl replay`` prints)

The reader never executes anything from the file: metadata and /events are JSON, topics are
fixed binary layouts, the configuration is validated by :func:`rtctl.config.make_config`.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rtctl.config import RunConfig, make_config, parse_value, set_dotted
from rtctl.errors import ConfigError, LogFormatError, RtctlError
from rtctl.record import (
    KIND_TICK,
    TOPIC_COMMAND,
    TOPIC_CTRL,
    TOPIC_PLANT,
    TOPIC_SAMPLE,
    TOPIC_TIMING,
    W_KIND,
    W_TICK,
)
from rtctl.recorder.reader import LogData, read_log
from rtctl.stats import finite_max_abs, finite_rms, timing_table

EXIT_OK = 0
EXIT_MISMATCH = 1
#: topics whose every field a --check compares (timing is measured, the plant is not re-run)
CHECK_TOPICS = (TOPIC_SAMPLE, TOPIC_COMMAND, TOPIC_CTRL)


# ------------------------------------------------------------------------------ loading
def load(path: str | Path) -> LogData:
    """Read a log for replay; LogFormatError (one clear line) for anything unreadable."""
    log = read_log(path)
    if log.topics.get(TOPIC_SAMPLE) is None or log.topics[TOPIC_SAMPLE].shape[0] == 0:
        raise LogFormatError(f"{path}: the log holds no tick messages (/hal/sample is empty)")
    return log


def load_arrays(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """Every per-tick topic of a log as ``{topic: {field: 1-D array}}`` (``tick`` included),
    e.g. ``pandas.DataFrame(load_arrays(p)["/ctrl/state"])``; raw frames (``data`` is 8 bytes
    per message) come as an ``(n, 8)`` uint8 array."""
    log = read_log(path)
    return arrays_of(log)


def arrays_of(log: LogData) -> dict[str, dict[str, np.ndarray]]:
    """The topics of a decoded log as ``{topic: {field: array}}`` (copies, contiguous)."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for topic, arr in log.topics.items():
        out[topic] = {n: np.ascontiguousarray(arr[n]) for n in arr.dtype.names or ()}
    return out


def config_of(log: LogData) -> RunConfig:
    """The run configuration stored in the log (validated; never evaluated)."""
    rt = log.metadata.get("rtctl", {})
    try:
        data = json.loads(rt["config"])
    except (KeyError, ValueError) as err:
        raise LogFormatError(f"{log.path}: rtctl metadata has no valid configuration") from err
    try:
        return make_config(data)
    except ConfigError as err:
        raise LogFormatError(f"{log.path}: the stored configuration is not valid: {err}") from err


def logged_period_ns(log: LogData, cfg: RunConfig) -> int:
    """The control period the run used, ns (metadata ``period_ns``, else from the config)."""
    try:
        return int(log.metadata["rtctl"]["period_ns"])
    except (KeyError, ValueError):
        return cfg.period_ns


def _replay_config(cfg: RunConfig) -> RunConfig:
    """The logged config with the host-side settings a replay must not apply (realtime
    scheduling, CPU pinning, file logging) turned off; nothing the law sees changes."""
    loop = dataclasses.replace(cfg.loop, clock="lockstep", fifo=False, cpu=-1)
    log = dataclasses.replace(cfg.log, enabled=False)
    return dataclasses.replace(cfg, loop=loop, log=log)


def other_config(
    log: LogData, controller: str | None, overrides: list[str] | tuple[str, ...] = ()
) -> RunConfig:
    """The logged config with another law and/or ``KEY=VALUE`` overrides, on the logged
    period (a law's own default step would change the schedule)."""
    cfg = config_of(log)
    data = cfg.to_dict()
    if controller:
        data["controller"] = controller
    data["period_s"] = logged_period_ns(log, cfg) * 1e-9
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep:
            raise RtctlError(f"--set {item!r}: expected KEY=VALUE")
        set_dotted(data, key.strip(), parse_value(value.strip()))
    return make_config(data)


# ------------------------------------------------------------------------------ re-execution
@dataclass
class ReplayResult:
    """Records of a re-execution, per topic and field, plus the run's summary."""

    cfg: RunConfig
    topics: dict[str, dict[str, np.ndarray]]  # replay layout topics (no /sim/plant)
    summary: dict[str, Any]
    ticks: int


def replay(log: LogData, cfg: RunConfig | None = None) -> ReplayResult:
    """Re-execute ``cfg`` (default: the logged configuration) on the logged samples and
    schedule through the unchanged loop, logging to memory."""
    from hal.replay import ReplayClock, ReplayHal
    from rtctl.assembly import layout_for
    from rtctl.loop import MemorySink
    from rtctl.run import run

    cfg = _replay_config(cfg if cfg is not None else config_of(log))
    hal = ReplayHal.from_log(log, cfg)
    clock = ReplayClock(log, cfg.period_ns, cfg.ticks_per_repetition)
    layout = layout_for(cfg, has_truth=hal.has_truth, link=hal.link)
    n_logged = int(log.topics[TOPIC_SAMPLE].shape[0])
    sink = MemorySink(layout.width, capacity=n_logged + 64)
    res = run(cfg, hal=hal, clock=clock, sink=sink)
    recs = sink.records[: sink.count]
    # tick records only; a tick past the recorded data reads as FAULT and stops the loop: it is
    # not a replayed tick
    last = int(log.topics[TOPIC_SAMPLE]["tick"][-1])
    rows = np.flatnonzero((recs[:, W_KIND] == KIND_TICK) & (recs[:, W_TICK] <= last))
    topics: dict[str, dict[str, np.ndarray]] = {}
    tick_col = recs[rows, W_TICK].astype(np.int64)
    for t in layout.topics:
        cols: dict[str, np.ndarray] = {"tick": tick_col}
        for i, (name, kind) in enumerate(t.fields):
            col = recs[rows, t.offset + i]
            cols[name] = col.astype(np.int64) if kind == "i8" else col
        topics[t.name] = cols
    del sink
    return ReplayResult(cfg=cfg, topics=topics, summary=res.summary, ticks=int(rows.shape[0]))


def _same(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Element-wise bit-for-bit equality (floats compared by their bits, so NaN == NaN)."""
    if a.dtype.kind == "f" or b.dtype.kind == "f":
        a64 = np.ascontiguousarray(a, dtype=np.float64).view(np.int64)
        b64 = np.ascontiguousarray(b, dtype=np.float64).view(np.int64)
        return a64 == b64
    return np.asarray(a, np.int64) == np.asarray(b, np.int64)


@dataclass
class CheckResult:
    """Outcome of ``--check``."""

    ok: bool
    logged_ticks: int
    replayed_ticks: int
    identical_ticks: int  # leading ticks where every compared field is identical
    compared_fields: list[str]
    first_divergence: dict[str, Any] | None = None  # tick, fields {name: [logged, replayed]}
    summary: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _num(x: Any) -> Any:
    x = x.item() if hasattr(x, "item") else x
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return x


def check(log: LogData) -> CheckResult:
    """Re-execute the logged law on the logged data; compare every command and law output."""
    rr = replay(log)
    logged_ticks = log.topics[TOPIC_SAMPLE]["tick"].astype(np.int64)
    rep_ticks = rr.topics[TOPIC_SAMPLE]["tick"]
    n = min(logged_ticks.shape[0], rep_ticks.shape[0])
    bad = logged_ticks[:n] != rep_ticks[:n]
    names: list[str] = []
    masks: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]] = []
    for topic in CHECK_TOPICS:
        la = log.topics.get(topic)
        ra = rr.topics.get(topic)
        if la is None or ra is None:
            continue
        m = min(n, la.shape[0])
        for fname in la.dtype.names or ():
            if fname == "tick" or fname not in ra:
                continue
            names.append(f"{topic}.{fname}")
            eq = np.ones(n, bool)
            eq[:m] = _same(la[fname][:m], ra[fname][:m])
            if m < n:
                eq[m:] = False
            masks.append((f"{topic}.{fname}", eq, la[fname], ra[fname]))
            bad |= ~eq
    first = int(np.argmax(bad)) if bad.any() else n
    div: dict[str, Any] | None = None
    if first < n:
        fields = {
            name: [_num(lv[first]), _num(rv[first])] for name, eq, lv, rv in masks if not eq[first]
        }
        div = {
            "tick": int(logged_ticks[first]),
            "replayed_tick": int(rep_ticks[first]),
            "fields": fields,
        }
    elif logged_ticks.shape[0] != rep_ticks.shape[0]:
        extra = (
            "replay stopped early"
            if rep_ticks.shape[0] < n or first == rep_ticks.shape[0]
            else "replay ran past the log"
        )
        t = int(logged_ticks[n]) if n < logged_ticks.shape[0] else int(rep_ticks[n])
        div = {"tick": t, "fields": {}, "note": extra}
    ok = div is None
    return CheckResult(
        ok=ok,
        logged_ticks=int(logged_ticks.shape[0]),
        replayed_ticks=int(rep_ticks.shape[0]),
        identical_ticks=first,
        compared_fields=names,
        first_divergence=div,
        summary={k: rr.summary.get(k) for k in ("ticks", "stop_reason", "fault", "wall_s")},
    )


@dataclass
class Comparison:
    """``--controller``: what another law would have commanded on the same samples."""

    logged_controller: str
    other_controller: str
    ticks: np.ndarray
    logged_torque: np.ndarray  # N·m, /hal/command torque of the log
    other_torque: np.ndarray  # N·m, the other law's commanded torque, open-loop
    logged_code: np.ndarray
    other_code: np.ndarray
    other_ctrl: dict[str, np.ndarray]
    summary: dict[str, Any]


def _series_stats(u: np.ndarray) -> dict[str, float]:
    v = u[np.isfinite(u)]
    return {
        "max_abs_Nm": finite_max_abs(v),
        "rms_Nm": finite_rms(v),
        "mean_Nm": float(np.mean(v)) if v.size else float("nan"),
    }


def compare(log: LogData, controller: str | None, overrides: list[str]) -> Comparison:
    """Run ``controller`` (with ``overrides``) open-loop on the logged samples and schedule."""
    cfg = other_config(log, controller, overrides)
    rr = replay(log, cfg)
    lc = log.topics[TOPIC_COMMAND]
    ticks, li, ri = np.intersect1d(
        lc["tick"], rr.topics[TOPIC_COMMAND]["tick"], return_indices=True
    )
    lu = lc["torque"][li].astype(np.float64)
    ru = rr.topics[TOPIC_COMMAND]["torque"][ri]
    d = ru - lu
    fin = np.isfinite(d)
    summary = {
        "logged": {"controller": log.layout.law, **_series_stats(lu)},
        "other": {
            "controller": cfg.controller,
            "overrides": list(overrides),
            **_series_stats(ru),
            "stop_reason": rr.summary.get("stop_reason"),
        },
        "ticks": int(ticks.shape[0]),
        "rms_difference_Nm": float(np.sqrt(np.mean(d[fin] ** 2))) if fin.any() else float("nan"),
        "max_abs_difference_Nm": float(np.max(np.abs(d[fin]))) if fin.any() else float("nan"),
        "identical_codes": int(
            np.sum(lc["dac_code"][li] == rr.topics[TOPIC_COMMAND]["dac_code"][ri])
        ),
    }
    return Comparison(
        logged_controller=log.layout.law,
        other_controller=cfg.controller,
        ticks=ticks,
        logged_torque=lu,
        other_torque=ru,
        logged_code=lc["dac_code"][li],
        other_code=rr.topics[TOPIC_COMMAND]["dac_code"][ri],
        other_ctrl={k: v[ri] for k, v in rr.topics[TOPIC_CTRL].items()},
        summary=summary,
    )


# ------------------------------------------------------------------------------ the story
def _tracking(log: LogData) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, str]:
    """(ticks, position error rad, velocity error rad/s, torque N·m, source)."""
    ctrl = log.topics[TOPIC_CTRL]
    cmd = log.topics[TOPIC_COMMAND]
    plant = log.topics.get(TOPIC_PLANT)
    n = min(ctrl.shape[0], cmd.shape[0])
    if plant is not None and plant.shape[0] >= n and n:
        m = min(n, plant.shape[0])
        e = ctrl["theta_d"][:m] - plant["theta"][:m]
        ev = ctrl["omega_d"][:m] - plant["omega"][:m]
        src = TOPIC_PLANT
        n = m
    else:
        e = ctrl["theta_d"][:n] - ctrl["theta"][:n]
        ev = ctrl["omega_d"][:n] - ctrl["omega"][:n]
        src = TOPIC_CTRL + " (measured)"
    return ctrl["tick"][:n], e, ev, cmd["torque"][:n].astype(np.float64), src


def _missed(ticks: np.ndarray) -> np.ndarray:
    """Periods skipped before each logged tick (from the gaps in the tick sequence)."""
    out = np.zeros(ticks.shape[0], np.int64)
    if ticks.shape[0] > 1:
        out[1:] = np.maximum(np.diff(ticks.astype(np.int64)) - 1, 0)
    return out


def story(log: LogData) -> dict[str, Any]:
    """Everything ``rtctl replay`` prints, as one JSON-friendly dict."""
    from rtctl.run import tracking_metrics
    from rtctl.stats import distribution

    rt = log.metadata.get("rtctl", {})
    try:
        cfg_d: dict[str, Any] = json.loads(rt.get("config", "{}"))
    except ValueError:
        cfg_d = {}
    period_ns = int(rt.get("period_ns", "0") or 0)
    smp = log.topics[TOPIC_SAMPLE]
    n = int(smp.shape[0])
    out: dict[str, Any] = {
        "path": log.path,
        "schema_version": log.schema_version,
        "config": {
            "controller": rt.get("controller", log.layout.law),
            "rig_preset": cfg_d.get("rig", {}).get("preset", ""),
            "hal": rt.get("hal", ""),
            "clock": rt.get("clock", ""),
            "policy": cfg_d.get("loop", {}).get("policy", ""),
            "period_s": period_ns * 1e-9,
            "repetitions": cfg_d.get("repetitions", 1),
            "duration_s": cfg_d.get("duration_s", 0.0),
        },
        "ticks": n,
        "first_tick": int(smp["tick"][0]) if n else 0,
        "last_tick": int(smp["tick"][-1]) if n else 0,
        "duration_s": (int(smp["t_ns"][-1]) - int(smp["t_ns"][0])) * 1e-9 if n else 0.0,
        "log_time_span_s": log.time_span_ns * 1e-9,
        "messages": dict(log.counts),
    }
    _, e, ev, u, src = _tracking(log)
    tm = tracking_metrics(e, u)
    tm["max_abs_velocity_error_deg_s"] = math.degrees(finite_max_abs(ev))
    tm["source"] = src
    out["tracking"] = tm
    tim = log.topics.get(TOPIC_TIMING)
    if tim is not None and tim.shape[0] > 1:
        sl = slice(1, None)  # the first tick pays for cache warm-up
        out["timing"] = {
            name: distribution(tim[name + "_ns"][sl])
            for name in ("lateness", "read", "compute", "write", "log", "work")
        }
    gaps = _missed(smp["tick"])
    out["missed_periods"] = int(gaps.sum())
    out["ticks_after_skip"] = int(np.count_nonzero(gaps))
    evcounts: dict[str, int] = {}
    for e_ in log.events:
        k = str(e_.get("event", "?"))
        evcounts[k] = evcounts.get(k, 0) + 1
    out["events"] = evcounts
    out["overruns"] = int(
        sum(int(e_.get("overruns", 0)) for e_ in log.events if e_.get("event") == "overrun")
    )
    out["faults"] = [
        {k: e_.get(k) for k in ("tick", "t_ns", "fault", "detail", "text")}
        for e_ in log.events
        if e_.get("event") == "fault" or e_.get("severity") == "error"
    ]
    stops = [e_ for e_ in log.events if e_.get("event") == "run_stop"]
    out["stop_reason"] = stops[-1].get("reason") if stops else "unknown (no run_stop event)"
    link: dict[str, Any] = {}
    ls = [e_ for e_ in log.events if e_.get("event") == "link_stats"]
    if ls:
        last = ls[-1]
        link["totals"] = {k: last.get(k) for k in ("lost", "duplicated", "late", "crc_errors")}
        link["reports"] = len(ls)
    for topic, arr in log.topics.items():
        if topic.endswith("/frames"):
            d = arr["direction"]
            link[topic] = {"rx": int(np.sum(d == 0)), "tx": int(np.sum(d == 1))}
    out["link"] = link
    summ = log.metadata.get("rtctl.summary")
    if summ:
        out["stored_summary"] = {
            k: summ[k]
            for k in ("ticks", "stop_reason", "fault", "overruns", "missed_periods", "log_dropped")
            if k in summ
        }
    out["recovered"] = {
        "recovered": log.recovered,
        "note": log.recovered_note,
        "ticks": n,
        "time_span_s": out["duration_s"],
    }
    return out


def _fmt(x: Any, nd: int = 4) -> str:
    if isinstance(x, float):
        return "nan" if math.isnan(x) else f"{x:.{nd}g}"
    return str(x)


def print_story(s: dict[str, Any]) -> None:
    c = s["config"]
    print(f"{s['path']}: rtctl log (schema {s['schema_version']})")
    print(
        f"  run         {c['controller']} on {c['hal']} (rig {c['rig_preset'] or '?'}), "
        f"{c['clock']} clock, policy {c['policy']}, period {c['period_s'] * 1e3:g} ms, "
        f"{c['repetitions']} repetition(s)"
    )
    print(
        f"  duration    {s['duration_s']:.3f} s of samples, {s['ticks']} ticks "
        f"({s['first_tick']}..{s['last_tick']}), stop: {s['stop_reason']}"
    )
    r = s["recovered"]
    if r["recovered"]:
        print(
            f"  RECOVERED   truncated log: {r['ticks']} ticks ({r['time_span_s']:.3f} s) "
            f"recovered — {r['note']}"
        )
    t = s["tracking"]
    print(
        f"  tracking    max {_fmt(t['max_abs_error_deg'])}°  rms {_fmt(t['rms_error_deg'])}°"
        f"  (max velocity error {_fmt(t['max_abs_velocity_error_deg_s'])}°/s; {t['source']})"
    )
    print(
        f"  torque      max {_fmt(t['max_abs_torque_Nm'])} N·m  rms {_fmt(t['rms_torque_Nm'])} N·m"
    )
    print(
        f"  overruns    {s['overruns']}   missed periods {s.get('missed_periods', '?')}"
        f"   ticks after a skip {s.get('ticks_after_skip', '?')}"
    )
    if s.get("timing"):
        print("\n".join(timing_table(s["timing"])))
    ev = ", ".join(f"{k} {v}" for k, v in sorted(s["events"].items()))
    print(f"  events      {ev or 'none'}")
    for f in s["faults"]:
        print(f"  FAULT       tick {f.get('tick')}: {f.get('text')}")
    if s["link"]:
        print(f"  link        {json.dumps(s['link'])}")


# ------------------------------------------------------------------------------ export
def export_csv(log: LogData, path: str | Path) -> int:
    """All per-tick topics joined on tick, one column per ``topic.field``; returns rows.

    Ticks missing from a topic are empty cells; raw link frames (several per tick) and
    /events are not per-tick and are left out.
    """
    per_tick = {t: a for t, a in log.topics.items() if not t.endswith("/frames")}
    all_ticks = np.unique(np.concatenate([a["tick"] for a in per_tick.values()]))
    cols: list[str] = ["tick"]
    data: list[list[Any]] = [all_ticks.tolist()]
    for topic, arr in per_tick.items():
        idx = np.searchsorted(all_ticks, arr["tick"])
        for name in arr.dtype.names or ():
            if name == "tick":
                continue
            col: list[Any] = [""] * all_ticks.shape[0]
            vals = arr[name]
            vl = [repr(v) for v in vals.tolist()] if vals.dtype.kind == "f" else vals.tolist()
            for i, v in zip(idx.tolist(), vl, strict=True):
                col[i] = v
            cols.append(f"{topic}.{name}")
            data.append(col)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        w.writerows(zip(*data, strict=True))
    return int(all_ticks.shape[0])


# ------------------------------------------------------------------------------ figures
def _signal(ctrl: np.ndarray, *names: str) -> list[str]:
    have = set(ctrl.dtype.names or ())
    return [n for n in names if n in have]


def make_figures(log: LogData, directory: str | Path, cmp_: Comparison | None = None) -> list[str]:
    """Write the standard figures (PNG, matplotlib Agg) to ``directory``; returns the paths.

    tracking.png (position and velocity error), torque.png (commanded torque and the law's
    components), internals.png (sliding variable with the ±Φ boundary layer, estimates),
    timing.png (histogram of per-stage times and lateness), overruns.png (skipped periods
    over time), compare.png (``--controller``: both command series and their difference).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    ctrl = log.topics[TOPIC_CTRL]
    smp = log.topics[TOPIC_SAMPLE]
    t = (smp["t_ns"] - smp["t_ns"][0]) * 1e-9
    ticks, e, ev, u, src = _tracking(log)
    t = t[: e.shape[0]]
    paths: list[str] = []

    def save(fig: Any, name: str) -> None:
        p = d / name
        fig.tight_layout()
        fig.savefig(p, dpi=100)
        plt.close(fig)
        paths.append(str(p))

    fig, ax = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
    ax[0].plot(t, np.degrees(e), lw=0.8)
    ax[0].set_ylabel("position error (°)")
    ax[0].set_title(f"{log.layout.law}: tracking error ({src})")
    ax[1].plot(t, np.degrees(ev), lw=0.8, color="C1")
    ax[1].set_ylabel("velocity error (°/s)")
    ax[1].set_xlabel("t (s)")
    save(fig, "tracking.png")

    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.plot(t, u[: t.shape[0]], lw=1.0, color="k", label="commanded (/hal/command)")
    comps = _signal(
        ctrl,
        "p_term",
        "i_term",
        "d_term",
        "u_fb",
        "u_ff",
        "u_pd",
        "u_m2",
        "u_sl",
        "u_ad",
        "u_h",
        "h_hat",
        "u_raw",
    )
    for name in comps:
        ax.plot(t, ctrl[name][: t.shape[0]], lw=0.7, label=name)
    if TOPIC_PLANT in log.topics and log.topics[TOPIC_PLANT].shape[0] >= t.shape[0]:
        ax.plot(
            t,
            log.topics[TOPIC_PLANT]["torque"][: t.shape[0]],
            lw=0.7,
            ls="--",
            label="applied (/sim/plant)",
        )
    ax.set_ylabel("torque (N·m)")
    ax.set_xlabel("t (s)")
    ax.legend(fontsize=7, ncol=3)
    ax.set_title("torque and its components")
    save(fig, "torque.png")

    internals = _signal(
        ctrl,
        "s",
        "s_delta",
        "phi",
        "f_hat",
        "b_inv_hat",
        "h_hat",
        "m",
        "r",
        "integral",
        "rate",
        "dw_norm",
        "y_out",
        "nodes",
        "e_dot",
    )
    if internals:
        k = len(internals)
        fig, ax = plt.subplots(k, 1, sharex=True, figsize=(9, 1.8 * k + 1), squeeze=False)
        for a, name in zip(ax[:, 0], internals, strict=True):
            a.plot(t, ctrl[name][: t.shape[0]], lw=0.8)
            if name == "s" and "phi" in internals:
                phi = ctrl["phi"][: t.shape[0]]
                a.fill_between(t, -phi, phi, color="C2", alpha=0.2, label="±Φ")
                a.legend(fontsize=7)
            a.set_ylabel(name, fontsize=8)
        ax[-1, 0].set_xlabel("t (s)")
        ax[0, 0].set_title("law internals")
        save(fig, "internals.png")

    tim = log.topics.get(TOPIC_TIMING)
    if tim is not None and tim.shape[0] > 1:
        fig, ax = plt.subplots(figsize=(9, 4.5))
        bins = np.logspace(2, 8, 121)
        for name in ("read", "compute", "write", "log", "work", "lateness"):
            v = tim[name + "_ns"][1:].astype(np.float64)
            v = v[v > 0]
            if v.size:
                ax.hist(v, bins=bins, histtype="step", label=name)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.axvline(
            logged_period_ns(log, config_of(log))
            if "config" in log.metadata.get("rtctl", {})
            else 5e5,
            color="r",
            lw=0.8,
            ls=":",
            label="period",
        )
        ax.set_xlabel("ns")
        ax.set_ylabel("ticks")
        ax.legend(fontsize=8)
        ax.set_title("loop timing (first tick excluded)")
        save(fig, "timing.png")

        fig, ax = plt.subplots(figsize=(9, 3.5))
        tt = (tim["deadline_ns"] - tim["deadline_ns"][0]) * 1e-9
        gaps = _missed(tim["tick"])
        ax.plot(tt, np.cumsum(gaps), lw=1.0, label="missed periods (cumulative)")
        ov = [e_ for e_ in log.events if e_.get("event") == "overrun"]
        if ov:
            ax.scatter(
                [int(e_["t_ns"]) * 1e-9 for e_ in ov],
                [0] * len(ov),
                marker="|",
                color="r",
                s=200,
                label="overrun reports",
            )
        ax.set_xlabel("schedule time (s)")
        ax.set_ylabel("periods")
        ax.legend(fontsize=8)
        ax.set_title("overrun timeline")
        save(fig, "overruns.png")

    if cmp_ is not None:
        tc = cmp_.ticks * logged_period_ns(log, config_of(log)) * 1e-9
        fig, ax = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
        ax[0].plot(tc, cmp_.logged_torque, lw=0.9, label=f"logged ({cmp_.logged_controller})")
        ax[0].plot(tc, cmp_.other_torque, lw=0.9, label=f"open loop ({cmp_.other_controller})")
        ax[0].set_ylabel("torque (N·m)")
        ax[0].legend(fontsize=8)
        ax[0].set_title("what the other law would have commanded on the same samples")
        ax[1].plot(tc, cmp_.other_torque - cmp_.logged_torque, lw=0.8, color="C3")
        ax[1].set_ylabel("difference (N·m)")
        ax[1].set_xlabel("t (s)")
        save(fig, "compare.png")
    return paths


# ------------------------------------------------------------------------------ CLI
def cmd_replay(args: argparse.Namespace) -> int:
    log = load(args.file)
    out: dict[str, Any] = {}
    rc = EXIT_OK
    if args.controller or args.set:
        cmp_ = compare(log, args.controller, list(args.set))
        out["comparison"] = cmp_.summary
    else:
        cmp_ = None
    if args.check:
        res = check(log)
        out["check"] = res.to_dict()
        rc = EXIT_OK if res.ok else EXIT_MISMATCH
    if args.export:
        out["export"] = {"path": args.export, "rows": export_csv(log, args.export)}
    if args.plot:
        out["figures"] = make_figures(log, args.plot, cmp_)
    st = story(log)
    if args.json:
        print(json.dumps({"story": st, **out}, default=str))
        return rc
    print_story(st)
    if cmp_ is not None:
        s = cmp_.summary
        lo, ot = s["logged"], s["other"]
        print(f"  side by side ({s['ticks']} ticks, open loop on the logged samples)")
        print("                        max |u| (N·m)   rms u (N·m)")
        print(
            f"    logged {lo['controller']:<14}{_fmt(lo['max_abs_Nm']):>12}{_fmt(lo['rms_Nm']):>14}"
        )
        print(
            f"    other  {ot['controller']:<14}{_fmt(ot['max_abs_Nm']):>12}{_fmt(ot['rms_Nm']):>14}"
        )
        print(
            f"    rms difference {_fmt(s['rms_difference_Nm'])} N·m, max "
            f"{_fmt(s['max_abs_difference_Nm'])} N·m, identical DAC codes "
            f"{s['identical_codes']}/{s['ticks']}"
        )
    if "check" in out:
        c = out["check"]
        if c["ok"]:
            print(
                f"  check       OK: {c['identical_ticks']} of {c['logged_ticks']} ticks identical "
                f"({len(c['compared_fields'])} fields: dac_code and every law output)"
            )
        else:
            d = c["first_divergence"] or {}
            print(
                f"  check       MISMATCH: {c['identical_ticks']} identical ticks, first "
                f"divergence at tick {d.get('tick')}" + (f" ({d['note']})" if d.get("note") else "")
            )
            for name, (lv, rv) in list(d.get("fields", {}).items())[:12]:
                print(f"    {name:<28} logged {lv!r:<24} replayed {rv!r}")
    if "export" in out:
        print(f"  export      {out['export']['rows']} rows -> {out['export']['path']}")
    for f in out.get("figures", []):
        print(f"  figure      {f}")
    return rc


def register(sub: Any) -> None:
    """Add ``rtctl replay`` to the CLI's subparsers."""
    from rtctl.laws.base import LAW_NAMES

    p = sub.add_parser(
        "replay",
        help="replay a log: the run's story, figures, export, deterministic re-execution",
        description=(
            "Read an rtctl MCAP log (also a truncated one) and tell the run's story. --check "
            "re-executes the logged law on the logged samples and verifies every command is "
            "identical (exit 1 on a mismatch); --controller runs another law open-loop on the "
            "same samples."
        ),
    )
    p.add_argument("file", help="the MCAP log")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--check", action="store_true", help="re-execute and verify bit for bit")
    p.add_argument("--plot", metavar="DIR", help="write the standard figures (PNG) to DIR")
    p.add_argument("--export", metavar="CSV", help="all per-tick topics joined on tick")
    p.add_argument("--controller", "-c", choices=LAW_NAMES, help="another law, open-loop")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config field for the open-loop law, e.g. law.pid.kp=20 (repeatable)",
    )
    p.set_defaults(func=cmd_replay)


__all__ = [
    "CheckResult",
    "Comparison",
    "ReplayResult",
    "arrays_of",
    "check",
    "compare",
    "config_of",
    "export_csv",
    "make_figures",
    "load",
    "load_arrays",
    "register",
    "replay",
    "story",
]
