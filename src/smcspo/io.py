"""Writing results: every file appears whole or not at all (write, then rename), and a
run's folder appears whole or not at all (:class:`OutputFolder`)."""

from __future__ import annotations

import errno
import fcntl
import json
import math
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Any, Callable

import numpy as np

from smcspo.errors import SmcspoError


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
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it over ``path``.

    The file gets the mode a plain ``open(path, "w")`` would give it (``0o666`` less the
    umask, 0644 typically), not the temporary file's 0600."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
    finally:
        os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


#: The key under which :func:`write_json` lists the values it wrote as null.
NON_FINITE_KEY = "non_finite_as_null"


def json_safe(obj: Any, path: str = "", found: list[str] | None = None) -> Any:
    """``obj`` with NaN and infinities as ``None`` (JSON has no such numbers) and NumPy
    scalars as Python's; the dotted keys of the values replaced are appended to
    ``found``."""
    if isinstance(obj, dict):
        return {k: json_safe(v, f"{path}.{k}" if path else str(k), found)
                for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v, f"{path}[{i}]", found) for i, v in enumerate(obj)]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        if found is not None:
            found.append(path)
        return None
    return obj


def write_json(path: Path, obj: Any) -> Path:
    """``obj`` as JSON, whole or not at all; non-finite numbers are written as null and,
    in a mapping, named under :data:`NON_FINITE_KEY`."""
    found: list[str] = []
    safe = json_safe(obj, found=found)
    if found and isinstance(safe, dict):
        safe[NON_FINITE_KEY] = found
    return atomic_write(path, lambda p: p.write_text(json.dumps(safe, indent=2, allow_nan=False) + "\n"))


def write_text(path: Path, text: str) -> Path:
    return atomic_write(path, lambda p: p.write_text(text))


def write_figure(path: Path, fig, *, also: tuple[str, ...] = ()) -> Path:
    """Save ``fig`` to ``path`` in the format its suffix names (``png``, ``svg``, ``pdf``),
    and beside it in each format of ``also`` (the same name with that suffix); close the
    figure; returns ``path``."""
    import matplotlib.pyplot as plt

    path = Path(path)
    try:
        for p_out in (path, *(path.with_name(f"{path.stem}.{fmt}") for fmt in also
                              if fmt != path.suffix[1:])):
            atomic_write(p_out, lambda p, fmt=p_out.suffix[1:]: fig.savefig(p, dpi=120, format=fmt))
        return path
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


class OutputError(SmcspoError):
    """An output folder that cannot be written (exit 2): it names the folder and why."""

    exit_code = 2


class OutputFolder:
    """A run's output folder, written as a whole: ``with OutputFolder(out) as tmp:``.

    On entry (before the run, so that a bad ``--out`` costs nothing): ``out`` must be a
    folder or not exist, below folders that can be made, in a writable place (checked
    with ``os.access`` on the nearest existing folder: a read-only file system or
    missing permission is refused at once); a lock (``.<name>.lock`` beside
    it, held for the whole run) refuses a second run on the same folder; leftovers of
    interrupted runs (``.<name>.part-*``) are removed. The caller writes into ``tmp``, a
    hidden sibling. On a clean exit ``tmp`` takes ``out``'s place (the previous run is
    moved aside, then removed); on an error ``tmp`` is removed and ``out`` is untouched,
    and an ``OSError`` (a full or read-only disk) becomes :class:`OutputError`.
    """

    def __init__(self, out: str | Path):
        self.out = Path(out)
        self._lock_fd: int | None = None
        self.tmp: Path | None = None

    def _fail(self, why: str) -> OutputError:
        return OutputError(f"cannot write the output folder {self.out}: {why}")

    def __enter__(self) -> Path:
        out = self.out
        if out.exists() and not out.is_dir():
            raise self._fail("it exists and is not a folder")
        ancestor = _existing_ancestor(out.parent)
        if not ancestor.is_dir():
            raise self._fail(f"{ancestor} is not a folder")
        if not os.access(ancestor, os.W_OK | os.X_OK):
            raise self._fail(f"{ancestor} is not writable (a read-only file system, or no "
                             "write permission)")
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise self._fail(exc.strerror or str(exc)) from None
        lock = out.parent / f".{out.name}.lock"
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise self._fail(exc.strerror or str(exc)) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise self._fail("another run is writing it (wait for it, or choose "
                                 "another --out)") from None
            raise self._fail(exc.strerror or str(exc)) from None
        self._lock_fd = fd
        for stale in out.parent.glob(f".{out.name}.part-*"):
            shutil.rmtree(stale, ignore_errors=True)
        try:
            self.tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.part-", dir=out.parent))
        except OSError as exc:
            self._release()
            raise self._fail(exc.strerror or str(exc)) from None
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> bool:
        try:
            if exc_type is None:
                self._swap()
            else:
                shutil.rmtree(self.tmp, ignore_errors=True)
                if isinstance(exc, OSError):
                    raise self._fail(f"{exc.strerror or exc}; the previous run's folder is "
                                     "untouched") from None
        finally:
            self._release()
        return False

    def _swap(self) -> None:
        out, tmp = self.out, self.tmp
        os.chmod(tmp, 0o777 & ~_umask())
        old = None
        if out.exists():
            # under the lock no other run uses this name; a crash leaves it to the
            # next run's clean-up of ``.<name>.part-*``
            old = out.parent / f".{out.name}.part-old-{os.getpid()}"
            shutil.rmtree(old, ignore_errors=True)
            os.replace(out, old)
        try:
            os.replace(tmp, out)
        except OSError as exc:
            if old is not None:
                os.replace(old, out)
            shutil.rmtree(tmp, ignore_errors=True)
            raise self._fail(exc.strerror or str(exc)) from None
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def _release(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None


def _existing_ancestor(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (where new folders would be made)."""
    path = Path(os.path.abspath(path))
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
