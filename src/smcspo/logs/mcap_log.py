"""``log.mcap``: a run's log in MCAP, the container Foxglove, Lichtblick and ROS 2 read.

Layout of the file (``smcspo simulate --mcap``, ``smcspo export --format mcap``):

- one channel per signal group (:data:`CHANNELS`), JSON messages with a JSON schema, one
  message per control period: ``{"t": s, "<stem>": {"base": .., "link2": ..,
  "end_effector": ..}, ...}``, the stems and units of ``log.parquet``
  (:data:`smcspo.sim.result.COLUMNS`), so that ``/slave.theta_s_deg.end_effector`` is
  the column ``theta_s_deg.end_effector``; every period is kept;
- ``/events``: Foxglove's well-known ``foxglove.Log`` schema (JSON): contact onsets and
  releases, entries into an end stop, the summary's warnings and a divergence;
- metadata records: ``scenario`` (the validated scenario as JSON, written first, so a
  cut file has it too), ``smcspo`` (version, units, time base) and, at the end,
  ``summary`` (``summary.json``'s content).

Log and publish times are the simulated time since the run's start [ns].

Crash safety: records go to the file in chunks of :data:`CHUNK_BYTES` (uncompressed),
each written whole with ``os.write`` as soon as it is complete (no user-space buffer).
A writer killed with SIGKILL leaves a file without its summary section whose every
complete chunk :func:`read_mcap` reads back (``complete=False``); the chunk being built
when it died is lost.
"""

from __future__ import annotations

import json
import math
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from smcspo.paper import CYLINDER_JOINTS, JOINTS
from smcspo.units import DEG

__all__ = ["CHANNELS", "CHUNK_BYTES", "EVENTS_TOPIC", "McapContents", "McapLog",
           "read_mcap", "column_names"]

#: Uncompressed bytes of one chunk (about one simulated second at 1 kHz): what a writer
#: killed with SIGKILL loses at most.
CHUNK_BYTES = 1 << 20

#: Signal groups: (topic, description, column stems, joints). The stems are those of
#: :data:`smcspo.sim.result.COLUMNS` and ``HYDRAULIC_COLUMNS``; each appears in one group.
CHANNELS: tuple[tuple[str, str, tuple[str, ...], tuple[str, ...]], ...] = (
    ("/master", "the master station: its angle, the operator-torque estimate (eq. 38), "
                "its perturbation estimate (eq. 36) and its motor torque (eq. 41)",
     ("theta_m_deg", "tau_h_hat_Nm", "perturbation_m_Nm", "u_m"), JOINTS),
    ("/slave", "the slave station: its angle, the master-slave error, the reaction-torque "
               "estimate (eq. 37), its perturbation estimate and its controller output "
               "(eq. 47)",
     ("theta_s_deg", "error_deg", "tau_e_hat_Nm", "perturbation_s_Nm", "u_s"), JOINTS),
    ("/world", "the simulated world's true torques, which no station sees: the operator's, "
               "the environment's reaction, the obstacles' contact and the disturbance",
     ("tau_h_Nm", "tau_e_Nm", "tau_contact_Nm", "tau_dist_Nm"), JOINTS),
    ("/slave/hydraulic", "the hydraulic slave's cylinders: chamber pressures [bar abs], "
                         "normalised spool position and valve command [V]",
     ("p1_bar", "p2_bar", "spool", "valve_V"), CYLINDER_JOINTS),
)
#: The bytes an MCAP file starts and ends with.
MAGIC = b"\x89MCAP0\r\n"
#: The events' topic (``foxglove.Log`` messages).
EVENTS_TOPIC = "/events"
#: The runtime's state-machine events (``teleop``'s ``events.jsonl``, one JSON object a
#: line: ``t``, ``source``, ``event`` and the event's own fields), a channel of their own.
SAFETY_TOPIC = "/safety"
SAFETY_SCHEMA = {
    "title": "smcspo.SafetyEvent", "type": "object",
    "description": "A state change, fault or refusal of the runtime's safety layer "
                   "(smcspo.runtime.safety.EventLog), as events.jsonl holds it.",
    "properties": {"t": {"type": "number", "description": "time since the run's start [s]"},
                   "source": {"type": "string", "description": "the process that logged it"},
                   "event": {"type": "string", "description": "what happened"}},
    "required": ["t", "event"], "additionalProperties": True,
}
#: ``foxglove.Log`` levels.
INFO, WARNING, ERROR = 2, 3, 4
#: Most events of one kind and joint written (a chattering contact would flood the
#: channel); one more says how many were left out.
MAX_EVENTS = 200

