"""Where Numba caches the compiled kernels (a folder keyed by the kernels' source), and
the options of the hot kernels.

Numba's ``cache=True`` revalidates a cached function against its *own* file only, so a
kernel in ``sim/loop.py`` would keep running an old ``control/spo.py`` after an edit.
Keying the cache folder by a hash of every kernel source file makes any edit start a
fresh cache. Imported by :mod:`smcspo.models`, :mod:`smcspo.control` and
:mod:`smcspo.world` before any kernel is defined; a ``NUMBA_CACHE_DIR`` set by the user is
respected.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

_PACKAGE = Path(__file__).resolve().parent
_KERNEL_DIRS = ("models", "control", "world", "sim")


def source_hash() -> str:
    h = hashlib.sha256(numba.__version__.encode())
    for d in _KERNEL_DIRS:
        for f in sorted((_PACKAGE / d).glob("*.py")):
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def configure() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "smcspo" / "numba"
    numba.config.CACHE_DIR = str(base / source_hash())


configure()

#: Numba options of the per-period kernels, which allocate nothing: no NRT reference
#: counting. Numba increfs and decrefs (atomically) every array it passes to a function
#: that is not inlined and every view it makes, which in a 1 kHz loop costs more than the
#: arithmetic (docs/performance.md). A kernel so
#: marked cannot allocate or return a new array (Numba refuses it at compile time); the
#: arrays it is given belong to its caller for the whole call. Each kernel carries the
#: option itself: Numba compiles an unmarked callee with its first caller's setting and
#: keys the result by signature only, so a helper first called from Python would keep
#: its reference counting inside the loop.
NO_REFCOUNT = {"_nrt": False}

#: Floating-point licences of the identified slave's RK4 in contact: fused multiply-add,
#: reassociation, reciprocal multiplication; no "nnan"/"ninf", so non-finite states still
#: reach the divergence check.
FAST = {"contract", "reassoc", "nsz", "arcp"}


def entry_point(dispatcher, args: tuple):
    """The compiled function of ``dispatcher`` for the types of ``args``, callable from
    Python without the per-call type dispatch.

    Numba's dispatcher infers the type of every argument at every call, which for the
    record arrays of the stations costs several times a period's arithmetic. A caller
    that calls a kernel again and again with arguments of the same types (the same
    arrays, scalars of the same kind) calls the compiled function directly instead.
    Compiles (or loads from the cache) on first use; falls back to the dispatcher if
    Numba keeps no such entry.
    """
    from numba import typeof

    sig = tuple(typeof(a, numba.core.typing.typeof.Purpose.argument) for a in args)
    if sig not in dispatcher.overloads:
        dispatcher.compile(sig)
    cres = dispatcher.overloads.get(sig)
    return getattr(cres, "entry_point", None) or dispatcher
