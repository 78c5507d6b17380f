"""Keep numba's on-disk cache of compiled kernels consistent with all of their sources.

numba's cache (``cache=True``) keys a compiled kernel on its own source file only, but the
kernels compile in helpers from other modules (the busbice and lif kernels inline
``models.electrode_sets.electrode_set``, and their lane kernels emit vector code through
``models.simd``; ``body.world.act_kernel`` inlines ``kinematics.drive``,
``motor_map.write_program``, ``arena.distance_to_walls``, ...; the closed loop's
``loop.fused.run_periods`` compiles in the body kernels and the busbice kernels). After an
edit to a helper, numba would keep loading the stale machine code. So at import each
module whose kernels compile in others calls :func:`refresh` with every source its kernels
depend on: a digest of them is compared with the one stored beside its cache, and when they
differ the module's cache files are deleted and numba recompiles on first use.

The calls are recorded in :data:`GUARDS`, so a family can build on another's sources
(:func:`sources_of`) and ``tests/test_kernel_cache.py`` can check every guard against the
modules the kernels actually reference.

:func:`is_cold` tells whether calling some kernels will compile them (nothing usable on
disk), so a front end can say so before a long silent pause.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

PACKAGE = Path(__file__).parent


@dataclass(frozen=True)
class Guard:
    """One kernel family's guard: ``sources``, every file its machine code depends on;
    ``stems``, the modules whose cache files are dropped when any of them changes."""

    sources: tuple[Path, ...]
    stems: tuple[str, ...]


#: family name -> its Guard, filled by :func:`refresh` as the kernel modules are imported.
GUARDS: dict[str, Guard] = {}


def module_path(dotted: str) -> Path:
    """The source file of a ``worminator`` module: ``"models.simd"`` -> .../models/simd.py."""
    return PACKAGE.joinpath(*dotted.split(".")).with_suffix(".py")


def sources_of(*families: str) -> list[Path]:
    """The sources of already guarded families (their modules must have been imported)."""
    return [p for f in families for p in GUARDS[f].sources]


def refresh(dispatchers, sources: Iterable[Path], stems: Iterable[str], family: str) -> None:
    """Drop stale cache files of one kernel family (see the module docstring).

    dispatchers: numba dispatchers whose cache directories to check (their locations follow
    numba's own rules: ``__pycache__`` beside the source, or NUMBA_CACHE_DIR, or the user
    cache directory). sources: every file their machine code depends on. stems: the module
    names whose cache files (``stem.*.nbi``/``.nbc``) are deleted when stale. family: names
    the digest file. Never raises: a cache that cannot be checked is left alone.
    """
    stems = tuple(stems)
    sources = tuple(dict.fromkeys(Path(p) for p in sources))  # duplicates dropped, order kept
    GUARDS[family] = Guard(sources, stems)
    try:
        h = hashlib.sha256()
        for path in sources:
            h.update(path.read_bytes())
        tag = h.hexdigest()
    except OSError:
        return
    dirs = set()
    for d in dispatchers:
        path = getattr(getattr(d, "_cache", None), "_cache_path", None)
        if path:
            dirs.add(Path(path))
    for cache_dir in dirs:
        try:
            stamp = cache_dir / f"worminator_{family}_kernels.sha256"
            if stamp.is_file() and stamp.read_text().strip() == tag:
                continue
            if cache_dir.is_dir():
                for m in stems:
                    for f in [*cache_dir.glob(f"{m}.*.nbi"), *cache_dir.glob(f"{m}.*.nbc")]:
                        f.unlink(missing_ok=True)
            cache_dir.mkdir(parents=True, exist_ok=True)
            stamp.write_text(tag + "\n")
        except OSError:
            continue


def is_cold(dispatchers) -> bool:
    """Whether calling one of ``dispatchers`` would compile it: it has nothing compiled in
    this process and numba's cache on disk holds no machine code of its current source for
    this CPU. False where that cannot be told (caching off, numba internals changed): a
    caller uses this only to warn that a pause is coming."""
    for d in dispatchers:
        try:
            if d.signatures:
                continue
            cache_file = getattr(getattr(d, "_cache", None), "_cache_file", None)
            if cache_file is None:
                continue
            index = cache_file._load_index()  # {} when missing, of another numba or stale
            magic = d.targetctx.codegen().magic_tuple()
            code = hashlib.sha256(d.py_func.__code__.co_code).hexdigest()
            if not any(key[1] == magic and key[2][0] == code for key in index):
                return True
        except Exception:  # noqa: BLE001 -- private numba API; never let a hint break a run
            continue
    return False


# ----------------------------------------------------------------------------------------
# Compiling in a child process. numba compiles one kernel at a time on one core, and a first
# run's kernels are independent until the period loop that calls them by address. So while
# this process compiles some, a child process compiles others into the same on-disk cache,
# on the second core; this process then loads them from there (issue 10: the first run).
# ----------------------------------------------------------------------------------------

#: set to "0" to compile every kernel in this process (the child is an optimisation only)
CHILD_ENV = "WORMINATOR_COMPILE_CHILD"


def argtypes_of(args: tuple) -> tuple:
    """The numba signature a by-address callee is compiled for, from the values (or, for
    views the caller makes, the numba types) passed to it: as ``kernel_calls.address_of``."""
    from numba import typeof
    from numba.core import types

    from worminator.kernel_calls import canonical

    return tuple(canonical(a if isinstance(a, types.Type) else typeof(a)) for a in args)


class ChildCompile:
    """A child process compiling (dispatcher, signature) jobs into numba's disk cache.

    :meth:`wait` returns once it is done (or failed: then whatever it did not write is
    compiled here on first use, as without a child; the result is the same machine code)."""

    def __init__(self, proc, n_jobs: int) -> None:
        self._proc, self.n_jobs = proc, n_jobs

    def wait(self) -> bool:
        """Block until the child exits; whether it compiled every job."""
        try:
            return self._proc.wait() == 0
        except OSError:
            return False


def child_can_compile(dispatcher) -> bool:
    """Whether a child process can compile ``dispatcher`` into the cache this one reads: a
    cached kernel of an importable worminator module (not a generated one's)."""
    import sys

    fn = getattr(dispatcher, "py_func", None)
    module = sys.modules.get(getattr(fn, "__module__", ""), None)
    return (fn is not None and fn.__module__.startswith("worminator.") and getattr(module, fn.__name__, None) is dispatcher
            and getattr(getattr(dispatcher, "_cache", None), "_cache_path", None) is not None)


def compile_in_child(jobs) -> ChildCompile | None:
    """Start compiling ``jobs`` ([(dispatcher, args)], args as for :func:`argtypes_of`) in a
    child process; None where nothing can be sent there: caching off, a kernel not importable
    by module and name (a generated one), nothing cold, or ``WORMINATOR_COMPILE_CHILD=0``.

    The child writes machine code for exactly these signatures to the cache this process
    reads (it inherits NUMBA_CACHE_DIR), so a later ``dispatcher.compile(sig)`` here loads
    it instead of compiling."""
    import os
    import pickle
    import subprocess
    import sys
    import tempfile

    if os.environ.get(CHILD_ENV, "1") == "0":
        return None
    payload = []
    for d, args in jobs:
        if not child_can_compile(d) or not is_cold([d]):
            continue
        fn = d.py_func
        try:
            payload.append((fn.__module__, fn.__name__, argtypes_of(args)))
        except Exception:  # noqa: BLE001 -- an untypable value: leave that kernel to this process
            continue
    if not payload:
        return None
    try:
        # the jobs go in a file, not down a pipe: writing them cannot wait on the child
        with tempfile.NamedTemporaryFile("wb", prefix="worminator-compile-", suffix=".pkl", delete=False) as f:
            pickle.dump(payload, f)
        code = "import sys; from worminator.kernel_cache import _child_main; _child_main(sys.argv[1])"
        proc = subprocess.Popen([sys.executable, "-c", code, f.name], stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except Exception:  # noqa: BLE001 -- no child: everything compiles here, as before
        return None
    return ChildCompile(proc, len(payload))


def _child_main(jobs_path: str) -> None:
    """The child of :func:`compile_in_child`: read the pickled jobs from ``jobs_path``
    (then delete it), compile each (numba's ``cache=True`` writes it to disk)."""
    import importlib
    import os
    import pickle

    with open(jobs_path, "rb") as f:
        jobs = pickle.load(f)
    os.unlink(jobs_path)
    for module, name, sig in jobs:
        getattr(importlib.import_module(module), name).compile(sig)
