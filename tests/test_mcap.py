"""log.mcap: the log read back by the mcap package's readers equals log.parquet, the
events follow the log, export converts between the formats, and a writer killed with
SIGKILL leaves a file readable up to its last whole chunk."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import smcspo
from smcspo.cli import main
from smcspo.logs import CHANNELS, McapLog, read_mcap
from smcspo.logs.export import export
from smcspo.logs.mcap_log import EVENTS_TOPIC, column_names
from smcspo.paper import JOINTS
from smcspo.sim.stream import stream_run

pytest.importorskip("mcap")

LAYOUT = Path(smcspo.__file__).parent / "logs" / "layouts" / "paper-figures.json"
#: contact from about 5 s, a run cut short to keep the test quick
CONTACT = ("examples/contact-link2", {"duration_s": 7.0})


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A contact run written with ``--mcap``, in chunks of 997 periods."""
    name, overrides = CONTACT
    sc = smcspo.load_scenario(name, overrides=overrides)
    out = tmp_path_factory.mktemp("mcap") / "run"
    stream_run(sc, out, chunk_periods=997, figures=False, mcap=True)
    return out


def test_log_mcap_equals_log_parquet(run_dir):
    df = pd.read_parquet(run_dir / "log.parquet")
    got = read_mcap(run_dir / "log.mcap")
    assert got.complete
    assert list(got.columns) == list(df.columns)
    for name in df.columns:  # float repr in JSON round-trips exactly
        np.testing.assert_array_equal(got.columns[name], df[name].to_numpy(), err_msg=name)
    assert got.topics == {"/master": len(df), "/slave": len(df), "/world": len(df),
                          EVENTS_TOPIC: len(got.events)}
    assert got.scenario == json.loads((run_dir / "scenario.json").read_text())
    assert got.summary == json.loads((run_dir / "summary.json").read_text())


def test_every_log_column_is_in_one_channel():
    """A column added to the log must be given a channel: one and only one."""
    grouped = ["t"] + [f"{s}.{j}" for _, _, stems, joints in CHANNELS for s in stems for j in joints]
    assert len(grouped) == len(set(grouped))
    assert sorted(grouped) == sorted(column_names(hydraulic=True))


