"""Where Numba caches the compiled kernels (a folder keyed by the kernels' source), and
the options of the hot kernels.

Numba's ``cache=True`` revalidates a cached function against its *own* file only, so a
kernel in ``sim/loop.py`` would keep running an old ``control/spo.py`` after an edit.
Keying the cache folder by a hash of every kernel source file makes any edit start a
fresh cache; inside it, a file's cache is found by its path in the package, not on
disk, so that installs of the same source share it (:func:`_install_locator`). A wheel
built with ``pip install .`` carries the kernels its build compiled (``setup.py``), which
:func:`seed_from_package` copies into the user cache when they fit this host. Imported by :mod:`smcspo.models`, :mod:`smcspo.control` and
:mod:`smcspo.world` before any kernel is defined; a ``NUMBA_CACHE_DIR`` set by the user is
respected.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path
from typing import Callable

import numba

_PACKAGE = Path(__file__).resolve().parent
_KERNEL_DIRS = ("models", "control", "world", "sim", "runtime")
#: Kernel source files outside those folders; this file too, whose compile flags
#: (:data:`NO_REFCOUNT`) the kernels take.
_KERNEL_FILES = ("identify.py", "hydraulic_params.py", "analysis/summary.py",
                 "_kernel_cache.py")


def source_hash() -> str:
    h = hashlib.sha256(numba.__version__.encode())
    files = [f for d in _KERNEL_DIRS for f in sorted((_PACKAGE / d).rglob("*.py"))]
    for f in files + [_PACKAGE / n for n in _KERNEL_FILES]:
        h.update(str(f.relative_to(_PACKAGE)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


#: The folder that holds the source-keyed cache folders (the user's NUMBA_CACHE_DIR, if set).
_BASE: Path | None = None


def configure() -> None:
    global _BASE, _SOURCE
    _SOURCE = source_hash()
    _install_locator()
    if os.environ.get("NUMBA_CACHE_DIR"):
        _BASE = Path(os.environ["NUMBA_CACHE_DIR"])
    else:
        _BASE = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "smcspo" / "numba"
        numba.config.CACHE_DIR = str(_BASE / _SOURCE)
    global SEEDED
    SEEDED = seed_from_package()


#: Whether :func:`configure` copied a wheel's precompiled kernels into the user cache.
SEEDED = False


def source_dir() -> Path:
    """The folder this source's kernels are cached in: ``<cache>/<source hash>/``, or
    ``$NUMBA_CACHE_DIR/smcspo-<source hash>/`` when the user set ``NUMBA_CACHE_DIR``."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(numba.config.CACHE_DIR) / f"smcspo-{_SOURCE}"
    return Path(numba.config.CACHE_DIR)


#: Where a wheel's build puts the kernels it compiled (``setup.py``): one folder per
#: source hash, with the :data:`MANIFEST` of what they were compiled for.
PACKAGED = _PACKAGE / "_kernels"
MANIFEST = "manifest.json"


def host_key() -> dict:
    """What a cached kernel is valid for, as Numba keys its cache: the kernels' source
    (:func:`source_hash`, Numba's version included), Python's version tag (the index
    file's name) and Numba's codegen key, the target triple and the CPU's name and
    features (``CPUCodegen.magic_tuple``, honouring ``NUMBA_CPU_NAME`` and
    ``NUMBA_CPU_FEATURES``)."""
    import sys

    import llvmlite.binding as ll
    from numba.core.codegen import get_host_cpu_features

    cfg = numba.config
    return {"source": _SOURCE, "numba": numba.__version__,
            "python": sys.implementation.cache_tag, "triple": ll.get_process_triple(),
            "cpu_name": cfg.CPU_NAME if cfg.CPU_NAME is not None else ll.get_host_cpu_name(),
            "cpu_features": (cfg.CPU_FEATURES if cfg.CPU_FEATURES is not None
                             else get_host_cpu_features())}


