"""The numba cache guard covers every module compiled into a kernel, and the cold-cache
check tells a cached kernel from one that must compile."""

from __future__ import annotations

import ast
import importlib
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest
from numba.core.registry import CPUDispatcher
from numba.extending import _Intrinsic

from worminator import kernel_cache


def _kernel_modules() -> list[str]:
    """Every module of the package that declares cached numba kernels, found in the tree
    (so a kernel module added later is checked without anyone listing it)."""
    pkg = Path(kernel_cache.__file__).parent
    return sorted("worminator." + ".".join(p.relative_to(pkg).with_suffix("").parts)
                  for p in pkg.rglob("*.py") if _declares_cached_kernel(p))


def _declares_cached_kernel(path: Path) -> bool:
    """Whether a module-level function of ``path`` is decorated ``@...jit(..., cache=True)``
    (decorators only: a code generator's template text that mentions it does not count)."""
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.FunctionDef):
            continue
        for deco in node.decorator_list:
            if (isinstance(deco, ast.Call) and ast.unparse(deco.func).endswith("jit")
                    and any(k.arg == "cache" and isinstance(k.value, ast.Constant) and k.value.value is True
                            for k in deco.keywords)):
                return True
    return False


KERNEL_MODULES = _kernel_modules()


def _origin(module: str, name: str, seen=None) -> set[str]:
    """The worminator modules a module-level ``name`` of ``module`` comes from: where it is
    imported from (followed to where it is defined), or the module itself and whatever its
    assignment's right-hand side names (a constant computed from an imported one)."""
    seen = set() if seen is None else seen
    if (module, name) in seen or not module.startswith("worminator"):
        return set()
    seen.add((module, name))
    tree = ast.parse(Path(sys.modules[module].__file__).read_text())
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("worminator"):
            for alias in node.names:
                if (alias.asname or alias.name) == name:
                    importlib.import_module(node.module)
                    return _origin(node.module, alias.name, seen) or {node.module}
        targets = []
        if isinstance(node, ast.Assign):
            targets = [n.id for t in node.targets for n in ast.walk(t) if isinstance(n, ast.Name)]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            targets = [node.target.id]
        if name in targets and node.value is not None:
            out = {module}
            for n in ast.walk(node.value):
                if isinstance(n, ast.Name) and n.id != name:
                    out |= _origin(module, n.id, seen)
            return out
    return {module}


def _code_objects(code):
    yield code
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            yield from _code_objects(c)


def compiled_in(dispatchers) -> set[str]:
    """Every worminator module whose code or constants the machine code of ``dispatchers``
    depends on: the dispatchers' own modules, the jitted functions and intrinsics they call
    (followed), the Python helpers those intrinsics' code generators call, and the modules
    global constants are imported from."""
    modules: set[str] = set()
    seen: set = set()
    todo = [d.py_func for d in dispatchers]
    while todo:
        fn = todo.pop()
        if fn in seen:
            continue
        seen.add(fn)
        modules.add(fn.__module__)
        for code in _code_objects(fn.__code__):
            for name in code.co_names:
                if name not in fn.__globals__:
                    continue  # an attribute name or builtin
                obj = fn.__globals__[name]
                if isinstance(obj, CPUDispatcher):
                    todo.append(obj.py_func)
                elif isinstance(obj, _Intrinsic):
                    todo.append(obj._defn)
                elif isinstance(obj, types.FunctionType):
                    if obj.__module__.startswith("worminator"):
                        todo.append(obj)
                elif isinstance(obj, types.ModuleType):
                    if obj.__name__.startswith("worminator"):
                        modules.add(obj.__name__)
                        todo += [getattr(obj, n).py_func for n in code.co_names
                                 if isinstance(getattr(obj, n, None), CPUDispatcher)]
                else:
                    modules |= _origin(fn.__module__, name)
    return {m for m in modules if m.startswith("worminator")}


def _cached_dispatchers(module) -> list:
    return [v for v in vars(module).values()
            if isinstance(v, CPUDispatcher) and v.py_func.__module__ == module.__name__ and v._cache.__class__.__name__ != "NullCache"]


