"""The runtime in simulated time: both stations behind their safety layers, the signed
link and the simulated devices (smcspo.runtime.system), with faults injected."""

import numpy as np
import pytest

import smcspo
from smcspo.runtime.faults import CAMPAIGN_OVERRIDES, expect_stop, run_campaign
from smcspo.runtime.records import REQ_ALIGN, REQ_ENGAGE, REQ_RESET
from smcspo.runtime.safety import STOPPED, SafetyLimits
from smcspo.runtime.system import FAULTS, Injection, System
from smcspo.runtime.wire import KIND_CONTROL, KIND_MASTER, KIND_SLAVE
from smcspo.sim.params import LOG_SIGNALS
from smcspo.units import DEG

TH_S = LOG_SIGNALS.index("theta_s")


@pytest.fixture(scope="module")
def scenario():
    return smcspo.load_scenario("examples/free-motion", overrides=CAMPAIGN_OVERRIDES)


@pytest.fixture(scope="module")
def system(scenario):
    return System(scenario)


def test_engaged_without_faults_follows_the_offline_simulation(system, scenario):
    """Same kernels, same channel timing: only the first period differs (the console
    aligns and engages in it), far below any physical scale."""
    system.restart()
    system.run(0.6)
    assert system.state_names() == {"master": "engaged", "slave": "engaged"}
    ref = smcspo.simulate(scenario.model_copy(update={"duration_s": 0.6}))
    for i, name in enumerate(LOG_SIGNALS):
        peak = np.abs(ref.log[:, i]).max()
        if peak > 0:
            dev = np.abs(system.log[:, i] - ref.log[:, i]).max()
            assert dev <= 1e-6 * peak, name


def test_engage_needs_alignment_and_aligning_is_rate_limited():
    system = System("examples/free-motion")  # the operator holds still for 2 s
    system.auto_engage = False
    system.world.x[7] += 5 * DEG  # the slave's link 2 five degrees off the master
    system.run(0.002)
    y_s = system.sdev.read()[0]
    msg = system.s_rx.records[KIND_MASTER]
    assert not system.sguard.request(REQ_ENGAGE, system.k * system.dt, y_s, msg)  # from idle
    system.mdev.enable(), system.sdev.enable()
    system.mguard.request(REQ_ALIGN, 0.002, system.mdev.read()[0])
    assert system.sguard.request(REQ_ALIGN, 0.002, y_s, msg)
    assert not system.sguard.request(REQ_ENGAGE, 0.002, y_s, msg)  # 5 deg apart
    refs = []
    for _ in range(800):
        system.run(0.001)
        refs.append(system.sguard._ref[0]["xhat1_m"][1])
        if system.sguard.aligned:
            break
    steps = np.abs(np.diff(refs))
    assert steps.max() <= system.limits.align_rate[1] * system.dt * (1 + 1e-9)
    assert system.sguard.aligned  # 5 deg at 10 deg/s: about half a second
    y_s = system.sdev.read()[0]
    assert system.sguard.request(REQ_ENGAGE, system.k * system.dt, y_s,
                                 system.s_rx.records[KIND_MASTER])
    refused = [e for e in system.events.events if e["event"] == "refused"]
    assert [e["request"] for e in refused] == ["engage", "engage"]


def test_a_stop_latches_and_reset_moves_nothing(system):
    system.restart([Injection("loss-burst", 0.2, 0.05)])
    system.run(0.3)
    assert system.state_names() == {"master": "protective_stop", "slave": "protective_stop"}
    # the link is back and valid packets flow again (the stopped master's stop requests,
    # the slave's messages): still stopped
    assert system.s_rx.received_at[KIND_CONTROL] > 0.25
    assert system.m_rx.received_at[KIND_SLAVE] > 0.25
    th_before = system.world.x[6:9].copy()
    out_before = system.sguard.out.copy()
    t = system.k * system.dt
    assert system.sguard.request(REQ_RESET, t, system.sdev.read()[0], None)
    assert system.mguard.request(REQ_RESET, t, system.mdev.read()[0])
    system.run(0.1)
    assert system.state_names() == {"master": "idle", "slave": "idle"}
    np.testing.assert_array_equal(system.sguard.out, out_before)
    assert system.sguard.brake
    assert np.abs(system.world.x[6:9] - th_before).max() < 1e-3 * DEG
    kinds = [(e["side"], e["to"]) for e in system.events.events if e["event"] == "state"]
    assert kinds[-2:] == [("slave", "idle"), ("master", "idle")]


def test_nan_measurement_stops_and_no_nan_command_is_written(system):
    system.restart([Injection("nan-measurement", 0.1)])
    written = []
    for _ in range(150):
        system.period()
        written.append(system.sdev.commands.copy())
    assert system.sguard.stop_reason == "measurement not finite"
    assert np.isfinite(written).all()


