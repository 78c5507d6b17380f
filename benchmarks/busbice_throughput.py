"""Throughput of the busbice model: instance-ticks per second of ``Simulation.run``.

A batch of instances (1024 by default) of the bundled ``celegans`` connectome, each fired by
a random electrode schedule: per instance and tick, the nose-touch set or the food set at
random, as the closed loop would. Timed: the whole ``Simulation.run`` call (schedule packing
included; building the Schedule arrays, the input, is not), after a warm-up call that
compiles the kernels. Measured for int32 and int64 accumulators, and side by side, in the
same process, the straightforward per-cell Python implementation of the same rule
(``BusbiceReference``) on fewer instances and ticks, as many calls as the engine's, scaled
to instance-ticks per second; both sides report the median and min-max.
Before timing, a short run of the engine is checked against the reference (motor readout and
every accumulator), so the figures compare equal work.

    python benchmarks/busbice_throughput.py            # defaults: 1024 instances, 200 ticks
    python benchmarks/busbice_throughput.py --instances 64 --ticks 2000 --json out.json
    python benchmarks/busbice_throughput.py --baseline cdd3fff~1   # + the lane kernel, old vs new

``--baseline REV`` adds, in the same process, the lane kernel of ``REV``'s
``models/busbice.py`` against this tree's on the same captured inputs, alternating, on one
thread (``run_busbice_lanes_serial``), timed in thread CPU seconds (the figure a loaded
machine disturbs least), results checked identical before the ratio is printed; and the
fixed cost of one empty ``_lanes_blocks`` call (no blocks: the per-call set-up the closed
loop pays once per period per thread), called by address as ``loop/fused.py`` does.

``--phases REV[,REV...]`` (``tree`` for this tree) prints where one thread's lane-kernel
time goes: each REV's models/busbice.py with ``llvm.readcyclecounter`` marks inserted into
``_block_ticks`` at its phase comments (compiled uncached), run alternately on the same
captured inputs, TSC cycles per instance-tick per phase summed over the block-ticks not
preempted (a block-tick over ``PREEMPTED_CYCLES`` is dropped), results checked identical.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import (  # noqa: E402
    FOOD,
    TOUCH,
    Timer,
    load_after,
    load_connectome,
    machine_line,
    random_choices,
    ratio,
    schedule_from_choices,
)


def _sets(network):
    touch = np.array([network.index[c] for c in TOUCH if c in network.index], np.int64)
    food = np.array([network.index[c] for c in FOOD if c in network.index], np.int64)
    return touch, food


def check_against_reference(connectome, n_instances=4, n_ticks=60, seed=7):
    """Engine (lane kernel and row kernel) vs BusbiceReference on random touch/food sets."""
    from worminator.engine import Simulation, compile_network
    from worminator.models.busbice import BusbiceModel
    from worminator.models.busbice_reference import BusbiceReference

    edges = [(connectome.cells[a], connectome.cells[b], int(w))
             for a, b, w in zip(connectome.pre, connectome.post, connectome.weight, strict=True)]
    rng = np.random.default_rng(seed)
    ok = True
    for dtype in (np.int32, np.int64):
        net = compile_network(connectome, BusbiceModel(dtype=dtype))
        touch, food = _sets(net)
        for batch in (n_instances, 80):  # 80: the lane kernel with a partial block
            choices = random_choices(rng, n_ticks, batch, 0.5)
            sim = Simulation(net, batch)
            rec = sim.run(n_ticks, schedule_from_choices(choices, touch, food), record=False)
            for b in range(min(batch, n_instances)):
                ref = BusbiceReference(connectome.cells, edges)
                for t in range(n_ticks):
                    left, right, _ = ref.tick([TOUCH, FOOD][0 if choices[t, b] else 1])
                    if (left, right) != (rec.motor_left[t, b], rec.motor_right[t, b]):
                        ok = False
                final = np.array([ref.acc[c] for c in net.cells])
                ok &= bool(np.array_equal(final, sim.state[b]))
    return ok


def check_fire_packing(trials=200, seed=3):
    """The engine's compiled event packing vs electrodes.fire_csr on random event lists
    (unordered, several arrays, shared and per-instance, out-of-range ticks)."""
    from worminator.engine.electrodes import fire_csr
    from worminator.engine.fire_pack import pack_fire_events

    rng = np.random.default_rng(seed)
    for _ in range(trials):
        n_ticks, n_inst, n = int(rng.integers(1, 20)), int(rng.integers(1, 10)), int(rng.integers(0, 60))
        events = []
        for _ in range(int(rng.integers(0, 3))):
            t, c, b = rng.integers(-2, n_ticks + 2, n), rng.integers(0, 30, n), rng.integers(-1, n_inst, n)
            if rng.random() < 0.4:
                order = np.lexsort((b, t))
                t, c, b = t[order], c[order], b[order]
            events.append((t, c, b))
        a, p = fire_csr(n_ticks, n_inst, events), pack_fire_events(n_ticks, n_inst, events)
        for ptr_a, cell_a, ptr_p, cell_p in ((a[0], a[1], p[0], p[1]), (a[2], a[3], p[2], p[3])):
            if not np.array_equal(ptr_a, ptr_p):
                return False
            key = np.repeat(np.arange(ptr_a.size - 1), np.diff(ptr_a))
            if not np.array_equal(cell_a[np.lexsort((cell_a, key))], cell_p[np.lexsort((cell_p, key))]):
                return False
    return True


def _triad_kernel():
    import numba as nb

    @nb.njit(parallel=True, boundscheck=False)
    def triad(a, b, c, scale):
        for i in nb.prange(a.shape[0]):  # noqa: B007 (numba's parallel loop)
            a[i] = b[i] + scale * c[i]

    return triad


def _int_add_kernel():
    import numba as nb

    @nb.njit(parallel=True, boundscheck=False)
    def adds(x, out, repeats):
        # one cache-resident block per thread: out += x, int32, vectorised by LLVM (vpaddd)
        for p in nb.prange(out.shape[0]):
            xp, op = x[p], out[p]
            for _ in range(repeats):
                for j in range(op.shape[0]):
                    op[j] += xp[j]

    return adds


def measure_ceilings(repeats=5, stream_elements=1 << 23, block_elements=2048, add_passes=20000):
    """The machine's two ceilings, measured now (best of ``repeats``, all numba threads):

    - memory bandwidth, B/s: a triad a = b + s*c over float64 arrays of stream_elements
      (64 MiB each, past the caches), counted as 24 B per element (two reads, one write;
      write-allocate traffic not counted, so the figure is the usable, not the raw, rate);
    - integer add rate, adds/s: int32 out += x over a block of block_elements per thread
      (16 KiB with its operand: L1-resident), add_passes passes; like the kernel's pull,
      one load, one add and a store per vector (the kernel adds int16 lanes, two per
      int32 lane of this figure, so its lane-adds can pass 100% of it).
    """
    import time

    import numba as nb

    triad, adds = _triad_kernel(), _int_add_kernel()
    a, b, c = (np.full(stream_elements, v) for v in (0.0, 1.0, 2.0))
    triad(a[:16], b[:16], c[:16], 3.0)  # compiles
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        triad(a, b, c, 3.0)
        best = min(best, time.perf_counter() - t0)
    bandwidth = 24 * stream_elements / best
    n_thr = nb.get_num_threads()
    x = np.ones((n_thr, block_elements), np.int32)
    out = np.zeros((n_thr, block_elements), np.int32)
    adds(x, out, 1)
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        adds(x, out, add_passes)
        best = min(best, time.perf_counter() - t0)
    add_rate = n_thr * block_elements * add_passes / best
    return {"bandwidth_Bps": bandwidth, "int_add_per_s": add_rate, "threads": n_thr}


def tick_work(connectome, dtype, n_instances=1024, n_ticks=50, p_touch=0.5, seed=1, state_ticks=None):
    """Work of one instance-tick of the lane kernel, counted on a recorded run of the
    benchmark's schedule (same batch, same electrode sets):

    - events: synaptic events, the sum over fired cells of their out-degree (the adds the
      rule needs; electrode-fired cells' pushes included);
    - lane_adds: masked vector lane-adds the kernel executes (it pulls every in-edge in all
      LANE_BLOCK lanes of a block, fired or not: E per instance-tick, plus the electrode
      pushes, one per out-edge of each set per block);
    - bytes: memory (DRAM) traffic per instance-tick: its electrode events (8 B each) and
      CSR pointer (8 B), active flag (1 B) and motor readout (16 B), and the state copied
      into its block and back once per call of state_ticks (2 N itemsize / state_ticks;
      default n_ticks);
    - cache_bytes: traffic within the block's working set (state and fired-lane rows,
      block_bytes, L2-resident): the state read and written twice (threshold pass,
      update) 4 N itemsize, the int8 fired-lane rows written N x 1 B and read once per
      in-edge E x 1 B (and once per cell by the update, N x 1 B), the in-edge lists
      E x 10 B shared by the block's lanes (the electrode pushes, a few hundred rows per
      block-tick, not counted)."""
    from worminator.engine import Simulation, compile_network
    from worminator.models.busbice import LANE_BLOCK, BusbiceModel

    net = compile_network(connectome, BusbiceModel(dtype=dtype))
    touch, food = _sets(net)
    rng = np.random.default_rng(seed)
    choices = random_choices(rng, n_ticks, n_instances, p_touch)
    sim = Simulation(net, n_instances)
    rec = sim.run(n_ticks, schedule_from_choices(choices, touch, food), record=True)
    out_degree = np.diff(net.indptr)
    n_cells, n_edges = net.n_cells, int(net.post.size)
    fired_events = float((rec.fired * out_degree).sum(axis=2).mean())
    stim_events = float(np.where(choices, out_degree[touch].sum(), out_degree[food].sum()).mean())
    itemsize = np.dtype(dtype).itemsize
    n_electrode = float(np.where(choices, touch.size, food.size).mean())
    bench_ticks = n_ticks if state_ticks is None else state_ticks
    dram = 8 * n_electrode + 8 + 1 + 16 + 2 * n_cells * itemsize / bench_ticks
    cache = 4 * n_cells * itemsize + 2 * n_cells + n_edges + 10 * n_edges / LANE_BLOCK
    block = n_cells * LANE_BLOCK * (itemsize + 1)  # state, fired-lane rows (int8)
    # every in-edge in every lane, plus one push per electrode cell's out-edge per block
    # (both sets occur in nearly every block of 64 random choices)
    lane_adds = n_edges + (out_degree[touch].sum() + out_degree[food].sum()) / LANE_BLOCK
    return {"events": fired_events + stim_events, "lane_adds": float(lane_adds), "bytes": dram,
            "cache_bytes": cache, "block_bytes": block}


def roofline_line(r, work, ceilings):
    """One line: achieved events/s and bytes/s (median rate) as fractions of the ceilings."""
    rate = r["median_rate"]
    adds, bw = ceilings["int_add_per_s"], ceilings["bandwidth_Bps"]
    return (f"roofline {r['dtype']}: {rate * work['events'] / 1e9:.2f} G synaptic events/s "
            f"({work['events']:.0f} per instance-tick) = {rate * work['events'] / adds:.1%} of the add rate "
            f"({rate * work['lane_adds'] / 1e9:.1f} G lane-adds/s executed, {work['lane_adds']:.0f} per instance-tick, "
            f"= {rate * work['lane_adds'] / adds:.0%}); memory {rate * work['bytes'] / 1e9:.2f} GB/s "
            f"({work['bytes']:.0f} B per instance-tick) = {rate * work['bytes'] / bw:.1%} of the bandwidth "
            f"(in-cache {rate * work['cache_bytes'] / 1e9:.1f} GB/s within a {work['block_bytes'] / 1024:.0f} KiB "
            f"block working set)")


def bench_engine(connectome, dtype, n_instances, n_ticks, repeats, p_touch, seed):
    from worminator.engine import Simulation, compile_network
    from worminator.models.busbice import BusbiceModel

    net = compile_network(connectome, BusbiceModel(dtype=dtype))
    touch, food = _sets(net)
    rng = np.random.default_rng(seed)
    sim = Simulation(net, n_instances)
    sim.run(n_ticks, schedule_from_choices(random_choices(rng, n_ticks, n_instances, p_touch), touch, food),
            record=False)  # warm-up: compiles (or loads the cached) kernels
    timer = Timer()
    for _ in range(repeats):
        schedule = schedule_from_choices(random_choices(rng, n_ticks, n_instances, p_touch), touch, food, sim.tick)
        with timer:
            sim.run(n_ticks, schedule, record=False)
    work = n_instances * n_ticks
    return {"dtype": np.dtype(dtype).name, "instances": n_instances, "ticks": n_ticks, "repeats": repeats,
            "events_per_call": int(schedule.tick.size), "timer": timer,
            "best_s": timer.best, "median_s": timer.median, "worst_s": timer.worst,
            "best_rate": work / timer.best, "median_rate": work / timer.median, "worst_rate": work / timer.worst}


class ThreadCpuTimer(Timer):
    """Timer of the calling thread's CPU seconds (time.thread_time) instead of wall."""

    def __enter__(self):
        self._t0 = time.thread_time()
        return self

    def __exit__(self, *exc) -> None:
        self.samples.append(time.thread_time() - self._t0)