def seed_from_package(packaged: Path | None = None, target: Path | None = None) -> bool:
    """Copy the kernels a wheel's build compiled (``PACKAGED/<source hash>/``) into this
    source's user cache (``target``, default :func:`source_dir`), if they were compiled
    for this host (their manifest equals :func:`host_key`) and the user cache of this
    source holds no kernel yet; returns whether it copied.

    The copy, not the package's folder, is what Numba then reads and writes (a new
    signature adds to its index; site-packages may be read-only). A manifest of another
    CPU, Python or Numba, a missing or unreadable one, or a failed copy: nothing is
    copied and the kernels compile on first use as without a packaged cache (Numba
    itself would also pass over entries of another CPU, as it keys each by the CPU).
    ``SMCSPO_NO_PACKAGED_KERNELS=1`` in the environment: never copies (the first run
    compiles, as a benchmark of the cold start needs).
    """
    if os.environ.get("SMCSPO_NO_PACKAGED_KERNELS", "") not in ("", "0"):
        return False
    src = (PACKAGED if packaged is None else packaged) / _SOURCE
    target = source_dir() if target is None else target
    try:
        if not src.is_dir() or any(target.rglob("*.nbi")):
            return False
        if json.loads((src / MANIFEST).read_text()) != host_key():
            return False
        for f in src.rglob("*"):
            if f.is_file() and f.name != MANIFEST:
                dest = target / f.relative_to(src)
                dest.parent.mkdir(parents=True, exist_ok=True)
                tmp = dest.with_name(f".{dest.name}.{os.getpid()}")
                tmp.write_bytes(f.read_bytes())
                os.replace(tmp, dest)  # another process seeding at once writes the same
        return True
    except (OSError, ValueError):
        return False


def package_cache(dest: Path) -> Path:
    """Copy this source's user cache (:func:`source_dir`, filled by
    :func:`smcspo.warmup.warmup`) to ``dest/<source hash>/`` with its manifest
    (:func:`host_key`): what a wheel's build ships (``setup.py``); returns the folder."""
    import shutil

    out = Path(dest) / _SOURCE
    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(source_dir(), out,
                    ignore=shutil.ignore_patterns(".*", "compile_times.json"))
    (out / MANIFEST).write_text(json.dumps(host_key(), indent=1, sort_keys=True) + "\n")
    return out


#: :func:`source_hash` of this install, set by :func:`configure`.
_SOURCE = ""


def _install_locator() -> None:
    """Put :class:`_PackageLocator` first among Numba's cache locators (once)."""
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    UserProvidedCacheLocator = (getattr(caching, "UserProvidedCacheLocator", None)
                                or getattr(caching, "_UserProvidedCacheLocator", None))
    if impl is None or UserProvidedCacheLocator is None:
        return  # Numba's internals differ: its own path-keyed cache stays

    class _PackageLocator(UserProvidedCacheLocator):
        """The cache folder of a kernel file of this package, keyed by the file's path
        inside the package rather than by its absolute path (Numba's own locator hashes
        the folder's absolute path), so that every install of the same source (another
        virtual environment, a reinstall, another checkout) shares one compile.

        The cache stays correct: the folder is :func:`source_hash`'s (every kernel
        file's content and Numba's version), Numba checks each file's content hash
        (its source stamp) and keys each overload by its signature, the CPU's name
        and features and the function's bytecode; the index file's name holds the
        Python version.
        """

        def __init__(self, py_func, py_file):
            super().__init__(py_func, py_file)
            rel = Path(py_file).resolve().relative_to(_PACKAGE).parent
            where = "_".join(("smcspo",) + rel.parts)
            # a user's NUMBA_CACHE_DIR has no source-keyed folder: add one
            self._cache_path = os.path.join(source_dir(), where)

        @classmethod
        def from_function(cls, py_func, py_file):
            try:
                Path(py_file).resolve().relative_to(_PACKAGE)
            except (ValueError, OSError):
                return None  # not this package's: Numba's locators decide
            return super().from_function(py_func, py_file)

    classes = impl._locator_classes
    if not any(getattr(c, "__qualname__", "").endswith("_PackageLocator") for c in classes):
        classes.insert(0, _PackageLocator)


configure()


def cache_dir() -> str:
    """The folder Numba caches the kernels in (this source's, or the user's
    ``NUMBA_CACHE_DIR``)."""
    return str(numba.config.CACHE_DIR or _BASE)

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