@pytest.mark.parametrize("name", KERNEL_MODULES)
def test_every_compiled_in_module_is_in_the_guard(name):
    module = importlib.import_module(name)
    dispatchers = _cached_dispatchers(module)
    assert dispatchers, f"{name} has no cached kernels"
    needed = {kernel_cache.module_path(m.removeprefix("worminator.")) for m in compiled_in(dispatchers)}
    stem = Path(module.__file__).stem
    guarded = {p for g in kernel_cache.GUARDS.values() if stem in g.stems for p in g.sources}
    if needed == {Path(module.__file__)}:
        return  # self-contained: numba's own source stamp keeps its cache right
    missing = sorted(str(p.relative_to(kernel_cache.PACKAGE)) for p in needed - guarded)
    assert not missing, f"{name}'s kernels compile in {missing}, which its cache guard does not hash"


def test_the_derivation_sees_helpers_across_modules():
    # the facts the guard exists for: found, not assumed
    from worminator.models import busbice, lif_lanes

    assert "worminator.models.electrode_sets" in compiled_in([busbice._run_busbice_range])
    assert "worminator.models.simd" in compiled_in([busbice._block_ticks])
    assert "worminator.models.simd" in compiled_in([lif_lanes._run_lif_lanes_range])
    from worminator.loop import fused

    # run_periods calls the body and brain kernels by address (kernel_calls.call_none_at):
    # their code is not compiled in, the constants, records and helpers it uses are
    got = compiled_in([fused.run_periods])
    assert {"worminator.body.motor_map", "worminator.body.records", "worminator.engine.kernels",
            "worminator.models.busbice", "worminator.loop.trajectory"} <= got
    assert "worminator.body.kinematics" not in got


MAIN = """
import numba
from pathlib import Path

from worminator import kernel_cache
from helper import value

@numba.njit(cache=True)
def kernel():
    return value() + 1

here = Path(__file__).parent
kernel_cache.refresh([kernel], [here / "main.py", here / "helper.py"], ("main",), "test_family")
print(kernel())
"""


def test_an_edited_helper_is_recompiled_not_loaded_stale(tmp_path):
    # main's kernel compiles in helper's; numba alone would key main's cache on main.py and
    # load the old machine code after helper.py changed. Each run is a fresh process.
    (tmp_path / "main.py").write_text(MAIN)
    helper = tmp_path / "helper.py"
    helper.write_text("import numba\n\n@numba.njit(cache=True)\ndef value():\n    return 1\n")

    def run():
        out = subprocess.run([sys.executable, "main.py"], cwd=tmp_path, capture_output=True, text=True, check=True)
        return out.stdout.strip()

    assert run() == "2"
    assert list((tmp_path / "__pycache__").glob("main.kernel-*.nbi"))
    assert run() == "2"  # loaded from the cache (not dropped: nothing changed)
    helper.write_text(helper.read_text().replace("return 1", "return 41"))
    assert run() == "42"


def test_is_cold_tells_compiled_from_not(tmp_path, monkeypatch):
    import numba

    (tmp_path / "cold_kernel_mod.py").write_text("import numba\n\n@numba.njit(cache=True)\ndef f(x):\n    return x + 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module("cold_kernel_mod")
    try:
        assert kernel_cache.is_cold([mod.f])
        assert mod.f(1) == 2
        assert not kernel_cache.is_cold([mod.f])  # compiled in this process
        fresh = numba.njit(cache=True)(mod.f.py_func)  # a new dispatcher over the same source
        assert not kernel_cache.is_cold([fresh])  # found on disk
    finally:
        sys.modules.pop("cold_kernel_mod", None)


RUN = """
from worminator.loop import ClosedLoop, LoopConfig
ClosedLoop(LoopConfig(n_robots=2, duration_s=2.0, seed=0)).run(progress=True)
"""


@pytest.mark.slow
def test_a_run_says_it_compiles_only_when_the_cache_is_cold(tmp_path):
    # an empty numba cache of its own: the first run compiles, the second loads
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}

    def run():
        return subprocess.run([sys.executable, "-c", RUN], env=env, capture_output=True, text=True, check=True).stderr

    first = run()
    assert "compiling kernels once (cached for later runs)..." in first
    # the bar starts after the compile (its rate must not include it)
    assert first.index("compiling kernels once") < first.index("robot(s)")
    second = run()
    assert "compiling" not in second
    assert "robot(s)" in second