def load_baseline_kernel(rev: str):
    """``REV``'s models/busbice.py as a module of its own (``busbice_at_<rev>``), its numba
    cache in a folder of its own under /tmp. Its import-time registration and cache guard
    are left out (they would act on this tree's model registry and caches)."""
    root = Path(__file__).resolve().parents[1]
    try:
        src = subprocess.run(["git", "show", f"{rev}:src/worminator/models/busbice.py"], cwd=root, check=True,
                             capture_output=True, text=True).stdout
    except subprocess.CalledProcessError as e:
        raise SystemExit(f"--baseline {rev}: git show failed: {e.stderr.strip()}") from None
    src = "\n".join(line for line in src.splitlines()
                    if line.strip() not in ("_guard_kernel_cache()", "register_model(BusbiceModel())"))
    name = "busbice_at_" + "".join(c if c.isalnum() else "_" for c in rev)
    folder = Path("/tmp") / f"worminator-{name}-{zlib.crc32(src.encode()):08x}"
    folder.mkdir(exist_ok=True)
    path = folder / f"{name}.py"
    if not path.exists() or path.read_text() != src:
        path.write_text(src)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@contextlib.contextmanager
def _captured_lane_calls():
    """Simulation's lane-kernel calls recorded instead of run (their arguments, as passed)."""
    import worminator.engine.simulation as simulation

    calls, saved = [], (simulation.run_busbice_lanes, simulation.run_busbice_lanes_serial)

    def record(*args):
        calls.append(args)
        args[-1][:, 0] = -1  # overflow: none (the run's caller reads it)

    simulation.run_busbice_lanes = simulation.run_busbice_lanes_serial = record
    try:
        yield calls
    finally:
        simulation.run_busbice_lanes, simulation.run_busbice_lanes_serial = saved


