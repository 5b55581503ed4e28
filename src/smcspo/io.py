"""Writing results: every file appears whole or not at all (write, then rename)."""

from __future__ import annotations

import json
import os
import re
import tempfile
from pathlib import Path
from typing import Any, Callable


#: Longest folder name :func:`output_slug` derives from a run's or a sweep's name.
SLUG_MAX = 64


def output_slug(name: str) -> str:
    """A folder name for a run or a sweep called ``name``, safe to put below ``runs/`` or
    ``sweeps/``: letters, digits, ``-``, ``_`` and ``.`` (anything else, path separators
    and NUL bytes included, becomes ``_``; a run of those marks becomes one ``_``), no
    leading dot or underscore (so no ``.`` or ``..`` segment and no hidden folder), at
    most :data:`SLUG_MAX` characters; ``"run"`` when nothing is left
    (``"paper/end-effector"`` -> ``paper_end-effector``)."""
    slug = re.sub(r"[^A-Za-z0-9._-]+", "_", str(name))
    slug = re.sub(r"[._-]{2,}", "_", slug).lstrip("._-")
    return slug[:SLUG_MAX].rstrip("._-") or "run"


def default_out(root: str, name: str) -> Path:
    """``root/<slug of name>``: the output folder of a run (``runs``) or a sweep
    (``sweeps``) given no ``--out`` (:func:`output_slug`)."""
    return Path(root) / output_slug(name)


def atomic_write(path: Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json(path: Path, obj: Any) -> Path:
    return atomic_write(path, lambda p: p.write_text(json.dumps(obj, indent=2, allow_nan=False) + "\n"))


def write_text(path: Path, text: str) -> Path:
    return atomic_write(path, lambda p: p.write_text(text))


def write_figure(path: Path, fig) -> Path:
    import matplotlib.pyplot as plt

    try:
        return atomic_write(path, lambda p: fig.savefig(p, dpi=120, format=Path(path).suffix[1:]))
    finally:
        plt.close(fig)


def write_table(path: Path, df) -> Path:
    """A DataFrame as Parquet or CSV, chosen by the suffix."""
    if Path(path).suffix == ".parquet":
        return atomic_write(path, lambda p: df.to_parquet(p, index=False))
    return atomic_write(path, lambda p: df.to_csv(p, index=False))


def write_run(result, out: Path, *, csv: bool = False, figures: bool = True) -> list[Path]:
    """Write a run's ``log.parquet`` (and ``log.csv``), ``summary.json``, ``scenario.json``
    and ``figures/*.png`` into ``out``; returns the paths written."""
    from smcspo.analysis.plots import KINDS, figure

    out = Path(out)
    df = result.to_pandas()
    written = [write_table(out / "log.parquet", df)]
    if csv:
        written.append(write_table(out / "log.csv", df))
    written.append(write_json(out / "summary.json", result.summary()))
    written.append(write_json(out / "scenario.json", result.scenario.to_dict()))
    if figures and result.time.size:
        for kind in KINDS:
            written.append(write_figure(out / "figures" / f"{kind}.png", figure(result, kind)))
    return written
