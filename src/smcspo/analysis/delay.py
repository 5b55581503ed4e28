"""``delay_max_s``: the largest one-way delay at which a scenario stays stable in contact,
found by bisection with simulated runs (issue 13).

A run is the press of :func:`smcspo.analysis.stability_sim.press_scenario`: the joint
starts just short of its object, the operator's intention moves past it and is then
held, ideal sensors, the hydraulic slave on fixed RK4 steps; the scenario's
``[channel]`` (loss, jitter, passivity; :mod:`smcspo.config.channel`) with its
symmetric ``channel.delay_s`` set to the delay tried (per-direction delays are refused:
they would override it). The run is **stable** (:func:`contact_verdict`) when its summary
(:mod:`smcspo.analysis.summary`) shows no divergence, neither device pressed into an end
stop, no limit cycle in the final window with the operator still, and the joint still
in contact with its object at the end (a press that let go is not a contact survived).

Delays are realised in whole control periods, so the search runs on periods. Stability
need not be monotone in the delay (on the hydraulic slave without passivity, the press
of paper/link2-contact with 10 % loss is unstable at 150 ms and stable again from 250 to
429 ms), so a bare bisection could step over an unstable band. The search first scans a
grid (every ``scan_s``, from 0 up) for the first delay found unstable, then bisects
between it and the grid point before: ``delay_max_s`` is the largest delay found stable
below which every delay tried was stable, and ``unstable_s`` the smallest found unstable,
at most ``resolution_s`` apart. An unstable band narrower than ``scan_s`` can still be
missed.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from smcspo.errors import ScenarioError
from smcspo.paper import JOINTS

#: The press runs' length [s]: the press ends at 2.2 s, and the summary judges a limit
#: cycle over the final 3 s with the operator still.
DURATION_S = 8.0
#: The least object stiffness of a *hard* contact [N m/rad] (issue 13), which
#: ``delay_max_s`` of ``smcspo compare`` is measured on.
HARD_CONTACT_NM_PER_RAD = 5.0e4
#: Search defaults [s]: the largest delay tried, the scan's step and the bracket's width.
MAX_DELAY_S = 0.5
SCAN_S = 0.05
RESOLUTION_S = 0.005


def _boundary(hi: int, resolution: int, scan: int | None):
    """The search of :func:`bisect_periods` as a generator: it yields the number of
    periods to try next, is sent back whether that delay was stable, and returns
    ``(largest found stable, smallest found unstable)``. One algorithm for the serial
    search (:func:`bisect_periods`) and the batched one (:func:`bisect_batch`)."""
    if not (yield 0):
        return None, 0
    a, b = 0, hi
    if scan:
        for n in list(range(scan, hi, scan)) + [hi]:
            if not (yield n):
                b = n
                break
            a = n
        else:
            return hi, None
    elif (yield hi):
        return hi, None
    while b - a > max(resolution, 1):
        m = (a + b) // 2
        a, b = (m, b) if (yield m) else (a, m)
    return a, b


def bisect_periods(stable: Callable[[int], bool], hi: int, resolution: int = 1,
                   scan: int | None = None) -> tuple[int | None, int | None]:
    """The boundary of ``stable(n)`` on ``0 <= n <= hi`` periods: ``(largest n found
    stable, smallest found unstable)``, at most ``resolution`` apart; ``(None, 0)`` if 0
    is unstable, ``(hi, None)`` if every ``n`` tried up to ``hi`` is stable. With
    ``scan``, the grid ``0, scan, 2 scan, ..., hi`` is tried first, from 0 up, and the
    bisection made between the first unstable point and the one before; without, a
    bisection on ``[0, hi]``."""
    search = _boundary(hi, resolution, scan)
    try:
        n = next(search)
        while True:
            n = search.send(bool(stable(n)))
    except StopIteration as done:
        return done.value


def bisect_batch(keys, stable_many: Callable[[list[tuple[Any, int]]],
                                             Mapping[tuple[Any, int], bool]],
                 hi: int, resolution: int = 1, scan: int | None = None,
                 grid: tuple[int, ...] = ()) -> dict[Any, tuple[int | None, int | None]]:
    """:func:`bisect_periods` for several searches at once, by rounds: each round asks
    ``stable_many`` for every search's next delay together (``[(key, n), ...]`` ->
    ``{(key, n): stable}``), so that a pool of workers runs them side by side. ``grid``:
    delays [periods] tried for every search in the first round (e.g. the scan's whole
    grid, which a figure wants anyway); a delay already tried is not run again. Each
    search's result is the one :func:`bisect_periods` gives with the same verdicts."""
    known: dict[tuple[Any, int], bool] = {}
    if grid:
        known.update(stable_many([(k, n) for k in keys for n in grid]))
    searches = {k: _boundary(hi, resolution, scan) for k in keys}
    want = {k: next(g) for k, g in searches.items()}
    out: dict[Any, tuple[int | None, int | None]] = {}
    while want:
        missing = [(k, n) for k, n in want.items() if (k, n) not in known]
        if missing:
            known.update(stable_many(missing))
        nxt = {}
        for k, n in want.items():
            try:
                nxt[k] = searches[k].send(bool(known[(k, n)]))
            except StopIteration as done:
                out[k] = done.value
        want = nxt
    return out


