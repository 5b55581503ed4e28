"""Runs side by side in lanes (smcspo.sim.lanes): each run's summary is its
single-run summary bit for bit, diverged runs included, and what lanes do not cover is
named."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smcspo.config import load_scenario
from smcspo.sim.compile import compile_mismatched, compile_scenario
from smcspo.sim.engine import simulate_summary
from smcspo.sim.lanes import LP, batch_key, lanes_refusal, simulate_summaries


@pytest.fixture
def batches(monkeypatch):
    """The sizes of the batches that ran in lanes (so that a test whose runs fell back
    to one by one fails)."""
    import smcspo.sim.lanes as lanes_mod

    sizes = []
    real = lanes_mod._summaries_in_lanes

    def counted(scs, cs, still):
        sizes.append(len(cs))
        return real(scs, cs, still)

    monkeypatch.setattr(lanes_mod, "_summaries_in_lanes", counted)
    return sizes


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, prefix + k + "."))
        else:
            out[prefix + k] = v
    return out


def _same(a, b):
    """Every entry equal (NaN equal to NaN), the kernel's wall time aside."""
    fa, fb = _flat(a), _flat(b)
    assert fa.keys() == fb.keys()
    for k, v in fb.items():
        if k.endswith("wall_time_s"):
            continue
        w = fa[k]
        if isinstance(v, float) and math.isnan(v):
            assert isinstance(w, float) and math.isnan(w), k
        else:
            assert w == v, (k, w, v)


def _batch(name, draws, duration, seed=0, extra=None):
    rng = np.random.default_rng(seed)
    base_ov = {"duration_s": duration, **(extra or {})}
    base = compile_scenario(load_scenario(name, overrides=base_ov))
    scs, cs = [], []
    for _ in range(draws):
        ov = dict(base_ov)
        ov["mismatch.slave_inertia"] = float(rng.uniform(0.8, 1.25))
        ov["mismatch.slave_damping"] = float(rng.uniform(0.8, 1.25))
        sc = load_scenario(name, overrides=ov)
        scs.append(sc)
        cs.append(compile_mismatched(base, sc))
    return scs, cs


@pytest.mark.parametrize("name, duration", [
    ("paper/end-effector", 4.0),          # free motion, both devices' end stops far
    ("paper/end-effector-contact", 30.0),  # contact: slaves in RK4 lane by lane
])
def test_lanes_equal_single_runs(name, duration, batches):
    scs, cs = _batch(name, 5, duration)
    assert lanes_refusal(cs[0]) is None
    assert len({batch_key(c) for c in cs}) == 1
    lanes = simulate_summaries(scs, cs)
    assert batches == [5]
    for sc, c, got in zip(scs, cs, lanes):
        _same(got, simulate_summary(sc, compiled=c))
    if "contact" in name:
        assert all(s["end_effector"]["contact_s"] > 1.0 for s in lanes)


def test_lanes_with_their_own_gains_and_a_full_batch(batches):
    """Every run its own gains (the compile of each in full) and the master near its
    end stops: a batch of LP runs, each its single run."""
    rng = np.random.default_rng(3)
    scs = [load_scenario("paper/link2", overrides={
        "duration_s": 2.0,
        "controller.K": [8.0, float(rng.uniform(10.0, 60.0)), 13.0],
        "observer.slave.eps0_deg": float(rng.uniform(0.5, 2.0)),
        "impedance.damping": [200.0, float(rng.uniform(300.0, 600.0)), 200.0],
        "mismatch.slave_inertia": float(rng.uniform(0.8, 1.25)),
    }) for _ in range(LP)]
    cs = [compile_scenario(sc) for sc in scs]
    base = cs[0]
    cs = [c._replace(world=c.world._replace(knot_t=base.world.knot_t, knot_q=base.world.knot_q,
                                            knot_n=base.world.knot_n,
                                            knot_kind=base.world.knot_kind,
                                            obstacles=base.world.obstacles,
                                            noise=base.world.noise)) for c in cs]
    for sc, c, got in zip(scs, cs, simulate_summaries(scs, cs)):
        _same(got, simulate_summary(sc, compiled=c))
    assert batches == [LP]


def test_masters_at_their_end_stops_step_lane_by_lane(batches):
    """Masters pressed against an end stop (the end effector's put at 40 deg, which the
    operator's motion to 81 deg passes): their RK4 steps, lane by lane, are the single
    runs' (and some runs' stop is further, so lanes differ in which step they take)."""
    scs, cs = _batch("paper/end-effector", 4, 20.0)
    for i, c in enumerate(cs):
        P = c.world.P.copy()
        P["stop_hi_m"][2] = np.deg2rad(40.0 + 30.0 * (i % 2))
        cs[i] = c._replace(world=c.world._replace(P=P))
    lanes = simulate_summaries(scs, cs)
    assert batches == [4]
    for sc, c, got in zip(scs, cs, lanes):
        want = simulate_summary(sc, compiled=c)
        _same(got, want)
        assert want["end_effector"]["max_abs_theta_m_deg"] < 72.0  # held by the stop


def test_a_diverged_run_is_reported_as_alone(batches):
    """A run that leaves its bounds (here a rate bound of 0.05 rad/s on its end effector,
    which the motion exceeds after a few seconds) beside runs that do not: its
    divergence report and summary are its single run's."""
    scs, cs = _batch("paper/end-effector", 4, 4.0)
    P = cs[1].world.P.copy()
    P["om_max"][2] = 0.05
    cs[1] = cs[1]._replace(world=cs[1].world._replace(P=P))
    lanes = simulate_summaries(scs, cs)
    assert batches == [4]
    single = [simulate_summary(sc, compiled=c) for sc, c in zip(scs, cs)]
    assert single[1]["divergence"] is not None
    assert all(s["divergence"] is None for i, s in enumerate(single) if i != 1)
    for got, want in zip(lanes, single):
        _same(got, want)


