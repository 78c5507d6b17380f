"""Keep numba's on-disk cache of the body kernels consistent with their sources.

numba's cache (``cache=True``) keys a compiled kernel on its own source file only, but the
fused kernels inline helpers from the other body modules (``world.act_kernel`` compiles in
``kinematics.drive``, ``motor_map.write_program``, ``arena.distance_to_walls``, ...). After
an edit to a helper, numba would keep loading the stale machine code. So at import a digest
of every body kernel source is compared with the one stored beside the cache; when they
differ, the body's cache files are deleted and numba recompiles on first use.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

#: the modules whose njit functions compile into one another.
KERNEL_MODULES = ("arena", "kinematics", "motor_map", "scanner", "sensor_map", "streams", "world")
_DIGEST_FILE = "worminator_body_kernels.sha256"


def refresh(dispatchers) -> None:
    """Drop stale cache files of the body kernels (see the module docstring).

    ``dispatchers``: numba dispatchers whose cache directories to check (their locations
    follow numba's own rules: ``__pycache__`` beside the source, or NUMBA_CACHE_DIR, or the
    user cache directory). Never raises: a cache that cannot be checked is left alone.
    """
    here = Path(__file__).parent
    try:
        h = hashlib.sha256()
        for m in KERNEL_MODULES:
            h.update((here / f"{m}.py").read_bytes())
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
            stamp = cache_dir / _DIGEST_FILE
            if stamp.is_file() and stamp.read_text().strip() == tag:
                continue
            if cache_dir.is_dir():
                for m in KERNEL_MODULES:
                    for f in [*cache_dir.glob(f"{m}.*.nbi"), *cache_dir.glob(f"{m}.*.nbc")]:
                        f.unlink(missing_ok=True)
            cache_dir.mkdir(parents=True, exist_ok=True)
            stamp.write_text(tag + "\n")
        except OSError:
            continue
