"""``rtctl bench``: benchmarks that print distributions and ratios measured in the same run.

This machine is shared and noisy (host steal makes p99.9 swing by 10× between runs): quote
medians and ratios, repeat, and never turn these numbers into test assertions.

- ``rtctl bench loop``: lockstep closed loop with logging on (ticks/s, × real time); the
  realtime 2 kHz loop for N seconds (lateness and per-stage distributions, overruns, drops), with
  and without SCHED_FIFO + CPU pinning; the python-control peer baseline.
- ``rtctl bench batch`` (rtctl.compare): the batch simulator against python-control, and the
  per-step compute time of every law.
- ``rtctl bench steps`` (rtctl.steps): each law's achievable step on the host and on the
  simulated transputer target.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

from rtctl.config import make_config
from rtctl.stats import timing_table


def _run(cfg_dict: dict[str, Any], log: str | None) -> dict[str, Any]:
    from rtctl.run import run

    cfg = make_config(cfg_dict)
    return run(cfg, log_path=log).summary


def bench_lockstep(controller: str, repeats: int, tmp: Path) -> dict[str, Any]:
    """Lockstep thesis move with MCAP logging on, ``repeats`` times."""
    rows = []
    for i in range(repeats):
        s = _run({"controller": controller}, str(tmp / f"lockstep-{i}.mcap"))
        rows.append(s)
    tps = sorted(r["ticks_per_s"] for r in rows)
    med = tps[len(tps) // 2]
    return {
        "controller": controller,
        "runs": repeats,
        "ticks_per_s_median": med,
        "ticks_per_s_all": tps,
        "us_per_tick_median": 1e6 / med,
        "realtime_ratio_median": sorted(r["realtime_ratio"] for r in rows)[len(rows) // 2],
        "log_dropped": sum(r["log_dropped"] for r in rows),
    }


def bench_realtime(
    controller: str, seconds: float, fifo: bool, cpu: int, tmp: Path, wait: str = "sleep-spin"
) -> dict:
    """The realtime loop at the law's step for ``seconds`` (the move is extended to fit)."""
    d = {
        "controller": controller,
        "trajectory": {"duration": max(15.0, seconds)},
        "duration_s": seconds,
        "loop": {"clock": "realtime", "fifo": fifo, "cpu": cpu, "wait": wait},
    }
    s = _run(d, str(tmp / f"rt-{int(fifo)}-{wait}.mcap"))
    return {
        "fifo": fifo,
        "cpu": cpu,
        "wait": wait,
        "ticks": s["ticks"],
        "overruns": s["overruns"],
        "missed_periods": s["missed_periods"],
        "log_dropped": s["log_dropped"],
        "timing": s["timing"],
        "worst_ticks": s["worst_ticks"][:5],
        "scheduling": s.get("scheduling"),
        "max_abs_error_deg": s["max_abs_error_deg"],
    }


def bench_pycontrol(tmp: Path) -> dict[str, Any]:
    from rtctl.assembly import run_batch
    from rtctl.baselines import pycontrol_pid

    cfg = make_config({"controller": "pid"})
    run_batch(cfg)  # compile
    t0 = time.perf_counter()
    run_batch(cfg)
    batch_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    _run({"controller": "pid"}, str(tmp / "pc-loop.mcap"))
    loop_s = time.perf_counter() - t0
    pc_s, pc_err = pycontrol_pid()
    return {
        "pycontrol_s": pc_s,
        "pycontrol_max_err_deg": pc_err,
        "rtctl_batch_s": batch_s,
        "rtctl_lockstep_logged_s": loop_s,
        "batch_speedup": pc_s / batch_s,
        "lockstep_speedup": pc_s / loop_s,
    }


def cmd_bench_loop(args: argparse.Namespace) -> int:
    tmp = Path(tempfile.mkdtemp(prefix="rtctl-bench-"))
    out: dict[str, Any] = {"machine": {"cpus": os.cpu_count(), "load": os.getloadavg()}}
    out["lockstep"] = bench_lockstep(args.controller, args.repeats, tmp)
    if args.seconds > 0:
        out["realtime"] = [bench_realtime(args.controller, args.seconds, False, -1, tmp)]
        if not args.no_fifo:
            out["realtime"].append(bench_realtime(args.controller, args.seconds, True, 1, tmp))
        out["realtime"].append(
            bench_realtime(args.controller, args.seconds, False, 1, tmp, wait="spin")
        )
    if not args.no_baseline:
        out["pycontrol"] = bench_pycontrol(tmp)
    for f in tmp.glob("*.mcap"):
        f.unlink()
    tmp.rmdir()
    if args.json:
        print(json.dumps(out))
        return 0
    ls = out["lockstep"]
    print(f"machine: {out['machine']['cpus']} CPUs, load {out['machine']['load']}")
    print(
        f"lockstep + MCAP logging, {ls['controller']}, {ls['runs']} runs of the 15 s move: "
        f"median {ls['ticks_per_s_median']:.0f} ticks/s = {ls['realtime_ratio_median']:.1f}× "
        f"real time ({ls['us_per_tick_median']:.1f} µs/tick all-in), drops {ls['log_dropped']}"
    )
    for rt in out.get("realtime", []):
        sch = rt["scheduling"] or {}
        print(
            f"realtime {rt['ticks']} ticks, wait={rt['wait']} fifo={sch.get('fifo')} "
            f"cpu={sch.get('cpu')}: "
            f"overruns {rt['overruns']}, missed {rt['missed_periods']}, drops {rt['log_dropped']}"
        )
        for m in sch.get("messages", ()):
            print(f"    note: {m}")
        print("\n".join(timing_table(rt["timing"])))
        print(f"    worst ticks: {rt['worst_ticks']}")
    if "pycontrol" in out:
        pc = out["pycontrol"]
        print(
            f"python-control input_output_response, same PID loop 15 s: {pc['pycontrol_s']:.2f} s "
            f"(max err {pc['pycontrol_max_err_deg']:.3f}°); "
            f"rtctl batch {pc['rtctl_batch_s'] * 1e3:.1f} ms "
            f"({pc['batch_speedup']:.0f}× faster); rtctl lockstep loop with logging "
            f"{pc['rtctl_lockstep_logged_s']:.2f} s ({pc['lockstep_speedup']:.1f}× faster)"
        )
    return 0


def register(sub: Any) -> None:
    p = sub.add_parser("bench", help="benchmarks (distributions and same-run ratios)")
    bsub = p.add_subparsers(dest="bench_command", required=True)
    pl = bsub.add_parser("loop", help="lockstep throughput, realtime 2 kHz timing, peer baseline")
    pl.add_argument("--controller", default="pid")
    pl.add_argument("--repeats", type=int, default=3, help="lockstep runs (median reported)")
    pl.add_argument("--seconds", type=float, default=60.0, help="realtime run length; 0 skips")
    pl.add_argument("--no-fifo", action="store_true", help="skip the SCHED_FIFO + pinned run")
    pl.add_argument("--no-baseline", action="store_true", help="skip python-control")
    pl.add_argument("--json", action="store_true")
    pl.set_defaults(func=cmd_bench_loop)
    import importlib

    # modules that add their own `rtctl bench <name>`: (module, registering function)
    for mod, fn in (("rtctl.steps", "register"), ("rtctl.compare", "register_bench")):
        try:
            getattr(importlib.import_module(mod), fn)(bsub)
        except ModuleNotFoundError as err:
            if err.name != mod:
                raise
