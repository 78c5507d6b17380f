"""Keep numba's on-disk cache of compiled kernels consistent with all of their sources.

numba's cache (``cache=True``) keys a compiled kernel on its own source file only, but the
fused kernels compile in helpers from other modules (``body.world.act_kernel`` inlines
``kinematics.drive``, ``motor_map.write_program``, ``arena.distance_to_walls``, ...; the
closed loop's ``loop.fused.run_periods`` compiles in the body kernels and the busbice lane
kernel). After an edit to a helper, numba would keep loading the stale machine code. So at
import a digest of every source a kernel family depends on is compared with the one stored
beside its cache; when they differ, the family's cache files are deleted and numba
recompiles on first use.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path

PACKAGE = Path(__file__).parent


def refresh(dispatchers, sources: Iterable[Path], stems: Iterable[str], family: str) -> None:
    """Drop stale cache files of one kernel family (see the module docstring).

    dispatchers: numba dispatchers whose cache directories to check (their locations follow
    numba's own rules: ``__pycache__`` beside the source, or NUMBA_CACHE_DIR, or the user
    cache directory). sources: every file their machine code depends on. stems: the module
    names whose cache files (``stem.*.nbi``/``.nbc``) are deleted when stale. family: names
    the digest file. Never raises: a cache that cannot be checked is left alone.
    """
    stems = tuple(stems)
    try:
        h = hashlib.sha256()
        for path in sources:
            h.update(Path(path).read_bytes())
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
