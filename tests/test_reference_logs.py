"""Every built-in scenario gives the log the code before the stations redesign gave.

``tests/reference/log_fingerprints.npz`` was written by that code
(``tests/reference/log_fingerprints.py``): per case the SHA-256 of the log's bytes, each
column's peak and every 50th row. A log is expected bit-identical; where it is not, every
stored row must agree within ``REL_TOL`` of its column's peak, plus ``ABS_TOL``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "reference"))
import log_fingerprints as lf  # noqa: E402

STORE = Path(__file__).parent / "reference" / "log_fingerprints.npz"
#: Largest difference of a stored row from the reference, relative to its column's peak.
REL_TOL = 1e-7
#: Plus this absolute difference [SI units of the log: rad, N m]: the round-off of a
#: column that is zero but for it (a master at rest with no reflected force:
#: ``tau_h`` peaks at 3e-12 N m in ``examples/disturbance-pole-placement``, and another
#: CPU's code generation moves it by 7e-14). 1e-10 is the round-off of a 500 N m torque
#: summed over some 1e4 periods, and far below any physical signal of the logs.
ABS_TOL = 1e-10


#: Built-in scenarios added after the store was written, named one by one: no log of the
#: code before to compare with until their fingerprints are added to the store.
NOT_IN_STORE: tuple[str, ...] = ()


@pytest.fixture(scope="module")
def store():
    with np.load(STORE) as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize("label", list(lf.cases()))
def test_log_is_the_reference(store, label):
    name, overrides = lf.cases()[label]
    ref = {k.split("|", 1)[1]: v for k, v in store.items() if k.startswith(label + "|")}
    if not ref and label in NOT_IN_STORE:
        pytest.skip(f"{label!r} is newer than the store: no fingerprint yet")
    assert ref, f"no stored fingerprint for {label!r}"
    fp = lf.fingerprint(lf.run_case(name, overrides))
    assert tuple(fp["shape"]) == tuple(ref["shape"])
    if str(fp["sha256"]) == str(ref["sha256"]):
        return
    assert np.array_equal(np.isnan(fp["rows"]), np.isnan(ref["rows"]))
    # each row's difference in units of what it may differ by (REL_TOL of the peak + ABS_TOL)
    dev = np.nanmax(np.abs(fp["rows"] - ref["rows"]) / (REL_TOL * ref["peak"] + ABS_TOL))
    assert dev <= 1.0, (f"{label}: not bit-identical, largest deviation {dev:.2g} times "
                        f"REL_TOL of the peak + ABS_TOL")