def test_the_indexed_reader_reads_every_message_against_its_schema(run_dir):
    """The mcap package's seeking reader (summary, chunk indexes) and each message's
    fields against the JSON schema of its channel."""
    from mcap.reader import make_reader

    with open(run_dir / "log.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == sum(read_mcap(run_dir / "log.mcap").topics.values())
        assert {c.topic for c in summary.channels.values()} == {"/master", "/slave", "/world",
                                                                 EVENTS_TOPIC}
        assert {m.name for m in reader.iter_metadata()} == {"scenario", "smcspo", "summary"}
        last = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            body = json.loads(message.data)
            spec = json.loads(schema.data)
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            assert set(body) == set(spec["properties"]), channel.topic
            if channel.topic == EVENTS_TOPIC:
                assert schema.name == "foxglove.Log"
                stamp = body["timestamp"]["sec"] * 10**9 + body["timestamp"]["nsec"]
                assert stamp == message.log_time and body["level"] in (2, 3, 4)
            else:
                assert message.log_time == round(body["t"] * 1e9)
                assert message.log_time > last.get(channel.topic, -1)  # every period, in order
                last[channel.topic] = message.log_time
                for stem in spec["required"][1:]:
                    assert set(body[stem]) == set(JOINTS)


def test_contact_events_are_where_the_contact_torque_starts_and_stops(run_dir):
    df = pd.read_parquet(run_dir / "log.parquet")
    on = df["tau_contact_Nm.link2"].to_numpy() != 0.0
    assert on.any(), "the run must reach the obstacle"
    edges = np.flatnonzero(np.diff(np.concatenate(([False], on)).astype(int)))
    want = [(round(df["t"].iloc[i], 9), "begins" if on[i] else "ends") for i in edges]
    events = read_mcap(run_dir / "log.mcap").events
    got = [(round(e["t"], 9), e["message"].rsplit(" ", 1)[1]) for e in events
           if e["message"].startswith("link2: contact")]
    assert got == want[:len(got)] and len(got) == min(len(want), 201)


def test_end_stop_entry_divergence_and_warnings_become_events(tmp_path):
    sc = smcspo.load_scenario("examples/free-motion")
    cols = _synthetic(0, 100, sc.dt_s)
    cols["theta_s_deg.link2"][40:60] = 200.0  # beyond link2's range and its end stop
    summary = {"warnings": ["a warning"],
               "divergence": {"time_s": 0.099, "joint": "link2", "signal": "theta_s",
                              "non_finite": True}}
    with McapLog(tmp_path / "log.mcap", sc, hydraulic=False) as log:
        log.write(cols)
        log.close(summary)
    ev = [(round(e["t"], 6), e["level"], e["message"]) for e in read_mcap(tmp_path / "log.mcap").events]
    stops = [e for e in ev if "end stop" in e[2]]
    assert [(t, lvl) for t, lvl, _ in stops] == [(round(40 * sc.dt_s, 6), 3)]
    assert "the slave enters an end stop" in stops[0][2]
    assert (0.099, 4, "simulation diverged at t = 0.099 s: theta_s of joint link2 went "
                      "non-finite") in ev
    assert (round(99 * sc.dt_s, 6), 3, "a warning") in ev


def _synthetic(k0: int, n: int, dt: float, hydraulic: bool = False) -> dict[str, np.ndarray]:
    """Periods ``k0 .. k0 + n - 1`` of a log whose every value is known from its period."""
    k = np.arange(k0, k0 + n, dtype=float)
    cols = {"t": k * dt}
    for i, name in enumerate(column_names(hydraulic)[1:]):
        cols[name] = np.sin(0.001 * k + i) * (i + 1)
    for j in JOINTS:
        cols[f"theta_m_deg.{j}"], cols[f"theta_s_deg.{j}"] = np.full(n, 10.0), np.full(n, 10.0)
        cols[f"tau_contact_Nm.{j}"] = np.zeros(n)
    return cols


def _check_prefix(contents, dt: float, hydraulic: bool = False) -> int:
    """The periods read back are the first ones written, each value exact; their number."""
    n = len(contents.columns.get("t", ()))
    if n:
        want = _synthetic(0, n, dt, hydraulic)
        assert list(contents.columns) == list(want)
        for name, v in want.items():
            np.testing.assert_array_equal(contents.columns[name], v, err_msg=name)
    return n


def test_non_finite_values_are_null_and_read_back_as_nan(tmp_path):
    sc = smcspo.load_scenario("examples/free-motion")
    cols = _synthetic(0, 5, sc.dt_s, hydraulic=True)
    cols["p1_bar.link2"][3] = np.inf
    cols["u_s.base"][2] = np.nan
    with McapLog(tmp_path / "log.mcap", sc, hydraulic=True) as log:
        log.write(cols)
    got = read_mcap(tmp_path / "log.mcap")
    assert got.topics["/slave/hydraulic"] == 5
    assert np.isnan(got.columns["p1_bar.link2"][3]) and np.isnan(got.columns["u_s.base"][2])
    assert got.columns["p1_bar.link2"][2] == cols["p1_bar.link2"][2]


def test_a_file_cut_anywhere_reads_up_to_its_last_whole_chunk(tmp_path):
    sc = smcspo.load_scenario("examples/free-motion")
    path = tmp_path / "log.mcap"
    with McapLog(path, sc, hydraulic=False, chunk_bytes=4096) as log:
        for k0 in range(0, 300, 30):
            log.write(_synthetic(k0, 30, sc.dt_s))
    data = path.read_bytes()
    cut_file = tmp_path / "cut.mcap"
    cuts = sorted(np.random.default_rng(1).integers(0, len(data), 60).tolist()) + [len(data) - 1]
    held = []
    for cut in cuts:
        cut_file.write_bytes(data[:cut])
        got = read_mcap(cut_file)
        assert not got.complete
        held.append(_check_prefix(got, sc.dt_s))
    # a cut loses at most the chunk it falls in: a longer file holds no fewer periods,
    # and one cut in its summary section holds them all
    assert held == sorted(held) and held[-1] == 300
    assert held[0] < 300


#: Kills of the writer, each at a point it has reached by its own report (no clock).
KILLS = 100


def test_a_writer_killed_with_sigkill_leaves_a_readable_file(tmp_path):
    """A tiny writer (a forked child: no interpreter start) writes 5 periods at a time and
    reports each write on a pipe; the parent waits for a random number of reports, kills
    it with SIGKILL wherever it then is, and reads the file back."""
    sc = smcspo.load_scenario("examples/free-motion")
    dt = sc.dt_s
    chunk_bytes = 4096
    # a period's messages are over 1 kB: a chunk holds at most 4 periods
    per_chunk = 4
    rng = np.random.default_rng(15)
    complete_reads = 0
    for i in range(KILLS):
        path = tmp_path / f"log{i}.mcap"
        reports = int(rng.integers(0, 40))
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the writer
            code = 1
            try:
                os.close(r)
                log = McapLog(path, sc, hydraulic=False, chunk_bytes=chunk_bytes)
                for k0 in range(0, 10**6, 5):
                    log.write(_synthetic(k0, 5, dt))
                    os.write(w, b"x")
            finally:
                os._exit(code)
        os.close(w)
        got_reports = 0
        while got_reports < reports:
            b = os.read(r, reports - got_reports)
            assert b, "the writer died on its own"
            got_reports += len(b)
        os.kill(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)
        os.close(r)
        assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL
        if not path.exists():  # killed before it opened the file
            assert reports == 0
            continue
        got = read_mcap(path)
        assert not got.complete
        n = _check_prefix(got, dt)
        assert n >= 5 * reports - per_chunk, (i, reports, n)
        if reports:
            assert got.scenario["name"] == sc.name
            complete_reads += 1
    assert complete_reads > 80


def test_message_sizes_bound_the_periods_a_chunk_holds(tmp_path):
    """The crash test's bound (a 4 kB chunk holds at most 4 periods) holds."""
    sc = smcspo.load_scenario("examples/free-motion")
    with McapLog(tmp_path / "log.mcap", sc, hydraulic=False) as log:
        log.write(_synthetic(0, 3, sc.dt_s))
    from mcap.reader import make_reader

    with open(tmp_path / "log.mcap", "rb") as f:
        sizes = [len(m.data) for _, c, m in make_reader(f).iter_messages() if c.topic != EVENTS_TOPIC]
    assert sum(sizes) / 3 > 4096 / 4


def test_export_from_parquet_is_what_simulate_wrote(run_dir, tmp_path):
    out = export(run_dir, "mcap", tmp_path / "x.mcap")
    a, b = read_mcap(run_dir / "log.mcap"), read_mcap(out)
    assert b.complete and a.topics == b.topics
    for name in a.columns:
        np.testing.assert_array_equal(a.columns[name], b.columns[name])
    assert a.events == b.events and a.scenario == b.scenario and a.summary == b.summary


def test_export_csv_and_parquet_from_mcap_only(run_dir, tmp_path):
    only = tmp_path / "only-mcap"
    only.mkdir()
    (only / "log.mcap").write_bytes((run_dir / "log.mcap").read_bytes())
    assert main(["export", str(only), "--format", "parquet"]) == 0
    assert main(["export", str(only), "--format", "csv"]) == 0
    want = pd.read_parquet(run_dir / "log.parquet")
    pd.testing.assert_frame_equal(pd.read_parquet(only / "log.parquet"), want)
    pd.testing.assert_frame_equal(pd.read_csv(only / "log.csv"), want, check_exact=False,
                                  rtol=1e-12)


def test_export_refusals(run_dir, tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["export", str(empty), "--format", "csv"]) == 2
    assert "holds no run log" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "nowhere"), "--format", "csv"]) == 2
    assert "is not a run folder" in capsys.readouterr().err
    assert main(["export", str(run_dir), "--format", "parquet"]) == 2
    assert "is the log being exported" in capsys.readouterr().err
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "log.mcap").write_bytes(b"not an mcap file at all")
    assert main(["export", str(bad), "--format", "csv"]) == 2
    assert "not an MCAP file" in capsys.readouterr().err
    assert not (bad / "log.csv").exists()


