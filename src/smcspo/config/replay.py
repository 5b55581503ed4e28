"""The recorded master trajectory an operator replays (``operator.replay_csv``): reading
the CSV and refusing what cannot be replayed, naming the file, the column and the row.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from smcspo.config.world import Replay
from smcspo.errors import ScenarioError
from smcspo.paper import JOINTS

REPLAY_TIME_COLUMN = "t"
REPLAY_ANGLE_PREFIX = "theta_m_deg."


def load_replay_csv(csv_path: Any, base_dir: str | Path | None, file: str) -> Replay:
    """Read and check a recorded master trajectory (``operator.replay_csv``).

    The CSV has a column ``t`` (s, finite, >= 0, strictly increasing) and one or
    more columns ``theta_m_deg.<joint>`` (deg, finite).
    """
    key = "operator.replay_csv"
    if not isinstance(csv_path, str) or not csv_path:
        raise ScenarioError(file, key, f"must be a path (string), got {csv_path!r}")
    path = Path(csv_path)
    if not path.is_absolute():
        path = Path(base_dir if base_dir is not None else Path.cwd()) / path
    if not path.is_file():
        raise ScenarioError(file, key, f"CSV file not found: {path} (paths are relative to "
                                       "the scenario file's folder)")
    try:
        df = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError,
            OSError, ValueError) as exc:
        raise ScenarioError(file, key, f"{path}: cannot read the CSV: {exc}") from None

    allowed = [REPLAY_TIME_COLUMN] + [REPLAY_ANGLE_PREFIX + j for j in JOINTS]
    cols = [str(c) for c in df.columns]
    for c in cols:
        if c not in allowed:
            raise ScenarioError(file, key, f"{path}: unknown column {c!r}; allowed columns: "
                                           + ", ".join(allowed))
    if REPLAY_TIME_COLUMN not in cols:
        raise ScenarioError(file, key, f"{path}: missing the time column 't' (s)")
    joints = [c for c in cols if c != REPLAY_TIME_COLUMN]
    if not joints:
        raise ScenarioError(file, key, f"{path}: no angle column; give one or more of "
                                       + ", ".join(allowed[1:]))
    if len(df) == 0:
        raise ScenarioError(file, key, f"{path}: no data rows")

    arrays: dict[str, np.ndarray] = {}
    for c in cols:
        num = pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(num))
        if bad.size:
            r = int(bad[0])
            raise ScenarioError(file, key, f"{path}: column {c!r}, row {r + 1}: "
                                           f"{df[c].iloc[r]!r} is not a finite number")
        arrays[c] = num
    t = arrays[REPLAY_TIME_COLUMN]
    if t[0] < 0:
        raise ScenarioError(file, key, f"{path}: column 't', row 1: times must be >= 0")
    steps = np.flatnonzero(np.diff(t) <= 0)
    if steps.size:
        r = int(steps[0]) + 1
        raise ScenarioError(file, key, f"{path}: column 't', row {r + 1}: times must be "
                                       f"strictly increasing ({t[r]:g} follows {t[r - 1]:g})")
    return Replay(
        file=str(path),
        t=tuple(float(x) for x in t),
        theta_m_deg={c.removeprefix(REPLAY_ANGLE_PREFIX): tuple(float(x) for x in arrays[c])
                     for c in joints},
    )