_UNITS = {"_deg": "deg", "_Nm": "N m", "_bar": "bar (absolute)", "_V": "V"}
_STEM_UNITS = {"u_m": "N m", "u_s": "N m (valve V on the hydraulic slave: see valve_V)",
               "spool": "1 (normalised)"}

#: Foxglove's ``foxglove.Log`` as JSON schema (Foxglove's well-known schemas).
FOXGLOVE_LOG_SCHEMA = {
    "title": "foxglove.Log",
    "description": "A log message",
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "title": "time",
                      "properties": {"sec": {"type": "integer", "minimum": 0},
                                     "nsec": {"type": "integer", "minimum": 0,
                                              "maximum": 999999999}},
                      "description": "Timestamp of log message"},
        "level": {"title": "foxglove.LogLevel", "description": "Log level",
                  "oneOf": [{"title": t, "const": i} for i, t in enumerate(
                      ("UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"))]},
        "message": {"type": "string", "description": "Log message"},
        "name": {"type": "string", "description": "Process or node name"},
        "file": {"type": "string", "description": "Filename"},
        "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"},
    },
    "required": ["timestamp", "level", "message", "name", "file", "line"],
}


def require_mcap() -> None:
    """Refuse, with the install command, when the ``mcap`` package is missing."""
    try:
        import mcap  # noqa: F401
    except ImportError:
        from smcspo.errors import SmcspoError

        raise SmcspoError("log.mcap needs the mcap package: pip install 'smcspo[mcap]'") from None


def _unit(stem: str) -> str:
    if stem in _STEM_UNITS:
        return _STEM_UNITS[stem]
    return next((u for suffix, u in _UNITS.items() if stem.endswith(suffix)), "")


def channel_schema(topic: str, description: str, stems, joints) -> dict:
    """The JSON schema of one signal group's messages."""
    per_joint = {"type": "object", "properties": {j: {"type": ["number", "null"]} for j in joints},
                 "required": list(joints)}
    return {
        "title": f"smcspo{topic.replace('/', '.')}",
        "description": description + "; one message per control period, null where a "
                                     "value was not finite",
        "type": "object",
        "properties": {"t": {"type": "number", "description": "time since the run's start [s]"},
                       **{s: {**per_joint, "description": f"[{_unit(s)}]"} for s in stems}},
        "required": ["t", *stems],
    }


def column_names(hydraulic: bool) -> list[str]:
    """The columns of ``log.parquet`` in its order (:meth:`smcspo.sim.result.Result.columns`)."""
    from smcspo.sim.result import COLUMNS, HYDRAULIC_COLUMNS

    names = ["t"] + [f"{stem}.{j}" for _, stem, _ in COLUMNS for j in JOINTS]
    if hydraulic:
        names += [f"{stem}.{j}" for _, stem, _ in HYDRAULIC_COLUMNS for j in CYLINDER_JOINTS]
    return names


class _Direct:
    """A file the MCAP writer writes to with ``os.write``: each record is in the kernel's
    hands when the write returns, so SIGKILL cannot lose a buffered half of it."""

    def __init__(self, path: Path):
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        self.pos = 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self.fd, view)
            view = view[n:]
            self.pos += n
        return len(data)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        pass

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


def _fmt(v: float) -> str:
    return repr(v) if math.isfinite(v) else "null"