def test_soft_limits_and_deceleration_zone_hold_the_slave(scenario):
    lim = SafetyLimits.for_scenario(scenario, soft_hi=np.array([np.inf, 8 * DEG, 8 * DEG]))
    s = System(scenario, limits=lim)
    refs = []
    for _ in range(600):  # the operator aims at 15 deg
        s.period()
        refs.append(s.sguard._ref[0]["xhat1_m"].copy())
    assert np.degrees(np.abs(s.log[:, 0, 1:]).max()) > 11  # the master goes past 8 deg
    assert np.degrees(np.max(refs)) <= 8.0 + 1e-9  # what the slave is told to follow
    # the slave lags and overshoots its reference, within the margin that would stop it
    assert 8.0 < np.degrees(s.log[:, TH_S, 1:].max()) <= 8.0 + 2.0
    assert s.state_names()["slave"] == "engaged"


def test_engaged_in_contact_follows_the_offline_simulation():
    """The paper's end-effector contact (12 s: the press starts at 10.4 s) under the
    safety layer follows ``simulate`` on the moving joint: the slave's reference keeps
    the master observer's derivatives while link 2, resting on its lower soft limit at
    0 deg, is clipped there by its sensor noise, and the default force-feedback limit
    (the master motor's torque) lets the estimate through. Before both were so, the
    slave pressed 1900 N m less and lagged the master by 12 deg."""
    sc = smcspo.load_scenario("paper/end-effector-contact", overrides={"duration_s": 12.0})
    s = System(sc, audit=False)
    s.run(12.0)
    assert s.state_names() == {"master": "engaged", "slave": "engaged"}
    ref = smcspo.simulate(sc)
    ee = 2
    for name in ("theta_m", "theta_s", "tau_e", "tau_e_hat", "u_m"):
        i = LOG_SIGNALS.index(name)
        peak = np.abs(ref.log[:, i, ee]).max()
        assert np.abs(s.log[:, i, ee] - ref.log[:, i, ee]).max() <= 1e-3 * peak, name
    # the contact torque the slave applies: the press is there
    tau_e = np.abs(s.log[:, LOG_SIGNALS.index("tau_e"), ee]).max()
    assert tau_e > 900.0


def test_a_joint_at_its_soft_limit_leaves_the_others_reference_alone(scenario):
    """Per joint: the clipped joint takes the limited position, its velocity as its
    rate and no acceleration; the other joints keep the message's fields exactly."""
    from smcspo.control.params import MASTER_MESSAGE

    lim = SafetyLimits.for_scenario(scenario, soft_lo=np.array([-np.inf, 0.0, -np.inf]))
    s = System(scenario, limits=lim)
    s.run(0.05)
    g = s.sguard
    m = np.zeros(1, MASTER_MESSAGE)[0]
    m["xhat1_m"] = g._ref[0]["xhat1_m"] + np.array([1e-5, -1.0, 1e-5])
    m["xhat1_m"][1] = -1e-4  # below link 2's soft limit
    m["xhat2_m"] = [0.01, -0.02, 0.03]
    m["xhat1_m_dot"] = [0.011, -0.021, 0.031]
    m["xhat2_m_dot"] = [0.5, -0.6, 0.7]
    g._limit_reference(m)
    r = g._ref[0]
    for j in (0, 2):
        for f in ("xhat1_m", "xhat2_m", "xhat1_m_dot", "xhat2_m_dot"):
            assert r[f][j] == m[f][j], (j, f)
    assert 0.0 <= r["xhat1_m"][1] != m["xhat1_m"][1]  # held at the limit, rate-limited
    assert r["xhat2_m_dot"][1] == 0.0
    assert r["xhat1_m_dot"][1] == r["xhat2_m"][1]


def test_force_feedback_is_limited(scenario):
    """``force_feedback_max`` bounds the reflected torque at the master, ``k_f
    tau_e_hat`` (eq. 40-41); by default it is the master motor's torque limit."""
    s0 = System(scenario)
    assert np.allclose(s0.limits.force_feedback_max, scenario.master.torque_limit_Nm)
    k_f = np.asarray(scenario.impedance.force_scale, float)
    lim = SafetyLimits.for_scenario(scenario, force_feedback_max=np.full(3, 0.01))
    s = System(scenario, limits=lim)
    s.run(0.4)
    fb = s.log[:, LOG_SIGNALS.index("tau_e_hat")]
    assert (np.abs(fb) * k_f).max() <= 0.01 * (1 + 1e-12)
    s0.run(0.4)
    assert (np.abs(s0.log[:, LOG_SIGNALS.index("tau_e_hat")]) * k_f).max() > 0.02  # it did bite


