"""The recorded master trajectory an operator replays (``operator.replay_csv``): reading
the CSV and refusing what cannot be replayed, naming the file, the column and the row.
"""

from __future__ import annotations

import re
import stat
from pathlib import Path
from typing import Any

import numpy as np

from smcspo.config.world import Replay
from smcspo.errors import ScenarioError
from smcspo.paper import JOINTS

REPLAY_TIME_COLUMN = "t"
REPLAY_ANGLE_PREFIX = "theta_m_deg."
#: Largest replay file read [bytes]: a recording of three joints at 1 kHz for several
#: hours.
MAX_REPLAY_BYTES = 256 * 2**20
#: Longest ``replay_csv`` path accepted [characters] (PATH_MAX of Linux).
MAX_PATH_CHARS = 4096
#: A column name shown in a refusal must look like one: the file may be anything, and
#: nothing else of its content is ever repeated.
_NAME_LIKE = re.compile(r"[A-Za-z_][A-Za-z0-9_.]{0,39}")


def _shown(path: Path) -> str:
    """A path as a refusal shows it: escaped, at most 160 characters."""
    text = repr(str(path))[1:-1]
    return text if len(text) <= 160 else text[:80] + "..." + text[-77:]


def _names_excerpt(cols: list[str]) -> str:
    """Up to five of ``cols`` that look like column names, quoted; the rest counted."""
    shown = [c for c in cols if _NAME_LIKE.fullmatch(c)][:5]
    rest = len(cols) - len(shown)
    text = ", ".join(repr(c) for c in shown)
    if rest:
        text += (", and " if text else "") + f"{rest} other{'s' if rest > 1 else ''}"
    return text


def load_replay_csv(csv_path: Any, base_dir: str | Path | None, file: str) -> Replay:
    """Read and check a recorded master trajectory (``operator.replay_csv``).

    The CSV has a column ``t`` (s, finite, >= 0, strictly increasing) and one or
    more columns ``theta_m_deg.<joint>`` (deg, finite).
    """
    key = "operator.replay_csv"
    expected = (f"a CSV file with a column {REPLAY_TIME_COLUMN!r} and columns "
                + ", ".join(repr(REPLAY_ANGLE_PREFIX + j) for j in JOINTS))
    if not isinstance(csv_path, str) or not csv_path:
        raise ScenarioError(file, key, f"must be a path (string), got {type(csv_path).__name__}")
    if "\x00" in csv_path or len(csv_path) > MAX_PATH_CHARS:
        raise ScenarioError(file, key, f"must be a file path of at most {MAX_PATH_CHARS} "
                                       "characters without NUL bytes")
    path = Path(csv_path)
    if not path.is_absolute():
        path = Path(base_dir if base_dir is not None else Path.cwd()) / path
    where = _shown(path)
    try:
        st = path.stat()
    except OSError as exc:
        raise ScenarioError(file, key, f"cannot open {where}: {exc.strerror or exc} (paths "
                                       "are relative to the scenario file's folder)") from None
    if not stat.S_ISREG(st.st_mode):
        raise ScenarioError(file, key, f"{where} is not a regular file; expected {expected}")
    if st.st_size == 0:
        raise ScenarioError(file, key, f"{where} is empty; expected {expected}")
    if st.st_size > MAX_REPLAY_BYTES:
        raise ScenarioError(file, key, f"{where} is {st.st_size / 2**20:.0f} MiB, more than "
                                       f"the {MAX_REPLAY_BYTES // 2**20} MiB a replay may be")
    import pandas as pd  # here, not at import: most scenarios replay nothing

    try:
        df = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError,
            OSError, ValueError) as exc:
        raise ScenarioError(file, key, f"{where}: cannot be read as {expected} "
                                       f"({type(exc).__name__})") from None

    allowed = [REPLAY_TIME_COLUMN] + [REPLAY_ANGLE_PREFIX + j for j in JOINTS]
    cols = [str(c) for c in df.columns]
    unknown = [c for c in cols if c not in allowed]
    if unknown:
        raise ScenarioError(file, key, f"{where}: columns not allowed ({_names_excerpt(unknown)}); "
                                       f"expected {expected}")
    if REPLAY_TIME_COLUMN not in cols:
        raise ScenarioError(file, key, f"{where}: missing the time column 't' (s)")
    joints = [c for c in cols if c != REPLAY_TIME_COLUMN]
    if not joints:
        raise ScenarioError(file, key, f"{where}: no angle column; give one or more of "
                                       + ", ".join(allowed[1:]))
    if len(df) == 0:
        raise ScenarioError(file, key, f"{where}: no data rows")

    arrays: dict[str, np.ndarray] = {}
    for c in cols:
        num = pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(num))
        if bad.size:
            r = int(bad[0])
            raise ScenarioError(file, key, f"{where}: column {c!r}, row {r + 1} is not a "
                                           "finite number")
        arrays[c] = num
    t = arrays[REPLAY_TIME_COLUMN]
    if t[0] < 0:
        raise ScenarioError(file, key, f"{where}: column 't', row 1: times must be >= 0")
    steps = np.flatnonzero(np.diff(t) <= 0)
    if steps.size:
        r = int(steps[0]) + 1
        raise ScenarioError(file, key, f"{where}: column 't', row {r + 1}: times must be "
                                       f"strictly increasing ({t[r]:g} follows {t[r - 1]:g})")
    return Replay(
        file=str(path),
        t=tuple(float(x) for x in t),
        theta_m_deg={c.removeprefix(REPLAY_ANGLE_PREFIX): tuple(float(x) for x in arrays[c])
                     for c in joints},
    )