def _panels(node):
    if isinstance(node, str):
        yield node
    else:
        yield from _panels(node["first"])
        yield from _panels(node["second"])


def test_the_foxglove_layout_plots_fields_the_log_has(run_dir):
    layout = json.loads(LAYOUT.read_text())
    config = layout["configById"]
    tabs = config[layout["layout"]]["tabs"]
    panels = [p for tab in tabs for p in _panels(tab["layout"])]
    assert set(panels) | {layout["layout"]} == set(config)
    got = read_mcap(run_dir / "log.mcap")
    paths = [p["value"] for pid in panels if pid.startswith("Plot!") for p in config[pid]["paths"]]
    assert len(paths) >= 20
    topics = {t for t, _, _, _ in CHANNELS}
    for path in paths:
        topic, stem, joint = path.rsplit(".", 2)
        assert topic in topics and f"{stem}.{joint}" in got.columns, path
    assert config["RosOut!events"]["topicToRender"] == EVENTS_TOPIC


def test_simulate_mcap_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "cli"
    assert main(["simulate", "examples/free-motion", "--set", "duration_s=0.5", "--out",
                 str(out), "--mcap", "--format", "svg", "--no-titles"]) == 0
    assert read_mcap(out / "log.mcap").complete
    assert sorted(p.name for p in (out / "figures").iterdir()) == [
        "error.svg", "perturbation.svg", "torques.svg", "trajectories.svg"]
    assert (out / "figures" / "error.svg").read_text().lstrip().startswith("<?xml")