def test_lane_arrays_start_on_a_cache_line():
    """Every row of ``A`` and of ``ring`` starts on a 32-byte boundary (a four-lane
    load never straddles two cache lines), whatever address NumPy's allocator gives."""
    from smcspo.analysis.summary import Metrics
    from smcspo.sim.lanes import ALIGN, ROW, lane_arrays

    scs, cs = _batch("paper/end-effector", 5, 1.0)
    for _ in range(8):
        A, ring, _ = lane_arrays(cs, [Metrics(sc) for sc in scs])
        assert A.ctypes.data % ALIGN == 0 and ring.ctypes.data % ALIGN == 0
        assert (ROW * A.itemsize) % 32 == 0 and A.flags.c_contiguous and ring.flags.c_contiguous


def test_the_loops_lanes_past_the_runs_copy_the_first_run():
    """A batch's phases loop over whole passes of the vectorized body (VEC lanes): the
    lanes past the runs up to there hold the first run's numbers, so that they compute
    finite values, and the lanes past the loop are untouched zeros."""
    from smcspo.analysis.summary import Metrics
    from smcspo.sim.lanes import N_A, VEC, lane_arrays, loop_lanes
    from smcspo.world.params import N_JOINTS

    assert [loop_lanes(n) for n in (1, VEC - 1, VEC, VEC + 1, LP)] == [VEC, VEC, VEC, LP, LP]
    assert LP % VEC == 0
    scs, cs = _batch("paper/end-effector", 5, 1.0)
    A, _, _ = lane_arrays(cs, [Metrics(sc) for sc in scs])
    A = A.reshape(N_A, N_JOINTS, LP)
    assert not np.array_equal(A[:, :, 0], A[:, :, 1])  # the runs' own numbers differ
    for r in range(5, VEC):
        assert np.array_equal(A[:, :, r], A[:, :, 0])
    assert not A[:, :, VEC:].any()


@pytest.mark.parametrize("name, overrides, reason", [
    ("paper/end-effector", {"channel.delay_s": 0.005}, "channel"),
    ("paper/end-effector", {"controller.kind": "pid", "controller.pid.bandwidth": 10.0},
     "PID"),
])
def test_what_lanes_do_not_cover_is_named(name, overrides, reason):
    c = compile_scenario(load_scenario(name, overrides={"duration_s": 0.01, **overrides}))
    assert reason in lanes_refusal(c)


def test_runs_are_grouped_by_what_they_share(batches):
    """Runs of two durations, a PID run (not covered) and 20 runs of one world: the
    groups split evenly into batches of at most LP, a group below MIN_LANES and the PID
    run one by one; every summary in its place and its single run's."""
    from smcspo.sim.lanes import MIN_LANES

    scs, cs = _batch("paper/end-effector", 20, 0.5)
    short, short_c = _batch("paper/end-effector", MIN_LANES - 1, 0.3, seed=1)
    pid = load_scenario("paper/end-effector", overrides={
        "duration_s": 0.5, "controller.kind": "pid", "controller.pid.bandwidth": 10.0})
    order = [0, 1, 20, 2, 21, 3, 22] + list(range(4, 20))
    all_sc = scs + short + [pid]
    all_c = cs + short_c + [compile_scenario(pid)]
    order.insert(5, len(all_sc) - 1)
    got = simulate_summaries([all_sc[i] for i in order], [all_c[i] for i in order])
    assert sorted(batches) == [10, 10]
    for i, g in zip(order, got):
        _same(g, simulate_summary(all_sc[i], compiled=all_c[i]))


def test_the_hydraulic_slave_is_not_covered():
    c = compile_scenario(load_scenario("paper/end-effector", overrides={
        "duration_s": 0.01, "slave.model": "hydraulic", "mismatch.slave_inertia": 1.0,
        "mismatch.slave_damping": 1.0}))
    assert "hydraulic" in lanes_refusal(c)


@pytest.mark.parametrize("field, low, high", [
    ("mismatch.slave_inertia", 0.8, 1.25),  # each run compiled from the first
    ("impedance.inertia", 1.5, 2.5),        # each run compiled in full
])
def test_sweep_workers_run_lanes(batches, field, low, high):
    """A worker's chunk of a sweep goes through the lanes (LP + 3 runs: two batches), also
    when each run is compiled in full (the same noise draws made one array), and its
    rows are the single runs' rows."""
    from smcspo.sweep import Sweep
    from smcspo.sweep.worker import metric_columns, run_chunk

    sw = Sweep({"base": "paper/end-effector", "seed": 0, "runs": LP + 3,
                "set": {"duration_s": 2.0},
                "vary": {field: {"dist": "uniform", "low": low, "high": high}}}, workers=1)
    items = list(sw.spec.iter_runs())
    from pathlib import Path

    rows = run_chunk(sw.base.raw, sw.base.source_file,
                     str(Path(sw.base.source_file).parent), dict(sw.spec.fixed), items)
    assert sorted(batches) == [(LP + 3) // 2, (LP + 4) // 2]
    for row, (_, values) in zip(rows, items):
        want = metric_columns(simulate_summary("paper/end-effector", overrides={
            "duration_s": 2.0, **values}))
        for k, v in want.items():
            assert row[k] == v or (math.isnan(v) and math.isnan(row[k])), k
        assert row["status"] == "ok"