def _captured_setup(connectome, dtype, n_instances, seed):
    """(sim, rng, (touch, food)): the benchmark's Simulation of ``dtype`` busbice and its
    electrode sets, for :func:`_captured_call`."""
    from worminator.engine import Simulation, compile_network
    from worminator.models import busbice

    net = compile_network(connectome, busbice.BusbiceModel(dtype=dtype))
    return Simulation(net, n_instances), np.random.default_rng(seed), _sets(net)


def _captured_call(sim, rng, sets, n_ticks, p_touch):
    """The lane kernel's arguments (acc, *args) for sim's next n_ticks ticks under random
    touch/food electrode sets, as Simulation.run passes them: captured, not run."""
    touch, food = sets
    choices = random_choices(rng, n_ticks, sim.n_instances, p_touch)
    with _captured_lane_calls() as calls:
        sim.run(n_ticks, schedule_from_choices(choices, touch, food, sim.tick), record=False)
    return calls[0]


SHORT_TICKS = 20  # ticks per call of the fastest-per-block figure (see lane_kernel_ab)


def lane_kernel_ab(connectome, dtype, baseline, n_instances, n_ticks, repeats, p_touch, seed):
    """Baseline's and this tree's run_busbice_lanes_serial on the same inputs (the arguments
    Simulation.run passes for one benchmark call), alternating, thread CPU seconds; and
    whether the final state and motor readout are identical."""
    from worminator.models import busbice

    sim, rng, sets = _captured_setup(connectome, dtype, n_instances, seed)
    acc0, *args = _captured_call(sim, rng, sets, n_ticks, p_touch)
    motor, overflow = args[-2], args[-1]
    sides = {"baseline": (baseline, ThreadCpuTimer(), set()), "tree": (busbice, ThreadCpuTimer(), set())}
    for rep in range(repeats + 1):  # the first round compiles (or loads) each side
        for kernel, timer, digests in sides.values():
            acc = acc0.copy()
            motor[:] = 0
            overflow[:, 0] = -1
            with timer if rep else contextlib.nullcontext():
                kernel.run_busbice_lanes_serial(acc, *args)
            digests.add(zlib.crc32(acc.tobytes() + motor.tobytes() + overflow.tobytes()))
    agree = len(sides["baseline"][2] | sides["tree"][2]) == 1
    # per block, the fastest of the repeats: a call the scheduler preempted is never the
    # fastest, so on a loaded machine this resolves differences the medians cannot. Calls
    # of SHORT_TICKS ticks (~0.5 ms a block): at 200 ticks (~5 ms) nearly every call is
    # preempted at load 15, and the fastest says nothing.
    short = min(n_ticks, SHORT_TICKS)
    acc0, *args = _captured_call(sim, rng, sets, short, p_touch)
    overflow = args[-1]
    n_blocks = int(busbice.n_lane_blocks(busbice.n_lane_instances(acc0, args[0])))
    fastest = {side: np.full(n_blocks, np.inf) for side in sides}
    for _ in range(max(repeats, 15)):
        for side, (kernel, _, _) in sides.items():
            acc = acc0.copy()
            overflow[:, 0] = -1
            for blk in range(n_blocks):
                t0 = time.perf_counter()
                kernel._run_busbice_lanes_range(blk, blk + 1, acc, *args)
                fastest[side][blk] = min(fastest[side][blk], time.perf_counter() - t0)
    fastest_rate = {side: n_instances * short / float(f.sum()) for side, f in fastest.items()}
    return sides["baseline"][1], sides["tree"][1], agree, fastest_rate


