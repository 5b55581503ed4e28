"""``smcspo export RUN_DIR --format mcap|csv|parquet``: a run folder's log in another format.

The log is read from the folder's ``log.parquet`` or, if it has none (a run recorded in
MCAP only), its ``log.mcap`` (:func:`smcspo.logs.read_mcap`); the output is written whole
or not at all (:func:`smcspo.io.atomic_write`), by default into the run folder as
``log.<format>``. An MCAP export carries what ``--mcap`` writes: the scenario
(``scenario.json``) as metadata, the events, and the summary (``summary.json``); and, for
a ``teleop`` run, its ``events.jsonl`` on the ``/safety`` channel.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from smcspo.errors import SmcspoError

__all__ = ["FORMATS", "add_cli", "export"]

#: Formats a run folder's log is exported to.
FORMATS = ("mcap", "csv", "parquet")
#: Rows converted at a time from Parquet (its row groups are read one by one).
_BATCH = 1 << 16


def _read_json(path: Path) -> dict | None:
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise SmcspoError(f"cannot read {path}: {exc}") from None


def _batches(run: Path):
    """The run's log, as dicts of column arrays (``t`` and ``<stem>.<joint>``), in order;
    and where it came from."""
    parquet, mcap = run / "log.parquet", run / "log.mcap"
    if parquet.exists():
        import pyarrow.parquet as pq

        try:
            f = pq.ParquetFile(parquet)
        except Exception as exc:  # pyarrow raises its own ArrowInvalid, OSError...
            raise SmcspoError(f"cannot read {parquet}: {exc}") from None

        def gen():
            for batch in f.iter_batches(batch_size=_BATCH):
                yield {name: col.to_numpy(zero_copy_only=False)
                       for name, col in zip(batch.schema.names, batch.columns)}
        return parquet, gen()
    if mcap.exists():
        from smcspo.logs.mcap_log import read_mcap

        contents = read_mcap(mcap)
        if not contents.complete:
            print(f"smcspo: warning: {mcap} was cut short (its writer was stopped); "
                  f"exporting the {len(contents.columns.get('t', ()))} periods it holds",
                  file=sys.stderr)
        return mcap, iter([contents.columns])
    raise SmcspoError(f"{run} holds no run log (log.parquet or log.mcap)")


def export(run: str | Path, fmt: str, out: str | Path | None = None) -> Path:
    """Write the log of the run folder ``run`` as ``fmt`` (:data:`FORMATS`) to ``out``
    (default ``run/log.<fmt>``); returns the path written."""
    from smcspo.io import atomic_write

    run = Path(run)
    if fmt not in FORMATS:
        raise SmcspoError(f"export format {fmt!r}: expected one of {', '.join(FORMATS)}")
    if not run.is_dir():
        raise SmcspoError(f"{run} is not a run folder")
    out = Path(out) if out else run / f"log.{fmt}"
    source, batches = _batches(run)
    if out.resolve() == source.resolve():
        raise SmcspoError(f"{out} is the log being exported; choose another --out")
    if fmt == "mcap":
        write = _mcap_writer(run, batches)
    elif fmt == "csv":
        def write(tmp: Path) -> None:
            import pandas as pd

            for i, cols in enumerate(batches):
                pd.DataFrame(cols).to_csv(tmp, mode="w" if i == 0 else "a", header=i == 0,
                                          index=False)
    else:
        def write(tmp: Path) -> None:
            import pyarrow as pa
            import pyarrow.parquet as pq

            writer = None
            try:
                for cols in batches:
                    table = pa.table(cols)
                    writer = writer or pq.ParquetWriter(tmp, table.schema)
                    writer.write_table(table)
            finally:
                if writer is not None:
                    writer.close()
    return atomic_write(out, write)


def _mcap_writer(run: Path, batches):
    from smcspo.config.scenario import Scenario
    from smcspo.logs.mcap_log import McapLog, require_mcap

    require_mcap()
    raw = _read_json(run / "scenario.json")
    if raw is None:
        raise SmcspoError(f"{run} has no scenario.json (an MCAP log carries the scenario)")
    try:
        sc = Scenario.model_validate(raw)
    except ValueError as exc:
        raise SmcspoError(f"{run / 'scenario.json'} is not a valid scenario: {exc}") from None
    summary = _read_json(run / "summary.json")

    def write(tmp: Path) -> None:
        first = next(batches, None)
        hydraulic = first is not None and "p1_bar.link2" in first
        with McapLog(tmp, sc, hydraulic=hydraulic) as log:
            for cols in ([first] if first is not None else []):
                log.write(cols)
            for cols in batches:
                log.write(cols)
            for event in _runtime_events(run):
                log.safety_event(event)
            log.close(summary)
    return write


def _runtime_events(run: Path) -> list[dict]:
    """The run's ``events.jsonl`` (a ``teleop`` run's state changes, faults and
    refusals), in time order; none for a run without it. A line cut by a kill is skipped."""
    path = run / "events.jsonl"
    if not path.exists():
        return []
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            e = json.loads(line)
        except ValueError:
            continue
        if isinstance(e, dict) and "t" in e:
            out.append(e)
    return sorted(out, key=lambda e: float(e["t"]))


def _cli(args: argparse.Namespace) -> int:
    path = export(args.run, args.format, args.out)
    print(f"wrote {path}", file=sys.stderr)
    return 0


def add_cli(sub) -> None:
    """Register ``smcspo export RUN_DIR --format mcap|csv|parquet [--out FILE]``."""
    from smcspo.cli import examples

    p = sub.add_parser("export", help="convert a run folder's log to MCAP, CSV or Parquet",
                       description="Convert the log of a run folder (from simulate, teleop or "
                                   "one run of a sweep) to another format. The log is read "
                                   "from log.parquet, or log.mcap when there is no Parquet "
                                   "log; an MCAP export also carries the scenario, the "
                                   "events and the summary.",
                       **examples("smcspo export runs/paper_end-effector-contact --format mcap",
                                  "smcspo export runs/x --format csv --out x.csv"))
    p.add_argument("run", help="a run folder (holding log.parquet or log.mcap)")
    p.add_argument("--format", required=True, choices=FORMATS, help="the format to write")
    p.add_argument("--out", help="the file to write (default RUN/log.<format>)")
    p.set_defaults(handler=_cli)