def contact_verdict(result, joint: str | None = None) -> tuple[bool, str]:
    """``(stable, why)`` of a run from its summary: diverged, an end stop, a limit
    cycle, ``joint``'s contact lost, else stable (:func:`summary_verdict`)."""
    s = result.summary()
    if s["diverged"]:
        return False, str(result.divergence)
    return summary_verdict(s, joint)


#: A press holds its contact when the pressed joint was in contact within this long of
#: the run's end [s] (its last period in contact; ``last_contact_s``).
HELD_WITHIN_S = 0.01


def summary_verdict(s: Mapping[str, Any], pressed: str | None = None) -> tuple[bool, str]:
    """``(stable, why)`` from a run's summary (``Result.summary()`` or
    :func:`smcspo.sim.engine.simulate_summary`'s, the same dict): diverged, an end stop,
    a limit cycle, else stable. With ``pressed`` (the joint pressed), a run whose slave
    let go of its object before the end (``last_contact_s`` more than
    :data:`HELD_WITHIN_S` before it, or no contact at all) is not stable either: a
    delay survived off the object is not a delay survived in contact (TDPA's position
    drift can take the slave off it, :mod:`smcspo.sim.channel`)."""
    if s["diverged"]:
        from smcspo.sim.engine import Divergence

        return False, str(Divergence(**s["divergence"]))
    for joint in JOINTS:
        for key, who in (("end_stop_s", "slave"), ("master_end_stop_s", "master")):
            if s[joint][key]:
                return False, f"{joint}: the {who} pressed into an end stop"
    for joint in JOINTS:
        if s[joint]["limit_cycle"]:
            return False, (f"{joint}: limit cycle of {s[joint]['final_pp_deg']:.3g} deg at "
                           f"{s[joint]['final_hz']:.3g} Hz")
    if pressed is not None:
        last = s[pressed]["last_contact_s"]
        end = s["simulated_s"] - 1.0 / s["control_rate_hz"]  # the last period's start
        if last is None:
            return False, f"{pressed}: never touched its object"
        if end - last > HELD_WITHIN_S:
            return False, f"{pressed}: contact lost at {last:.3g} s, not held to the end"
    return True, "settled"


#: The metrics of a press run kept by :func:`press_run` (of the joint pressed).
PRESS_METRICS = ("max_abs_error_deg", "rms_tau_e_error_contact_pct",
                 "transparency_rms_error_pct")


def press_run(raw: Mapping[str, Any], source: str, base_dir: str | None,
              overrides: Mapping[str, Any], joint: str) -> dict[str, Any]:
    """One press run on a worker (a picklable function of the scenario's merged raw
    dict, like :func:`smcspo.sweep.worker.run_one`): ``stable`` and ``why``
    (:func:`summary_verdict`) and ``joint``'s :data:`PRESS_METRICS`, from the run's
    summary without a log (:func:`smcspo.sim.engine.simulate_summary`)."""
    from smcspo.config import validate_raw
    from smcspo.sim.engine import simulate_summary

    s = simulate_summary(validate_raw(raw, file=source, base_dir=base_dir,
                                      overrides=overrides))
    ok, why = summary_verdict(s, joint)
    row: dict[str, Any] = {"stable": ok, "why": why}
    for k in PRESS_METRICS:
        v = s[joint].get(k)
        row[k] = math.nan if v is None else float(v)
    return row


@dataclass(frozen=True)
class DelayRun:
    """One run of the bisection: the one-way delay [s], the verdict and why."""

    delay_s: float
    stable: bool
    why: str


@dataclass(frozen=True)
class DelayMargin:
    """The result of :func:`delay_margin`: ``delay_max_s`` (None: unstable with no
    delay), ``unstable_s`` (the smallest delay found unstable; None: stable up to
    ``max_delay_s``), and the runs made, in order."""

    scenario: str
    joint: str
    delay_max_s: float | None
    unstable_s: float | None
    max_delay_s: float
    runs: tuple[DelayRun, ...] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "joint": self.joint,
                "delay_max_s": self.delay_max_s, "unstable_s": self.unstable_s,
                "max_delay_s": self.max_delay_s,
                "runs": [vars(r) for r in self.runs]}

    def __str__(self) -> str:
        if self.delay_max_s is None:
            return f"{self.scenario}, {self.joint}: unstable with no delay"
        if self.unstable_s is None:
            return (f"{self.scenario}, {self.joint}: stable up to the largest delay tried, "
                    f"{1e3 * self.max_delay_s:g} ms one way")
        return (f"{self.scenario}, {self.joint}: delay_max_s = {self.delay_max_s:.4g} s "
                f"(stable at {1e3 * self.delay_max_s:g} ms, unstable at "
                f"{1e3 * self.unstable_s:g} ms one way)")