def empty_call_cost(connectome, dtype, kernel_module, calls=2000, repeats=15):
    """Thread CPU seconds of one ``_lanes_blocks`` call with no blocks (blk_lo == blk_hi:
    only the per-call set-up), called by address from a compiled loop as loop/fused.py does
    (no Python dispatch in the figure); median over ``repeats`` batches of ``calls``."""
    import numba as nb

    from worminator.engine import Simulation, compile_network
    from worminator.kernel_calls import address_of, call_none_at

    @nb.njit
    def call_many(n, address, args):
        for _ in range(n):
            call_none_at(address, args)

    from worminator.models.busbice import BusbiceModel

    # the network from this tree's model (the registered one): only the kernel differs
    net = compile_network(connectome, BusbiceModel(dtype=dtype))
    sim = Simulation(net, 2 * kernel_module.LANE_BLOCK)
    with _captured_lane_calls() as captured:
        sim.run(1, None, record=False)
    acc, lanes, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post, out_w, *rest = captured[0]
    sum_dtype = np.int16 if kernel_module.sums_fit_int16(in_ptr, in_w) else acc.dtype
    args = (0, 0, acc, np.arange(kernel_module.LANE_BLOCK, dtype=np.int64), threshold, can_fire, in_ptr, in_pre,
            in_w.astype(sum_dtype), in_split, out_ptr, out_post, out_w.astype(sum_dtype), *rest)
    address = address_of(kernel_module._lanes_blocks, args)
    call_many(1, address, args)
    timer = ThreadCpuTimer()
    for _ in range(repeats):
        with timer:
            call_many(calls, address, args)
    return timer.median / calls, timer.best / calls, timer.worst / calls


