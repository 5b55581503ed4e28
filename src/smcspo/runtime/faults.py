"""Fault campaigns in simulated time: each fault kind injected at many random times
into the whole system (:class:`smcspo.runtime.system.System`), measured.

Each injection starts from a snapshot of one fault-free run at its time, so that a
campaign of ``n`` injections costs one run plus ``n`` short ones. Measured per
injection: the state each station ended in; the time from the injection to the
protective stop that holds the slave (the slave station's, or, when the slave station
itself is killed, its device's own safe state) and to the master's; the largest slave
motion after that stop; the packets the slave accepted that the master had not sealed
(always 0 if the wire is sound).

``python -m smcspo.runtime.faults [--n N] [--seed S] [--kinds K,...]`` prints the table
(docs/safety.md holds its output).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from smcspo.runtime.safety import STATE_NAMES, STOPPED
from smcspo.runtime.system import FAULTS, Injection, System
from smcspo.units import DEG

#: The campaign's scenario: the free-motion example with the operator moving link 2
#: and the end effector 15 deg in 0.3 s and back (up to 94 deg/s), so that faults hit
#: a moving slave.
CAMPAIGN_OVERRIDES = {
    "duration_s": 1.0,
    "operator.moves": [
        {"joint": "link2", "times_s": [0.0, 0.3, 0.6], "angles_deg": [0.0, 15.0, 0.0]},
        {"joint": "end_effector", "times_s": [0.0, 0.3, 0.6], "angles_deg": [0.0, 15.0, 0.0]},
    ],
}
#: Injection times are drawn in this window [s] (the operator is moving).
WINDOW = (0.03, 0.55)
#: After the stop, the slave is watched this long for motion [s].
HOLD_S = 0.03


def campaign_system(scenario="examples/free-motion") -> System:
    """The system campaigns run on."""
    from smcspo.config import load_scenario

    return System(load_scenario(scenario, overrides=CAMPAIGN_OVERRIDES)
                  if isinstance(scenario, str) else scenario)


def draw_argument(kind: str, rng, watchdog_s: float) -> float:
    """A random argument for the kinds that take one [s]: bursts and delay steps from
    a tenth of the watchdog time to five times it (both sides of it), clock steps of
    1.5 to 50 watchdog times either way."""
    if kind in ("loss-burst", "delay-step"):
        return float(rng.uniform(0.1, 5.0) * watchdog_s)
    if kind == "clock-step":
        return float(rng.choice([-1.0, 1.0]) * rng.uniform(1.5, 50.0) * watchdog_s)
    return 0.0


def run_campaign(system: System, kind: str, n: int, seed: int = 0) -> list[dict]:
    """``n`` injections of ``kind`` at random times in :data:`WINDOW`; one row each."""
    rng = np.random.default_rng([seed, FAULTS.index(kind)])
    lim = system.limits
    dt = system.dt
    times = np.sort(rng.uniform(*WINDOW, n))
    args = [draw_argument(kind, rng, lim.watchdog_s) for _ in range(n)]
    system.restart()
    snaps = []
    for t in times:
        system.run_until(t)
        snaps.append(system.snapshot())
    rows = []
    for t, arg, snap in zip(times, args, snaps):
        system.restore(snap)
        system.inject(Injection(kind, float(t), arg))
        k_inj = system.k
        k_end = k_inj + int(np.ceil((lim.watchdog_s + 3 * dt + HOLD_S) / dt))
        while system.k < k_end:
            system.period()
            if kind in ("loss-burst", "delay-step") and system.k == k_end and \
                    system.sguard.state != STOPPED:
                break
        g, m = system.sguard, system.mguard
        if kind == "kill-slave":
            t_stop = system.device_safe_at
        else:
            t_stop = g.stopped_at - system.clock_offset if g.state == STOPPED else np.nan
        t_master = m.stopped_at if m.state == STOPPED else np.nan
        motion = np.nan
        if np.isfinite(t_stop):
            k_stop = int(round(t_stop / dt))
            th = system.log[k_stop:, 1]
            motion = float(np.abs(th - th[0]).max() / DEG)
        rows.append({
            "kind": kind, "arg_s": arg, "t_s": float(t),
            "master": STATE_NAMES[m.state] if system.alive["master"] else "killed",
            "slave": STATE_NAMES[g.state] if system.alive["slave"] else "killed",
            "stop_s": float(t_stop - t), "master_stop_s": float(t_master - t),
            "motion_after_stop_deg": motion,
            "unauthenticated_applied": system.unauthenticated_applied,
            "stop_reason": g.stop_reason,
        })
    return rows


def expect_stop(row: dict, watchdog_s: float, dt: float) -> bool | None:
    """Whether the injection must end in a stop: always, except a loss burst or delay
    step within the watchdog time (None: within two periods of it, either is right)."""
    if row["kind"] not in ("loss-burst", "delay-step"):
        return True
    a = row["arg_s"]
    if a > watchdog_s + 2 * dt:
        return True
    if a < watchdog_s - 2 * dt:
        return False
    return None


def stop_counts(rows: list[dict], watchdog_s: float, dt: float) -> dict[str, int]:
    """How the injections' outcomes meet :func:`expect_stop`: ``required`` (must stop)
    and ``seen`` of those, ``missed`` (required, not seen: a watchdog miss),
    ``unrequired`` (must ride through) and ``spurious`` of those (a stop), and the
    ``band`` within two periods of the watchdog time, ``band_stopped`` of those."""
    c = dict.fromkeys(("required", "seen", "missed", "unrequired", "spurious", "band",
                       "band_stopped"), 0)
    for r in rows:
        must, stopped = expect_stop(r, watchdog_s, dt), bool(np.isfinite(r["stop_s"]))
        key = {True: ("required", "seen"), False: ("unrequired", "spurious"),
               None: ("band", "band_stopped")}[must]
        c[key[0]] += 1
        c[key[1]] += stopped
    c["missed"] = c["required"] - c["seen"]
    return c


def table(rows_by_kind: dict[str, list[dict]], watchdog_s: float, dt: float) -> str:
    """The campaign as a Markdown table, one row per fault kind. "Within watchdog + 2
    periods" is over the injections that must stop and those that stopped, a missed
    stop counting as not within."""
    head = ("| fault | injections | ended in (slave) | stops required / seen | ride-throughs "
            "required / stopped anyway | either (±2 periods of the watchdog) / stopped "
            "| time to stop max [ms] | within watchdog + 2 periods | slave motion after "
            "stop max [deg] | master stop max [ms] | unauthenticated applied |\n"
            "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|\n")
    lines = []
    bound = watchdog_s + 2 * dt
    for kind, rows in rows_by_kind.items():
        ends: dict[str, int] = {}
        for r in rows:
            ends[r["slave"]] = ends.get(r["slave"], 0) + 1
        c = stop_counts(rows, watchdog_s, dt)
        stops = [r for r in rows if np.isfinite(r["stop_s"])]
        judged = [r for r in rows
                  if expect_stop(r, watchdog_s, dt) or np.isfinite(r["stop_s"])]
        ts = np.array([r["stop_s"] for r in stops]) if stops else np.array([np.nan])
        within = (float(np.mean([bool(r["stop_s"] <= bound + 1e-9) for r in judged])) * 100
                  if judged else float("nan"))
        mo = max((r["motion_after_stop_deg"] for r in stops), default=float("nan"))
        ms = [r["master_stop_s"] for r in rows if np.isfinite(r["master_stop_s"])]
        dash = "—"
        lines.append(
            f"| {kind} | {len(rows)} | "
            + ", ".join(f"{k} {v}" for k, v in sorted(ends.items()))
            + f" | {c['required']} / {c['seen']} | "
              + (f"{c['unrequired']} / {c['spurious']}" if c["unrequired"] else dash) + " | "
              + (f"{c['band']} / {c['band_stopped']}" if c["band"] else dash)
            + f" | {np.nanmax(ts) * 1e3:.1f} | {within:.0f} % | "
              f"{mo:.4f} | {f'{max(ms) * 1e3:.1f}' if ms else dash} | "
              f"{sum(r['unauthenticated_applied'] for r in rows)} |")
    return head + "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m smcspo.runtime.faults", description=__doc__)
    ap.add_argument("--n", type=int, default=100, help="injections per fault kind")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--kinds", default=",".join(FAULTS))
    a = ap.parse_args(argv)
    s = campaign_system()
    rows = {k: run_campaign(s, k, a.n, a.seed) for k in a.kinds.split(",")}
    print(table(rows, s.limits.watchdog_s, s.dt))
    return 0


if __name__ == "__main__":
    sys.exit(main())