# No kernel takes ``fastmath`` licences (contraction to FMA, reassociation, ...), so that
# a log is the same bits whatever the order of compiles and the cache (docs/performance.md,
# "Deterministic logs"). A non-inlined kernel is compiled once on its own and again into
# every caller's module (as a ``linkonce_odr`` copy that LLVM optimises once more with the
# caller), and a process runs the first definition of its symbol it loaded: the
# standalone one if it was compiled or loaded before the caller, else the caller's copy.
# With strict IEEE arithmetic LLVM must give every copy the same results; with fast-math
# licences each optimisation may round differently. (A licence set is also hashed into
# the symbol's name in ``set`` order, which ``PYTHONHASHSEED`` changes per process, so
# whether two copies shared a name varied from run to run.) Numba-level inlining
# (``inline="always"``) is not affected: the inlined code takes its caller's flags.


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
    sig = argument_types(args)
    if sig not in dispatcher.overloads:
        dispatcher.compile(sig)
    cres = dispatcher.overloads.get(sig)
    return getattr(cres, "entry_point", None) or dispatcher


def argument_types(args: tuple) -> tuple:
    """The Numba types of a call's arguments: the signature the dispatcher compiles."""
    from numba import typeof

    return tuple(typeof(a, numba.core.typing.typeof.Purpose.argument) for a in args)


#: Seconds a cold compile takes when none was measured on this machine yet, by kernel and
#: slave model (a quiet 2-core Xeon: the README's figures).
COMPILE_ESTIMATE_S = {"run:identified": 7.0, "run:hydraulic": 10.0,
                      "step_period:identified": 3.0, "step_period:hydraulic": 3.0}


def needs_compile(dispatcher, sig: tuple) -> bool:
    """Whether calling ``dispatcher`` with the types ``sig`` compiles: the overload is
    neither in memory nor in Numba's cache on disk (read from Numba's cache index; False
    if that cannot be read, so that nothing is announced wrongly)."""
    if sig in dispatcher.overloads:
        return False
    try:
        cache = dispatcher._cache
        if not getattr(cache, "_enabled", False):
            return True
        key = cache._index_key(sig, dispatcher.targetctx.codegen())
        return key not in cache._cache_file._load_index()
    except Exception:  # Numba's internals differ: say nothing rather than guess
        return False


def _times_file() -> Path | None:
    return None if _BASE is None else _BASE / "compile_times.json"


def compile_estimate(kind: str) -> float:
    """Seconds the cold compile of ``kind`` (``"run:hydraulic"``, ...) took when last
    measured on this machine, else :data:`COMPILE_ESTIMATE_S`'s figure."""
    try:
        return float(json.loads(_times_file().read_text())[kind])  # type: ignore[union-attr]
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return COMPILE_ESTIMATE_S.get(kind, 10.0)


def _record(kind: str, seconds: float) -> None:
    path = _times_file()
    if path is None:
        return
    try:
        times = json.loads(path.read_text())
        times = times if isinstance(times, dict) else {}
    except (OSError, ValueError):
        times = {}
    times[kind] = round(seconds, 1)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}")
        tmp.write_text(json.dumps(times, sort_keys=True))
        os.replace(tmp, path)
    except OSError:  # a read-only cache: the estimate stays the default
        pass


def prepare(dispatcher, args: tuple, kind: str,
            announce: Callable[[str], None] | None = None) -> tuple[float, bool]:
    """Compile ``dispatcher`` for the types of ``args`` (or load it from the cache) before
    it is called, so that the call's time is the kernel's alone.

    A cold compile is announced first through ``announce`` (``"compiling kernels, first
    run only, about N s"``, N as last measured here for ``kind``) and its time recorded
    for the next estimate. Returns ``(seconds, compiled)``: the time spent compiling or
    loading (0 if the overload was in memory) and whether it was compiled.

    A ``(dispatcher, kind)`` prepared once in this process is not typed again: typing
    the records' dtypes costs about 8 ms a call, half a short run's kernel time, and a
    kind's arguments always have the same types (a new signature would still compile on
    the call, unannounced).
    """
    key = (id(dispatcher), kind)
    if key in _PREPARED:
        return 0.0, False
    sig = argument_types(args)
    if sig in dispatcher.overloads:
        _PREPARED.add(key)
        return 0.0, False
    cold = needs_compile(dispatcher, sig)
    if cold and announce is not None:
        announce(f"compiling kernels, first run only, about {compile_estimate(kind):.0f} s "
                 "(then cached)")
    t0 = time.perf_counter()
    dispatcher.compile(sig)
    seconds = time.perf_counter() - t0
    if cold:
        _record(kind, seconds)
    _PREPARED.add(key)
    return seconds, cold


#: ``(id(dispatcher), kind)`` pairs :func:`prepare` has compiled or found in this process.
_PREPARED: set[tuple[int, str]] = set()