PHASE_HELPERS = '''
from numba.core import types as _ph_types
from numba.extending import intrinsic as _ph_intrinsic
_PH = np.zeros(32, np.int64)  # 0-7 phase sums, 8 block-ticks kept, 9 dropped, 15 cut-off, 16-23 this tick, 30-31 stamps
_PH_ADDR = _PH.ctypes.data


@_ph_intrinsic
def _ph_cycles(typingctx):
    def codegen(context, builder, sig, args):
        fn = builder.module.declare_intrinsic("llvm.readcyclecounter", fnty=ir.FunctionType(ir.IntType(64), []))
        return builder.call(fn, [])
    return _ph_types.int64(), codegen


@_ph_intrinsic
def _ph_ptr(typingctx, addr):
    def codegen(context, builder, sig, args):
        return builder.inttoptr(args[0], ir.IntType(8).as_pointer())
    return _ph_types.voidptr(addr), codegen


@nb.njit(inline="always")
def _ph_mark(k):
    buf = nb.carray(_ph_ptr(_PH_ADDR), 32, np.int64)
    c = _ph_cycles()
    buf[16 + k] += c - buf[31]
    buf[31] = c


@nb.njit(inline="always")
def _ph_start():
    buf = nb.carray(_ph_ptr(_PH_ADDR), 32, np.int64)
    for k in range(16, 24):
        buf[k] = 0
    c = _ph_cycles()
    buf[30] = c
    buf[31] = c


@nb.njit(inline="always")
def _ph_end():
    buf = nb.carray(_ph_ptr(_PH_ADDR), 32, np.int64)
    if _ph_cycles() - buf[30] < buf[15]:
        for k in range(8):
            buf[k] += buf[16 + k]
        buf[8] += 1
    else:
        buf[9] += 1
'''
# (pattern on a line of _block_ticks, the phase that ends before it; None: the first
# `for u in range(n_union):` ends the union, the second the pull)
PHASE_MARKS = [(r"^        # 1\. ", 0), (r"^        # 2\. ", 1), (r"^        for u in range\(n_union\):\s*$", None),
               (r"^        # 3\. ", 3), (r"^        # 4\. ", 5), (r"^        if rec_state\.shape\[0\] > 0:", 6)]