@pytest.mark.parametrize("kind", FAULTS)
def test_fault_campaign(system, kind):
    """100 injections at random times: every stop within the watchdog time plus two
    periods, the slave nearly still after it, nothing unauthenticated applied."""
    rows = run_campaign(system, kind, 100, seed=1)
    lim, dt = system.limits, system.dt
    assert len(rows) == 100
    for r in rows:
        must = expect_stop(r, lim.watchdog_s, dt)
        stopped = np.isfinite(r["stop_s"])
        if must is not None:
            assert stopped == must, r
        if stopped:
            assert 0.0 <= r["stop_s"] <= lim.watchdog_s + 2 * dt + 1e-9, r
            assert r["motion_after_stop_deg"] < 0.5, r
        if np.isfinite(r["master_stop_s"]):
            assert r["master_stop_s"] <= lim.watchdog_s + 2 * dt + 1e-9, r
        assert r["unauthenticated_applied"] == 0


def test_the_campaign_table_counts_a_missed_stop_and_a_spurious_one():
    """The table's counts (runtime.faults.stop_counts): a required stop not seen is a
    miss and fails "within watchdog + 2 periods"; a stop where a ride-through was
    required is spurious; the two-period band around the watchdog is counted apart."""
    from smcspo.runtime.faults import stop_counts, table

    wd, dt = 0.02, 0.001

    def row(arg, stop):
        return {"kind": "loss-burst", "arg_s": arg, "slave": "engaged", "stop_s": stop,
                "master_stop_s": np.nan, "motion_after_stop_deg": 0.0,
                "unauthenticated_applied": 0}

    rows = [row(0.05, 0.021), row(0.05, np.nan),   # required: seen, missed
            row(0.005, np.nan), row(0.005, 0.010),  # ride-through: kept, spurious
            row(0.0205, 0.021)]                     # the band: either
    c = stop_counts(rows, wd, dt)
    assert c == {"required": 2, "seen": 1, "missed": 1, "unrequired": 2, "spurious": 1,
                 "band": 1, "band_stopped": 1}
    line = table({"loss-burst": rows}, wd, dt).splitlines()[-1]
    cells = [x.strip() for x in line.strip("|").split("|")]
    assert cells[3:6] == ["2 / 1", "2 / 1", "1 / 1"]
    assert cells[7] == "75 %"  # 3 of the 4 judged (2 required, 2 stopped) within 22 ms
    good = [row(0.05, 0.021), row(0.005, np.nan)]
    assert table({"loss-burst": good}, wd, dt).splitlines()[-1].split("|")[8].strip() == "100 %"


def test_a_killed_slave_station_leaves_its_device_in_its_own_safe_state(system):
    """The device's watchdog (no command from its station within ``watchdog_s``):
    safe state (valves at null, brake on) logged as a ``device`` event, within the
    watchdog time plus two periods of the kill; the slave then nearly still."""
    t_kill = 0.3
    system.restart([Injection("kill-slave", t_kill)])
    system.run(0.4)
    lim, dt = system.limits, system.dt
    safe = [e for e in system.events.events if e["event"] == "device"]
    assert [(e["side"], e["state"]) for e in safe] == [("slave", "safe")]
    assert safe[0]["reason"] == "station silent (watchdog)"
    assert t_kill < safe[0]["t"] <= t_kill + lim.watchdog_s + 2 * dt + 1e-9
    assert system.sdev.faulted and system.sdev.safe(system.k * dt)
    k = int(round(safe[0]["t"] / dt))
    moved = np.abs(system.log[k:, TH_S] - system.log[k, TH_S]).max()
    assert moved < 0.5 * DEG


def test_a_watchdog_stop_ramps_the_slave_to_null_with_the_brake_and_the_master_to_zero(system):
    """Slave: from the stop on, the brake is applied and the commands written to the
    device go from the last one to the calibrated null (``SlaveGuard.null``) linearly
    over ``ramp_s``, and stay there. Master: the reflected force's gain goes from 1 to
    0 over ``ramp_s``, then the motor commands are 0 (off)."""
    t_cut = 0.3
    system.restart([Injection("link-cut", t_cut)])
    lim, dt = system.limits, system.dt
    g, m = system.sguard, system.mguard
    rows = []
    for _ in range(int(round((t_cut + lim.watchdog_s + 4 * lim.ramp_s) / dt))):
        system.period()
        rows.append((system.k * dt - dt, g.state, g.brake, system.sdev.commands.copy(),
                     m.state, m.gain, m.out.copy()))
    stopped = [r for r in rows if r[1] == STOPPED]
    assert g.stop_reason == "watchdog" and m.stop_reason == "watchdog"
    t_s = g.stopped_at
    before = [r for r in rows if r[0] < t_s][-1][3]
    assert np.abs(before - g.null).max() > 0  # the slave was being driven
    for t, _, brake, cmd, *_ in stopped:
        f = min(1.0, (t - t_s) / lim.ramp_s)
        assert brake
        np.testing.assert_allclose(cmd, before + f * (g.null - before), atol=1e-12)
    assert stopped[-1][0] > t_s + lim.ramp_s
    np.testing.assert_array_equal(stopped[-1][3], g.null)
    t_m = m.stopped_at
    for t, *_, mstate, gain, u in rows:
        if t >= t_m:
            assert mstate == STOPPED
            assert gain == pytest.approx(max(0.0, 1.0 - (t - t_m) / lim.ramp_s), abs=1e-9)
            if gain == 0.0:
                assert (u == 0.0).all()
    assert rows[-1][5] == 0.0 and (rows[-1][6] == 0.0).all()