def delay_margin(scenario, joint: str, *, overrides: Mapping[str, Any] | None = None,
                 max_delay_s: float = MAX_DELAY_S, resolution_s: float = RESOLUTION_S,
                 scan_s: float = SCAN_S, duration_s: float = DURATION_S,
                 progress: Callable[[str], None] | None = None) -> DelayMargin:
    """The largest one-way delay at which ``joint``'s press in ``scenario`` (a
    :class:`~smcspo.config.Scenario`, file or built-in name, with ``overrides``) stays
    stable (module docstring), to ``resolution_s``, up to ``max_delay_s``, scanning every
    ``scan_s`` first (0: a bare bisection). ``progress`` is told of each run's verdict."""
    from smcspo.analysis.stability_sim import press_scenario
    from smcspo.sim.engine import simulate

    if not (isinstance(scan_s, (int, float)) and math.isfinite(scan_s) and scan_s >= 0):
        raise ScenarioError("<--scan>", "scan_s", f"must be a finite number >= 0, got {scan_s!r}")
    for key, value in (("max_delay_s", max_delay_s), ("resolution_s", resolution_s)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ScenarioError(f"<--{key.replace('_', '-')}>", key,
                                f"must be a finite number > 0, got {value!r}")
    sc, _ = press_scenario(scenario, joint, overrides=overrides, duration_s=duration_s)
    if sc.channel is not None:
        for d in ("to_slave", "to_master"):
            if getattr(sc.channel, d).delay_s is not None:
                raise ScenarioError(sc.source_file, f"channel.{d}.delay_s",
                                    "the delay margin sets channel.delay_s for both "
                                    "directions; remove the per-direction delay")
    dt = sc.dt_s
    hi = int(math.floor(max_delay_s / dt + 1e-9))
    runs: list[DelayRun] = []

    def stable(n: int) -> bool:
        raw = copy.deepcopy(sc.raw)
        delay = round(n * dt, 12)  # n periods, without the product's last-digit noise
        raw.setdefault("channel", {})["delay_s"] = delay
        from smcspo.config import validate_raw

        res = simulate(validate_raw(raw, file=sc.source_file))
        ok, why = contact_verdict(res, joint)
        runs.append(DelayRun(delay, ok, why))
        if progress is not None:
            progress(f"  {1e3 * delay:7.1f} ms: {'stable' if ok else 'unstable'} ({why})")
        return ok

    scan = int(round(scan_s / dt))
    a, b = bisect_periods(stable, hi, max(1, int(round(resolution_s / dt))), scan or None)
    return DelayMargin(sc.name, joint, None if a is None else round(a * dt, 12),
                       None if b is None else round(b * dt, 12), round(hi * dt, 12), tuple(runs))


def add_cli(subparsers) -> None:
    """``smcspo delay-margin SCENARIO --joint J``."""
    from smcspo.config.cli import add_set_option

    p = subparsers.add_parser(
        "delay-margin", help="largest one-way delay that a scenario survives in contact",
        description="Bisect the one-way channel delay (channel.delay_s, both directions) "
                    "for the largest at which the joint's press on its object stays stable "
                    "(no divergence, no end stop, no limit cycle, the contact held to the end; "
                    "smcspo.analysis.delay). "
                    "The scenario's [channel] (loss, jitter, passivity) is kept.")
    p.add_argument("scenario", help="scenario file or built-in name")
    p.add_argument("--joint", required=True, choices=JOINTS, help="the joint pressed")
    add_set_option(p)
    p.add_argument("--max-delay", type=float, default=MAX_DELAY_S, dest="max_delay_s",
                   help=f"largest one-way delay tried [s] (default {MAX_DELAY_S:g})")
    p.add_argument("--resolution", type=float, default=RESOLUTION_S, dest="resolution_s",
                   help=f"width of the bracket [s] (default {RESOLUTION_S:g})")
    p.add_argument("--scan", type=float, default=SCAN_S, dest="scan_s",
                   help=f"step of the scan before the bisection [s] (default {SCAN_S:g}; "
                        "0: bisection only)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(handler=_main)


def _main(args) -> int:
    import json

    from smcspo.config.cli import parse_sets

    m = delay_margin(args.scenario, args.joint, overrides=parse_sets(args.set),
                     max_delay_s=args.max_delay_s, resolution_s=args.resolution_s,
                     scan_s=args.scan_s,
                     progress=None if args.json else print)
    print(json.dumps(m.to_dict(), indent=2) if args.json else m)
    return 0