PHASE_NAMES = ["act/inject/clamp", "threshold", "electrode union", "electrode push", "pull+update", "clear+clamp",
               "motor sum+reset"]
PREEMPTED_CYCLES = {"int32": 200_000, "int64": 300_000}  # TSC cycles: ~3-4x a typical block-tick


def instrumented_source(src: str) -> str:
    """models/busbice.py's text with phase marks in _block_ticks (see --phases), uncached,
    without its import-time registration and cache guard."""
    import re

    lines = [line for line in src.replace("cache=True", "cache=False").splitlines()
             if line.strip() not in ("_guard_kernel_cache()", "register_model(BusbiceModel())")]
    out, inside, union_loops, marks = [], False, 0, 0
    for line in lines:
        if line.startswith("def _block_ticks("):
            inside = True
        elif inside and line.startswith(("def ", "@")):
            inside = False
        if inside and re.match(r"^    for t in range\((t_first, )?n_ticks\):", line):
            out += [line, "        _ph_start()"]
            continue
        if inside:
            for pattern, phase in PHASE_MARKS:
                if re.match(pattern, line):
                    if phase is None:
                        phase, union_loops = (2 if union_loops == 0 else 4), union_loops + 1
                    out.append(f"        _ph_mark({phase})")
                    marks += 1
                    if phase == 6:
                        out.append("        _ph_end()")
                    break
        out.append(line)
    if marks != 7:
        raise SystemExit(f"--phases: found {marks} of the 7 phase marks in _block_ticks; update PHASE_MARKS")
    text = "\n".join(out)
    at = text.index("\n#: Name prefixes")
    return text[:at] + "\n" + PHASE_HELPERS + text[at:]


def load_phase_kernel(rev: str):
    root = Path(__file__).resolve().parents[1]
    if rev == "tree":
        src = (root / "src/worminator/models/busbice.py").read_text()
    else:
        try:
            src = subprocess.run(["git", "show", f"{rev}:src/worminator/models/busbice.py"], cwd=root, check=True,
                                 capture_output=True, text=True).stdout
        except subprocess.CalledProcessError as e:
            raise SystemExit(f"--phases {rev}: git show failed: {e.stderr.strip()}") from None
    src = instrumented_source(src)
    name = "busbice_phases_" + "".join(c if c.isalnum() else "_" for c in rev)
    folder = Path("/tmp") / f"worminator-{name}-{zlib.crc32(src.encode()):08x}"
    folder.mkdir(exist_ok=True)
    path = folder / f"{name}.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def phase_split(connectome, dtype, revs, n_instances, n_ticks, repeats, p_touch, seed):
    """Per REV (alternating, one thread, the same captured inputs): thread-CPU rate, TSC
    cycles per instance-tick and each phase's share; and whether all results agree."""
    import numba as nb

    sim, rng, sets = _captured_setup(connectome, dtype, n_instances, seed)
    acc0, *args = _captured_call(sim, rng, sets, n_ticks, p_touch)
    motor = args[-2]
    modules = {rev: load_phase_kernel(rev) for rev in revs}
    threads = nb.get_num_threads()
    nb.set_num_threads(1)
    rows, digests = {rev: [] for rev in revs}, set()
    try:
        for rep in range(repeats + 1):  # the first round compiles
            for rev, m in modules.items():
                m._PH[:] = 0
                m._PH[15] = PREEMPTED_CYCLES[np.dtype(dtype).name]
                acc = acc0.copy()
                motor[:] = 0
                t0 = time.thread_time()
                m.run_busbice_lanes_serial(acc, *args)
                cpu = time.thread_time() - t0
                digests.add(zlib.crc32(acc.tobytes() + motor.tobytes()))
                if rep:
                    ph = m._PH[:7].astype(float)
                    rows[rev].append((n_instances * n_ticks / cpu, ph.sum() / (m._PH[8] * 64), ph / ph.sum(),
                                      int(m._PH[9])))
    finally:
        nb.set_num_threads(threads)
    return rows, len(digests) == 1