def test_the_velocity_limit_holds_the_reference_the_slave_follows(scenario):
    """velocity_max at 30 deg/s, the operator moving at up to 94 deg/s: the reference
    the slave follows (position and velocity) moves at most at 30 deg/s, lags the
    master, and catches up when it stops (the over-speed trip set out of the way)."""
    vmax = 30 * DEG
    # the deceleration zones (the joint ranges start at the start angles) made small
    lim = SafetyLimits.for_scenario(scenario, velocity_max=np.full(3, vmax), speed_trip=100.0,
                                    decel_zone=np.full(3, 1e-3 * DEG))
    s = System(scenario, limits=lim)
    refs, vels, engaged = [], [], []
    for _ in range(1000):
        s.period()
        refs.append(s.sguard._ref[0]["xhat1_m"].copy())
        vels.append(s.sguard._ref[0]["xhat2_m"].copy())
        engaged.append(s.sguard.state_name == "engaged")
    assert s.state_names() == {"master": "engaged", "slave": "engaged"}
    refs, vels = np.array(refs)[engaged], np.array(vels)[engaged]
    assert np.abs(np.diff(refs, axis=0)).max() <= vmax * s.dt * (1 + 1e-9)
    assert np.abs(vels).max() <= vmax * (1 + 1e-9)
    master = s.log[:, 0][engaged]
    assert np.abs(master - refs).max() > 3 * DEG  # it did bite
    # and, the operator slow again, it is the master's estimate once more
    np.testing.assert_array_equal(refs[-1], s.master.message[0]["xhat1_m"])


def test_the_command_rate_limit_bounds_each_periods_change(scenario):
    """command_rate_max at half the largest change a period of an unlimited run:
    engaged, the commands written to the slave device change by at most
    command_rate_max * dt a period."""

    def steps(system):
        cmds, engaged = [], []
        for _ in range(600):
            system.period()
            cmds.append(system.sdev.commands.copy())
            engaged.append(system.sguard.state_name == "engaged")
        both = np.array(engaged[1:]) & np.array(engaged[:-1])
        assert system.sguard.state_name == "engaged"
        return np.abs(np.diff(np.array(cmds), axis=0))[both].max(axis=0)

    free = steps(System(scenario))
    rate = np.maximum(free, 1e-9) / 2 / scenario.dt_s
    s = System(scenario, limits=SafetyLimits.for_scenario(scenario, command_rate_max=rate))
    limited = steps(s)
    assert (limited <= rate * s.dt * (1 + 1e-9)).all()
    assert (free > rate * s.dt).any()


def test_a_slave_faster_than_the_speed_trip_is_stopped(scenario):
    """The operator at up to 94 deg/s, the trip at 0.2 x 120 deg/s = 24 deg/s: the
    slave station stops on over-speed, naming the joint, while the slave moves."""
    lim = SafetyLimits.for_scenario(scenario, speed_trip=0.2)
    s = System(scenario, limits=lim)
    s.run(0.6)
    assert s.sguard.state_name == "protective_stop"
    assert s.sguard.stop_reason == "over-speed"
    stop = [e for e in s.events.events if e["event"] == "state" and e.get("reason") == "over-speed"]
    assert stop and stop[0]["joint"] in (1, 2) and stop[0]["t"] < 0.3


def test_the_runtime_refuses_an_architecture_its_safety_layer_cannot_pass():
    """The master's guard hands its station the slave's status and reaction estimate
    only: position-position (and the 4-channel) would read a slave at zero."""
    from smcspo.errors import ScenarioError

    sc = smcspo.load_scenario("examples/free-motion", overrides={
        "impedance.architecture": "position-position", "impedance.coupling_bandwidth": 20.0})
    with pytest.raises(ScenarioError, match="impedance.architecture"):
        System(sc)