def test_flush_hands_the_chunk_to_the_file_at_once(tmp_path):
    """A writer that flushed after 3 periods and was then killed, idle, left all 3."""
    sc = smcspo.load_scenario("examples/free-motion")
    path = tmp_path / "log.mcap"
    r, w = os.pipe()
    hold_r, hold_w = os.pipe()
    pid = os.fork()
    if pid == 0:
        try:
            log = McapLog(path, sc, hydraulic=False)  # a 1 MiB chunk: 3 periods never fill it
            log.write(_synthetic(0, 3, sc.dt_s))
            log.flush()
            log.write(_synthetic(3, 2, sc.dt_s))  # not flushed: lost
            os.write(w, b"x")
            os.read(hold_r, 1)  # wait to be killed
        finally:
            os._exit(1)
    assert os.read(r, 1) == b"x"
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    for fd in (r, w, hold_r, hold_w):
        os.close(fd)
    assert _check_prefix(read_mcap(path), sc.dt_s) == 3


def test_a_diverging_run_logs_its_divergence(tmp_path):
    # a 1e12 N m push from 0.5 s: no end stop holds it (tests/test_engine.py)
    sc = smcspo.load_scenario("examples/free-motion", overrides={
        "duration_s": 3.0, "disturbances": [{"joint": "end_effector", "kind": "step",
                                             "amplitude_Nm": 1e12, "start_s": 0.5}]})
    run = stream_run(sc, tmp_path / "d", chunk_periods=200, figures=False, mcap=True)
    assert run.divergence is not None
    got = read_mcap(tmp_path / "d" / "log.mcap")
    df = pd.read_parquet(tmp_path / "d" / "log.parquet")
    for name in df.columns:  # a non-finite value is null in JSON, NaN read back
        want = df[name].to_numpy()
        np.testing.assert_array_equal(got.columns[name], np.where(np.isfinite(want), want, np.nan))
    errors = [e for e in got.events if e["level"] == 4]
    assert [(e["t"], e["message"]) for e in errors] == [(run.divergence.time_s, str(run.divergence))]
    assert got.summary["diverged"] and got.complete


def test_messages_validate_against_their_schemas(run_dir):
    """Every 50th message of each channel, and every event, against its channel's JSON
    schema (the events' is Foxglove's foxglove.Log)."""
    jsonschema = pytest.importorskip("jsonschema")
    from mcap.reader import make_reader

    seen: dict[str, int] = {}
    with open(run_dir / "log.mcap", "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            k = seen[channel.topic] = seen.get(channel.topic, -1) + 1
            if k % 50 == 0 or channel.topic == EVENTS_TOPIC:
                jsonschema.validate(json.loads(message.data), json.loads(schema.data))
    assert seen[EVENTS_TOPIC] >= 0 and len(seen) == 4