def bench_reference(connectome, n_instances, n_ticks, repeats, p_touch, seed):
    """The per-cell Python reference timed like the engine: ``repeats`` calls of n_ticks
    ticks of n_instances instances, each on a fresh random schedule."""
    from worminator.models.busbice_reference import BusbiceReference

    edges = [(connectome.cells[a], connectome.cells[b], int(w))
             for a, b, w in zip(connectome.pre, connectome.post, connectome.weight, strict=True)]
    rng = np.random.default_rng(seed)
    refs = [BusbiceReference(connectome.cells, edges) for _ in range(n_instances)]
    timer = Timer()
    for _ in range(repeats):
        choices = random_choices(rng, n_ticks, n_instances, p_touch)
        with timer:
            for t in range(n_ticks):
                for b, ref in enumerate(refs):
                    ref.tick(TOUCH if choices[t, b] else FOOD)
    work = n_instances * n_ticks
    return {"instances": n_instances, "ticks": n_ticks, "repeats": repeats, "timer": timer,
            "best_s": timer.best, "median_s": timer.median, "worst_s": timer.worst,
            "best_rate": work / timer.best, "median_rate": work / timer.median, "worst_rate": work / timer.worst}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--connectome", default="celegans")
    ap.add_argument("--instances", type=int, default=1024)
    ap.add_argument("--ticks", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=7, help="timed calls per side (engine and reference)")
    ap.add_argument("--p-touch", type=float, default=0.5, help="probability of the touch set per instance-tick")
    ap.add_argument("--reference-instances", type=int, default=4)
    ap.add_argument("--reference-ticks", type=int, default=50)
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: numba's)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-check", action="store_true", help="skip the exactness check")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    ap.add_argument("--baseline", default=None, metavar="REV",
                    help="also time REV's lane kernel against this tree's (same inputs, one thread, CPU s) and the "
                         "empty-call cost of both")
    ap.add_argument("--phases", default=None, metavar="REV[,REV...]",
                    help="only print the lane kernel's phase split (cycle counters, one thread) of each REV "
                         "('tree': this tree), alternating, and exit")
    args = ap.parse_args(argv)

    import numba

    if args.threads:
        numba.set_num_threads(args.threads)
    connectome, source = load_connectome(args.connectome)
    if args.phases:
        print("# " + machine_line())
        revs = args.phases.split(",")
        for dtype in (np.int32, np.int64):
            rows, same = phase_split(connectome, dtype, revs, args.instances, args.ticks, args.repeats, args.p_touch,
                                     args.seed)
            name = np.dtype(dtype).name
            for rev in revs:
                rate = np.median([r[0] for r in rows[rev]])
                cyc = np.median([r[1] for r in rows[rev]])
                share = np.median([r[2] for r in rows[rev]], axis=0)
                print(f"phases {name} {rev}: {rate / 1e6:.2f} M instance-ticks per CPU-s, {cyc:.0f} TSC cycles per "
                      f"instance-tick (medians of {len(rows[rev])}; {sum(r[3] for r in rows[rev])} preempted "
                      "block-ticks dropped): " + "; ".join(f"{n} {p:.1%}" for n, p in zip(PHASE_NAMES, share, strict=True)))
            print(f"phases {name}: results identical: {'yes' if same else 'NO'}")
        print(load_after())
        return 0
    print(f"# busbice throughput: {source} ({connectome.n_cells} cells, {connectome.n_edges} edges), "
          f"{args.instances} instances x {args.ticks} ticks per call, {args.repeats} calls per side; "
          f"random touch/food electrode sets per instance and tick (p_touch={args.p_touch})")
    print("# " + machine_line())
    result = {"connectome": source, "machine": machine_line(), "engine": [], "reference": None}
    if not args.no_check:
        ok = check_against_reference(connectome)
        print(f"exactness vs BusbiceReference (motor L/R every tick, final accumulators; int32 and int64, "
              f"row and lane kernels): {'agree' if ok else 'DISAGREE'}")
        packed = check_fire_packing()
        print(f"event packing (compiled) vs electrodes.fire_csr on random event lists: {'agree' if packed else 'DISAGREE'}")
        result["agree"] = ok and packed
        if not result["agree"]:
            return 1
    for dtype in (np.int32, np.int64):
        r = bench_engine(connectome, dtype, args.instances, args.ticks, args.repeats, args.p_touch, args.seed)
        result["engine"].append(r)
        print(f"engine {r['dtype']}: {r['median_rate'] / 1e6:8.2f} M instance-ticks/s median "
              f"({r['worst_rate'] / 1e6:.2f}-{r['best_rate'] / 1e6:.2f} M, n={r['repeats']}; "
              f"{r['median_s'] * 1e3:.1f} ms per call, {r['events_per_call']} electrode events per call)")
    ceilings = measure_ceilings()
    result["ceilings"] = ceilings
    print(f"ceilings measured now ({ceilings['threads']} threads): memory bandwidth "
          f"{ceilings['bandwidth_Bps'] / 1e9:.1f} GB/s (float64 triad, 3 x 64 MiB), integer add rate "
          f"{ceilings['int_add_per_s'] / 1e9:.1f} G int32 adds/s (L1-resident block)")
    for r in result["engine"]:
        work = tick_work(connectome, np.dtype(r["dtype"]).type, args.instances, min(args.ticks, 50), args.p_touch,
                         args.seed + 1, state_ticks=args.ticks)
        r["work_per_instance_tick"] = work
        print(roofline_line(r, work, ceilings))
    if args.baseline:
        baseline = load_baseline_kernel(args.baseline)
        from worminator.models import busbice

        result["baseline"] = {"rev": args.baseline}
        for dtype in (np.int32, np.int64):
            old, new, same, fastest = lane_kernel_ab(connectome, dtype, baseline, args.instances, args.ticks, args.repeats,
                                            args.p_touch, args.seed)
            work = args.instances * args.ticks
            name = np.dtype(dtype).name
            print(f"lane kernel {name}, one thread, CPU s: {args.baseline} {work / old.median / 1e6:.2f} M "
                  f"instance-ticks per CPU-s ({work / old.worst / 1e6:.2f}-{work / old.best / 1e6:.2f}), this tree "
                  f"{work / new.median / 1e6:.2f} M ({work / new.worst / 1e6:.2f}-{work / new.best / 1e6:.2f}), "
                  f"n={args.repeats} each, alternating; results identical: {'yes' if same else 'NO'}; "
                  f"this tree is {ratio(old, new, same)}")
            print(f"lane kernel {name}, one thread, fastest of {max(args.repeats, 15)} per block "
                  f"({min(args.ticks, SHORT_TICKS)}-tick calls) summed: {args.baseline} "
                  f"{fastest['baseline'] / 1e6:.2f} M instance-ticks/s, this tree {fastest['tree'] / 1e6:.2f} M: "
                  f"{fastest['tree'] / fastest['baseline']:.2f}x")
            cost = {side: empty_call_cost(connectome, dtype, module)
                    for side, module in (("baseline", baseline), ("tree", busbice))}
            print(f"empty _lanes_blocks call {name} (by address, thread CPU, median of 15 x 2000): "
                  f"{args.baseline} {cost['baseline'][0] * 1e6:.1f} us ({cost['baseline'][1] * 1e6:.1f}-"
                  f"{cost['baseline'][2] * 1e6:.1f}), this tree {cost['tree'][0] * 1e6:.1f} us "
                  f"({cost['tree'][1] * 1e6:.1f}-{cost['tree'][2] * 1e6:.1f})")
            result["baseline"][name] = {"old_rate_per_cpu_s": work / old.median, "new_rate_per_cpu_s": work / new.median,
                                        "identical": same, "empty_call_s": cost,
                                        "fastest_per_block_rate": fastest}
            if not same:
                return 1
    ref = bench_reference(connectome, args.reference_instances, args.reference_ticks, args.repeats, args.p_touch,
                          args.seed)
    result["reference"] = ref
    print(f"reference (per-cell Python, {ref['instances']} instances x {ref['ticks']} ticks per call): "
          f"{ref['median_rate']:,.0f} instance-ticks/s median ({ref['worst_rate']:,.0f}-{ref['best_rate']:,.0f}, "
          f"n={ref['repeats']})")
    agree = result.get("agree", False)
    for r in result["engine"]:
        line = ratio(ref["timer"], r["timer"], agree, ref["instances"] * ref["ticks"], r["instances"] * r["ticks"])
        r["ratio_to_reference"] = r["median_rate"] / ref["median_rate"] if agree else None
        print(f"engine {r['dtype']} vs reference, per instance-tick: {line}"
              + ("" if agree else " (the exactness check was skipped: --no-check)"))
    for r in result["engine"] + [ref]:
        r.pop("timer")
    print(load_after())
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
