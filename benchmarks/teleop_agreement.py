"""``python -m benchmarks.teleop_agreement [SCENARIO] [--duration S] [--realtime]
[--settle S] [--out DIR]``: does the real-time runtime track and estimate as the
offline simulator does? Issue 14's target: tracking and estimation of a ``smcspo
teleop`` run (four processes, signed UDP on loopback, the devices paced by the wall
clock) within 10 % of an offline ``smcspo simulate`` of the same scenario.

It runs :func:`smcspo.runtime.processes.teleop` and :func:`smcspo.simulate` of the
scenario for the same duration, loads both run folders with
:func:`smcspo.view.replay.load_run`, and compares them over the same window: from
``--settle`` seconds after the slave station engaged (``events.jsonl``; ``simulate``
runs engaged from 0) to the end of the teleop log's finite rows. Per joint, for each
run:

- tracking: the largest and the RMS ``|theta_s - theta_m|`` [deg];
- estimation: the RMS of ``tau_e_hat - tau_e`` [N m] (the master's estimate against
  the truth at the slave, eq. 41), and as a percentage of the window's peak
  ``|tau_e|`` where the joint is pressed (peak above 1 N m);

and the difference of the two runs' figures relative to the offline one's. A figure
is within the target when ``|teleop - simulate| <= 10 % of simulate``, or within an
absolute floor (:data:`FLOOR`) for figures too small for a ratio to mean anything
(a joint that does not move has a tracking error of sensor noise). Why the two are not
bit-identical even on a quiet machine: docs/safety.md. Writes ``DIR/agreement.json``
and prints the table; exit 0 whatever the verdict (a benchmark reports, it does not
assert).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

#: The issue's target: each figure within this fraction of the offline run's.
TARGET = 0.10
#: Absolute floors under which two figures agree whatever their ratio: tracking [deg]
#: (about five times the paper's encoder noise, 0.009 deg), torque [N m].
FLOOR = {"deg": 0.05, "Nm": 1.0}


def engaged_at(events: list[dict]) -> float | None:
    """The time [s] the slave station entered ``engaged`` first, None if it never did."""
    for e in events:
        if e.get("event") == "state" and e.get("side") == "slave" and e.get("to") == "engaged":
            return float(e["t"])
    return None


def stopped_at(events: list[dict], after: float) -> float | None:
    """The first time after ``after`` [s] that a station left ``engaged``."""
    for e in events:
        if (e.get("event") == "state" and e.get("from") == "engaged"
                and float(e["t"]) > after):
            return float(e["t"])
    return None


def window_figures(run, lo: float, hi: float) -> dict:
    """Per joint: tracking max and RMS [deg], estimation RMS [N m] and % of the peak."""
    from smcspo.paper import JOINTS

    t = run.time
    sel = (t >= lo) & (t <= hi)
    err = run.signals["theta_s_deg"][sel] - run.signals["theta_m_deg"][sel]
    tau = run.signals["tau_e_Nm"][sel]
    est = run.signals["tau_e_hat_Nm"][sel] - tau
    out = {}
    for j, name in enumerate(JOINTS):
        e, d = err[:, j], est[:, j]
        ok = np.isfinite(e) & np.isfinite(d)
        e, d, peak = e[ok], d[ok], float(np.max(np.abs(tau[ok, j]))) if ok.any() else 0.0
        out[name] = {
            "periods": int(ok.sum()),
            "max_abs_error_deg": float(np.max(np.abs(e))) if e.size else float("nan"),
            "rms_error_deg": float(np.sqrt(np.mean(e ** 2))) if e.size else float("nan"),
            "rms_tau_e_error_Nm": float(np.sqrt(np.mean(d ** 2))) if d.size else float("nan"),
            "peak_tau_e_Nm": peak,
            "rms_tau_e_error_pct": (float(100.0 * np.sqrt(np.mean(d ** 2)) / peak)
                                    if peak > 1.0 and d.size else None),
        }
    return out


def verdicts(tele: dict, sim: dict) -> dict:
    """Per joint and figure: both values, the relative difference and whether it is
    within :data:`TARGET` (or :data:`FLOOR`)."""
    res = {}
    for joint, f_t in tele.items():
        f_s = sim[joint]
        rows = {}
        for key, unit in (("max_abs_error_deg", "deg"), ("rms_error_deg", "deg"),
                          ("rms_tau_e_error_Nm", "Nm")):
            a, b = f_t[key], f_s[key]
            diff = abs(a - b)
            rel = diff / abs(b) if b else float("inf")
            rows[key] = {"teleop": a, "simulate": b, "relative": rel,
                         "within": bool(diff <= TARGET * abs(b) or diff <= FLOOR[unit])}
        res[joint] = rows
    return res


def compare(scenario: str, *, duration_s: float, out: Path, realtime: bool = False,
            settle_s: float = 1.0, progress=print) -> dict:
    """Run both (module docstring) into ``out/teleop`` and ``out/simulate``; returns
    what ``agreement.json`` holds."""
    from smcspo import simulate
    from smcspo.io import write_run
    from smcspo.runtime.processes import teleop
    from smcspo.view.replay import load_run

    out.mkdir(parents=True, exist_ok=True)
    progress(f"teleop {scenario}: {duration_s:g} s, four processes"
             f"{' on SCHED_FIFO' if realtime else ''} ...")
    timing = teleop(scenario, duration_s=duration_s, out=out / "teleop", realtime=realtime,
                    progress=lambda s: progress("  " + s))
    progress(f"simulate {scenario}: {duration_s:g} s ...")
    write_run(simulate(scenario, overrides={"duration_s": duration_s}), out / "simulate",
              figures=False)
    tele, sim = load_run(out / "teleop"), load_run(out / "simulate")
    t_eng = engaged_at(tele.events)
    report = {"scenario": scenario, "duration_s": duration_s, "realtime": realtime,
              "load_average": os.getloadavg(), "target": TARGET, "floor": FLOOR,
              "engaged_at_s": t_eng,
              "timing": {r: {k: v for k, v in d.items()
                             if k in ("periods", "period_us", "overruns", "os", "latency_us")}
                         for r, d in timing.items()}}
    if t_eng is None:
        report["verdict"] = "the slave station never engaged: nothing to compare"
        return report
    finite = np.isfinite(tele.signals["theta_s_deg"]).all(axis=1)
    hi = float(tele.time[finite][-1])
    t_stop = stopped_at(tele.events, t_eng)
    if t_stop is not None:
        hi = min(hi, t_stop)
    lo = t_eng + settle_s
    report["window_s"] = [lo, hi]
    if hi - lo < 1.0:
        report["verdict"] = (f"engaged for {hi - t_eng:.2f} s only (stopped at {t_stop}): "
                             "no window to compare")
        return report
    f_t, f_s = window_figures(tele, lo, hi), window_figures(sim, lo, hi)
    v = verdicts(f_t, f_s)
    # the runs against each other, period by period
    both = (sim.time >= lo) & (sim.time <= hi)
    report["trajectory_max_abs_diff_deg"] = {
        s: float(np.nanmax(np.abs(tele.signals[s][both] - sim.signals[s][both])))
        for s in ("theta_m_deg", "theta_s_deg")}
    report.update({"teleop": f_t, "simulate": f_s, "comparison": v,
                   "all_within": all(r["within"] for j in v.values() for r in j.values())})
    report["verdict"] = ("every figure within the target" if report["all_within"]
                         else "some figures outside the target")
    return report


def format_report(r: dict) -> str:
    lines = [f"{r['scenario']}, {r['duration_s']:g} s, SCHED_FIFO asked: {r['realtime']}; "
             f"load average {r['load_average'][0]:.1f}; slave engaged at "
             f"{r['engaged_at_s']} s"]
    if "comparison" not in r:
        return "\n".join(lines + [r["verdict"]])
    lo, hi = r["window_s"]
    lines.append(f"window {lo:.2f}-{hi:.2f} s; target: within {100 * r['target']:g} % of "
                 f"simulate (or {r['floor']['deg']} deg / {r['floor']['Nm']} N m)")
    lines.append(f"{'joint':13s} {'figure':20s} {'teleop':>10s} {'simulate':>10s} "
                 f"{'rel. diff':>9s}  within")
    for joint, rows in r["comparison"].items():
        for key, x in rows.items():
            lines.append(f"{joint:13s} {key:20s} {x['teleop']:10.4g} {x['simulate']:10.4g} "
                         f"{100 * x['relative']:8.1f}%  {'yes' if x['within'] else 'NO'}")
    d = r["trajectory_max_abs_diff_deg"]
    lines.append(f"largest difference of the runs' angles in the window: master "
                 f"{d['theta_m_deg']:.4g} deg, slave {d['theta_s_deg']:.4g} deg")
    lines.append(r["verdict"])
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.teleop_agreement",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default="paper/end-effector-contact")
    ap.add_argument("--duration", type=float, default=20.0, help="seconds to run [s]")
    ap.add_argument("--settle", type=float, default=1.0,
                    help="seconds after the slave engaged before the window starts [s]")
    ap.add_argument("--realtime", action="store_true", help="the parts on SCHED_FIFO")
    ap.add_argument("--out", type=Path, default=None, metavar="DIR",
                    help="where both runs and agreement.json go (default: a temporary folder)")
    a = ap.parse_args(argv)
    if not a.duration > a.settle + 2.0:
        ap.error(f"--duration: more than --settle + 2 s ({a.settle + 2.0:g} s)")
    out = a.out or Path(tempfile.mkdtemp(prefix="teleop-agreement-"))
    say = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    from smcspo.errors import SmcspoError

    try:
        report = compare(a.scenario, duration_s=a.duration, out=out, realtime=a.realtime,
                         settle_s=a.settle, progress=say)
    except SmcspoError as e:  # a scenario refused, a part that could not start
        print(f"teleop_agreement: {e}", file=sys.stderr)
        return 2
    (out / "agreement.json").write_text(json.dumps(report, indent=1, default=float))
    print(format_report(report))
    print(f"wrote {out / 'agreement.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