class McapLog:
    """``log.mcap`` written as the run goes: :meth:`write` each chunk of log columns,
    then :meth:`close` with the summary.

    Parameters
    ----------
    path : path
        The file to write (a run folder's ``log.mcap``).
    scenario : Scenario
        The validated scenario: written as metadata, and where the end stops are
        (:func:`smcspo.world.compile.end_stop_angles`).
    hydraulic : bool
        Whether the log has the hydraulic slave's columns (``/slave/hydraulic``).
    chunk_bytes : int
        Uncompressed size of a chunk (:data:`CHUNK_BYTES`; tests use small ones).
    """

    def __init__(self, path: str | Path, scenario, *, hydraulic: bool,
                 chunk_bytes: int = CHUNK_BYTES):
        require_mcap()
        from mcap.writer import Writer

        from smcspo import __version__
        from smcspo.world.compile import end_stop_angles

        self.path = Path(path)
        self.hydraulic = hydraulic
        self._file = _Direct(self.path)
        self._w = Writer(self._file, chunk_size=chunk_bytes)
        self._w.start(profile="", library=f"smcspo {__version__}")
        self._w.add_metadata("scenario", {"name": scenario.name,
                                          "json": json.dumps(scenario.to_dict(), allow_nan=False)})
        self._w.add_metadata("smcspo", {
            "version": __version__, "time": "simulated time since the run's start [ns]",
            "units": "angles deg, torques N m, pressures bar (absolute), valve V; "
                     "the stems of log.parquet"})
        self._groups = []
        for topic, desc, stems, joints in CHANNELS:
            if topic == "/slave/hydraulic" and not hydraulic:
                continue
            schema = channel_schema(topic, desc, stems, joints)
            sid = self._w.register_schema(schema["title"], "jsonschema",
                                          json.dumps(schema).encode())
            cid = self._w.register_channel(topic, "json", sid)
            inner = ",".join(f'"{j}":%s' for j in joints)
            template = '{"t":%s,' + ",".join(f'"{s}":{{{inner}}}' for s in stems) + "}"
            cols = [f"{s}.{j}" for s in stems for j in joints]
            self._groups.append((cid, template, cols))
        sid = self._w.register_schema("foxglove.Log", "jsonschema",
                                      json.dumps(FOXGLOVE_LOG_SCHEMA).encode())
        self._events = self._w.register_channel(EVENTS_TOPIC, "json", sid)
        self._safety: int | None = None  # registered with its first event (teleop's)
        lo_s, hi_s, lo_m, hi_m = end_stop_angles(scenario)
        #: (what, column, lo [deg], hi [deg], who) of the end stops watched
        self._stops = (("slave", "theta_s_deg", lo_s / DEG, hi_s / DEG),
                       ("master", "theta_m_deg", lo_m / DEG, hi_m / DEG))
        self._state: dict[tuple[str, str], bool] = {}
        self._counts: dict[tuple[str, str], int] = {}
        self._seq = 0
        self._t_end = 0.0
        self._closed = False

    # -- data -------------------------------------------------------------------------
    def write(self, columns: Mapping[str, Any]) -> None:
        """The next periods of the log: ``columns`` maps ``t`` [s] and ``<stem>.<joint>``
        (the names of ``log.parquet``) to equal-length arrays (a DataFrame will do)."""
        t = np.asarray(columns["t"], float)
        if not t.size:
            return
        ns = np.rint(t * 1e9).astype(np.int64).tolist()
        rows = []
        for cid, template, cols in self._groups:
            block = np.column_stack([t] + [np.asarray(columns[c], float) for c in cols])
            finite = np.isfinite(block).all(axis=1)
            values = block.tolist()
            rows.append((cid, [template % tuple(r) if ok else template % tuple(map(_fmt, r))
                               for r, ok in zip(values, finite.tolist())]))
        add = self._w.add_message
        for k, stamp in enumerate(ns):
            seq = self._seq + k
            for cid, texts in rows:
                add(cid, stamp, texts[k].encode(), stamp, seq)
        self._seq += len(ns)
        self._detect(t, columns)
        self._t_end = float(t[-1])

    def _detect(self, t: np.ndarray, columns) -> None:
        """Events of this chunk: contact onsets and releases, end-stop entries."""
        for j, joint in enumerate(JOINTS):
            name = joint.replace("_", " ")
            self._edges(("contact", joint), t, np.asarray(columns[f"tau_contact_Nm.{joint}"]) != 0.0,
                        INFO, f"{name}: contact begins", f"{name}: contact ends")
            for who, stem, lo, hi in self._stops:
                th = np.asarray(columns[f"{stem}.{joint}"], float)
                self._edges((f"end stop {who}", joint), t, (th < lo[j]) | (th > hi[j]), WARNING,
                            f"{name}: the {who} enters an end stop "
                            f"(beyond [{lo[j]:g}, {hi[j]:g}] deg)", None)

    def _edges(self, key, t, on: np.ndarray, level: int, begins: str, ends: str | None) -> None:
        prev = self._state.get(key, False)
        change = np.flatnonzero(np.diff(np.concatenate(([prev], on)).astype(np.int8)))
        for i in change.tolist():
            if on[i]:
                self._limited(key, float(t[i]), level, begins)
            elif ends is not None:
                self._limited(key, float(t[i]), INFO, ends)
        self._state[key] = bool(on[-1])

    def _limited(self, key, t_s: float, level: int, message: str) -> None:
        n = self._counts.get(key, 0)
        self._counts[key] = n + 1
        if n < MAX_EVENTS:
            self.event(t_s, level, message)
        elif n == MAX_EVENTS:
            self.event(t_s, INFO, f"{key[1]}: further '{key[0]}' events are not logged "
                                  f"(more than {MAX_EVENTS})")

    def event(self, t_s: float, level: int, message: str, name: str = "smcspo") -> None:
        """One ``foxglove.Log`` message on ``/events`` at ``t_s`` [s]."""
        stamp = int(round(t_s * 1e9))
        body = {"timestamp": {"sec": stamp // 1_000_000_000, "nsec": stamp % 1_000_000_000},
                "level": level, "message": message, "name": name, "file": "", "line": 0}
        self._w.add_message(self._events, stamp, json.dumps(body).encode(), stamp)

    def safety_event(self, event: dict) -> None:
        """One runtime event (a dict of ``events.jsonl``, with ``t`` [s]) on
        :data:`SAFETY_TOPIC`."""
        if self._safety is None:
            self._safety = self._w.register_channel(
                SAFETY_TOPIC, "json", self._w.register_schema(
                    SAFETY_SCHEMA["title"], "jsonschema", json.dumps(SAFETY_SCHEMA).encode()))
        stamp = max(0, int(round(float(event.get("t", 0.0)) * 1e9)))
        self._w.add_message(self._safety, stamp, json.dumps(event).encode(), stamp)

    def flush(self) -> None:
        """End the chunk being built now and hand it to the file (a live recorder's
        state change, say): what a kill can lose is then only what comes after."""
        self._w.flush()

    # -- end --------------------------------------------------------------------------
    def close(self, summary: Mapping[str, Any] | None = None) -> None:
        """Write the summary's warnings and divergence as events, the summary as
        metadata, the MCAP summary section and footer; close the file."""
        if self._closed:
            return
        if summary is not None:
            from smcspo.io import json_safe

            div = summary.get("divergence")
            if div:
                from smcspo.sim.engine import Divergence

                self.event(float(div["time_s"]), ERROR, str(Divergence(**div)))
            for line in summary.get("warnings", ()):
                self.event(self._t_end, WARNING, line)
            self._w.add_metadata("summary", {"json": json.dumps(json_safe(summary),
                                                                allow_nan=False)})
        self._w.finish()
        self._file.close()
        self._closed = True

    def abandon(self) -> None:
        """Close the file as it is, without a summary section (an interrupted run): the
        chunks written so far stay readable."""
        if not self._closed:
            self._w.flush()
            self._file.close()
            self._closed = True

    def __enter__(self) -> "McapLog":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        self.abandon() if exc_type is not None else self.close()
        return False


@dataclass
class McapContents:
    """What :func:`read_mcap` read: ``columns`` (``t`` and ``<stem>.<joint>`` as in
    ``log.parquet``, in its order), ``events`` (the ``foxglove.Log`` messages as dicts,
    with ``t`` [s]), ``safety`` (the runtime's events, :data:`SAFETY_TOPIC`), ``metadata`` (name -> map), ``topics`` (topic -> message count) and
    whether the file was ``complete`` (its footer read; False for a cut file, read up to
    its last whole chunk)."""

    columns: dict[str, np.ndarray]
    events: list[dict]
    metadata: dict[str, dict[str, str]]
    topics: dict[str, int] = field(default_factory=dict)
    complete: bool = False
    safety: list[dict] = field(default_factory=list)

    @property
    def scenario(self) -> dict | None:
        meta = self.metadata.get("scenario")
        return json.loads(meta["json"]) if meta else None

    @property
    def summary(self) -> dict | None:
        meta = self.metadata.get("summary")
        return json.loads(meta["json"]) if meta else None


def read_mcap(path: str | Path) -> McapContents:
    """Read a ``log.mcap`` with the ``mcap`` package's stream reader, record by record:
    a file cut short (a writer killed) is read up to its last whole chunk.

    Raises :class:`smcspo.errors.SmcspoError` when the file is not MCAP at all."""
    require_mcap()
    from mcap.exceptions import EndOfFile, McapError
    from mcap.records import Channel, Footer, Message, Metadata
    from mcap.stream_reader import StreamReader

    from smcspo.errors import SmcspoError

    topics: dict[int, str] = {}
    data: dict[str, list[list[float]]] = {}
    events: list[dict] = []
    safety: list[dict] = []
    metadata: dict[str, dict[str, str]] = {}
    counts: dict[str, int] = {}
    complete = False
    groups = {topic: (stems, joints) for topic, _, stems, joints in CHANNELS}
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
        if head != MAGIC[:len(head)]:
            raise SmcspoError(f"{path} is not an MCAP file")
        if len(head) < len(MAGIC):  # killed before it wrote its first bytes
            return McapContents({}, [], {}, {}, False)
        f.seek(0)
        reader = StreamReader(f, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Channel):
                    topics[rec.id] = rec.topic
                elif isinstance(rec, Message):
                    topic = topics.get(rec.channel_id, "")
                    counts[topic] = counts.get(topic, 0) + 1
                    msg = json.loads(rec.data)
                    if topic == EVENTS_TOPIC:
                        events.append({"t": rec.log_time * 1e-9, **msg})
                    elif topic == SAFETY_TOPIC:
                        safety.append(msg)
                    elif topic in groups:
                        stems, joints = groups[topic]
                        rows = data.setdefault(topic, [])
                        rows.append([msg["t"]] + [_nan(msg[s][j]) for s in stems for j in joints])
                elif isinstance(rec, Metadata):
                    metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Footer):
                    complete = True
        except (EndOfFile, McapError, struct.error, EOFError):
            pass  # cut short: everything up to the last whole record is kept
        if complete:  # the footer, and the magic bytes that close the file
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - len(MAGIC)))
            complete = f.read() == MAGIC
    columns: dict[str, np.ndarray] = {}
    declared = [t for t in groups if t in topics.values()]
    # whole periods only: a file cut between a period's messages drops that period
    n = min((len(data.get(t, ())) for t in declared), default=0)
    for topic in declared:
        stems, joints = groups[topic]
        block = np.asarray(data.get(topic, [])[:n], float).reshape(n, 1 + len(stems) * len(joints))
        columns.setdefault("t", block[:, 0])
        for i, name in enumerate(f"{s}.{j}" for s in stems for j in joints):
            columns[name] = block[:, 1 + i]
    order = column_names("/slave/hydraulic" in declared)
    columns = {c: columns[c] for c in order if c in columns}
    return McapContents(columns, events, metadata, counts, complete, safety)


def _nan(v) -> float:
    return math.nan if v is None else v
