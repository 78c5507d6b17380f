"""Generated kernel modules: where their source files live and how they are imported.

The composer (:mod:`worminator.engine.composer`, a neuron model's kernels) and the sensor
composer (:mod:`worminator.body.sensors.compose`, a sensing kernel and the closed loop's
period kernel built on it) generate Python source for numba. Each source is written to a
file named by a digest of everything that went into it and imported from there, so numba's
``cache=True`` caches its machine code beside it like any other module's: a user compiles
only what they run, once.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import tempfile
from pathlib import Path
from types import ModuleType


def kernel_dir(name: str, *, env_subdir: str = "") -> Path:
    """A writable folder for generated kernels called ``name``: ``$WORMINATOR_KERNEL_DIR``
    (its ``env_subdir``), else ``~/.cache/worminator/<name>``, else one in the temporary
    directory (``worminator-<name>-<uid>``), else a fresh temporary folder."""
    env = os.environ.get("WORMINATOR_KERNEL_DIR")
    candidates = [Path(env) / env_subdir] if env else []
    uid = os.getuid() if hasattr(os, "getuid") else 0
    candidates += [Path.home() / ".cache" / "worminator" / name,
                   Path(tempfile.gettempdir()) / f"worminator-{name}-{uid}"]
    for d in candidates:
        try:
            d.mkdir(parents=True, exist_ok=True)
            if os.access(d, os.W_OK):
                return d
        except OSError:
            continue
    return Path(tempfile.mkdtemp(prefix=f"worminator-{name}-"))


def import_source(path: Path, source: str, module_name: str, attrs: dict) -> ModuleType:
    """Write ``source`` to ``path`` (unless it already holds it) and import it as
    ``module_name`` with ``attrs`` set on the module before its code runs (the compiled
    functions the generated code calls)."""
    if not path.is_file() or path.read_text() != source:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(source)
        os.replace(tmp, path)  # atomic: a concurrent process reads a whole file
    return import_file(path, module_name, attrs)


def import_file(path: Path, module_name: str, attrs: dict | None = None) -> ModuleType:
    """Import the Python file ``path`` as ``module_name`` (in ``sys.modules``, so that
    numba's cached kernels of the file find their module by that name), with ``attrs`` set
    on the module before its code runs. Whatever the file's code raises is raised again,
    with the half-made module taken out of ``sys.modules``."""
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    for k, v in (attrs or {}).items():
        setattr(module, k, v)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(module_name, None)
        raise
    return module
