"""``python -m benchmarks.soak [--seconds S] [--scenario NAME] [--out DIR]``: the
runtime's loop at 1 kHz on the wall clock for ``--seconds`` (600 by default: the
issue's 10-minute soak), each period one period of the whole system
(:class:`smcspo.runtime.system.System`: both stations behind their guards, signed
packets both ways, the simulated devices and their world), paced against absolute
deadlines (:func:`smcspo.runtime.loop.run_loop`, the garbage collector frozen).

Prints and writes to ``DIR/soak.json`` the period's and the work's p50, p99, p99.9
and max [us], the overruns and the deadlines skipped, the load average and what the
OS allowed (SCHED_FIFO, affinity with ``--realtime``); draws the period histogram
(log count) to ``DIR/soak-periods.png``. The scenario's operator move is repeated
(the system is restarted from its initial state, between two periods, each time the
scenario ends) so that a long soak keeps working the controllers.
tests/test_runtime_soak.py runs a bounded form on a simulated clock.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from smcspo.runtime.loop import LoopStats, MonotonicClock, realtime_setup, run_loop  # noqa: E402

PERIOD_S = 1e-3


def soak(seconds: float, *, scenario: str = "examples/free-motion", clock=None,
         work=None, realtime: bool = False) -> tuple[LoopStats, dict]:
    """Run the loop (module docstring) for ``seconds``; returns its stats and the OS
    report. ``clock`` defaults to the wall clock; ``work(k)``, if given, runs after
    each system period (the tests spend simulated time there)."""
    from smcspo.config import load_scenario
    from smcspo.runtime.system import System

    sc = load_scenario(scenario)
    system = System(sc, audit=False)  # the audit keeps every packet: not for a soak
    horizon = int(round(sc.duration_s / system.dt))
    rt = (realtime_setup(cpu=sorted(os.sched_getaffinity(0))[-1]) if realtime
          else {"sched_fifo": False, "notes": ["not asked for"]})
    n = int(round(seconds / PERIOD_S))
    count = [0]

    def step(now: float) -> bool:
        if system.k >= horizon:
            system.restart()
        system.period()
        if work is not None:
            work(count[0])
        count[0] += 1
        return False

    stats = run_loop(step, PERIOD_S, clock or MonotonicClock(), n)
    return stats, rt


def histogram_figure(stats: LoopStats, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = stats.period_s[1:stats.n] * 1e6
    fig, ax = plt.subplots(figsize=(7, 3.5))
    hi = max(2000.0, float(np.percentile(p, 99.9)) * 1.1) if p.size else 2000.0
    ax.hist(np.clip(p, 0, hi), bins=200, range=(0, hi), log=True, color="tab:blue")
    ax.axvline(1000, color="k", lw=0.8, ls="--", label="1 ms")
    ax.axvline(1200, color="tab:red", lw=0.8, ls=":", label="1 ms + 200 us")
    ax.set_xlabel("period [us] (longer ones in the last bin)")
    ax.set_ylabel("periods")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.soak",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=600.0)
    ap.add_argument("--scenario", default="examples/free-motion")
    ap.add_argument("--out", type=Path, default=Path("soak-out"), metavar="DIR")
    ap.add_argument("--realtime", action="store_true", help="ask for SCHED_FIFO")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()
    stats, rt = soak(a.seconds, scenario=a.scenario, realtime=a.realtime)
    s = stats.summary(PERIOD_S)
    over = s["overruns"] / max(s["periods"], 1)
    s.update({"seconds": a.seconds, "overrun_share": over, "os": rt,
              "load_before": load, "load_after": os.getloadavg(), "cpus": os.cpu_count()})
    (a.out / "soak.json").write_text(json.dumps(s, indent=1))
    p, w = s.get("period_us", {}), s.get("work_us", {})
    title = (f"{a.seconds:g} s at 1 kHz: period p50 {p.get('p50', 0):.0f}, p99 "
             f"{p.get('p99', 0):.0f}, p99.9 {p.get('p99.9', 0):.0f}, max "
             f"{p.get('max', 0):.0f} us;\n"
             f"overruns {s['overruns']} ({100 * over:.2f} %); load {load[0]:.1f} on "
             f"{os.cpu_count()} CPUs; SCHED_FIFO {'yes' if rt.get('sched_fifo') else 'no'}")
    histogram_figure(stats, a.out / "soak-periods.png", title)
    print(title)
    print(f"work p50 {w.get('p50', 0):.0f} us, p99 {w.get('p99', 0):.0f} us, max "
          f"{w.get('max', 0):.0f} us; deadlines skipped {s['skipped_deadlines']}")
    print(f"wrote {a.out}/soak.json, {a.out}/soak-periods.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
