"""The lif model on the C. elegans graph: Worminator vs Brian2, same network, same input.

Both run the bundled ``celegans`` connectome with the same LIF parameters (exact exponential
integration, threshold ``v > v_th``, reset, refractoriness, delta synapses
``v_post += w * scale``) and the same electrode schedule: per instance and tick, with
probability ``--p-stim``, the nose-touch or the food set fires by electrode (a
SpikeGeneratorGroup feeding the electrode cells' out-synapses in Brian2). A batch of B
instances is, in Brian2, B copies of the network as one NeuronGroup and one Synapses. Our
tick follows Brian2's schedule (groups, thresholds, synapses, resets), so spike counts
should agree exactly; the script checks and prints the agreement per mode.

Brian2 runs in its runtime modes (numpy, cython) and as ``cpp_standalone`` (its fastest; single-threaded
and with OpenMP over all cores, the faster counting); for standalone the code generation and
compilation ("build") is timed apart from the simulation ("run", Brian2's own measurement
of the C++ main loop). Our figure is the whole ``Simulation.run`` call (schedule packing
included) after a warm-up call. Both sides run ``--repeats`` times (Brian2's runtime modes
from a stored initial state, standalone by re-running the built program); medians and
min-max are printed, and a ratio only where every run's spike counts are identical. Beside
each wall time the CPU seconds are printed, and a CPU ratio beside the wall one (ours and
Brian2's runtime modes: this process's CPU time, all threads). Note that Brian2's standalone
"run" time is itself CPU time without OpenMP (its network.cpp times the main loop with
std::clock(); with OpenMP, omp_get_wtime()), so its wall ratio compares our wall time with
its CPU time: on a shared, loaded host, where our wall time is mostly waiting, read the CPU
ratio. For OpenMP standalone the CPU figure is the whole program's (start-up included). All in one process; needs ``.venv-bench``
(``bash benchmarks/setup_env.sh``):

    .venv-bench/bin/python benchmarks/lif_vs_brian2.py                 # B = 1, 64, 1024
    .venv-bench/bin/python benchmarks/lif_vs_brian2.py --batches 1 64 --ticks 500 --modes cython cpp_standalone
    PYTHONPATH=/tmp/wt-old/src python benchmarks/lif_vs_brian2.py --modes   # ours only: one side of an A/B
    python benchmarks/lif_vs_brian2.py --against /tmp/wt-old/src --batches 32 64 --repeats 5   # the A/B itself

``--against SRC`` (no Brian2) runs ours from this tree and from SRC (another tree's ``src``)
in fresh processes, alternating, ``--repeats`` rounds of one timed call each after a warm-up
(SRC with a NUMBA_CACHE_DIR of its own under the temp folder), and prints per batch the medians of wall time, CPU time
(all threads) and the ratios, and whether both give the same spike counts and final v (a
hash of both).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import FOOD, TOUCH, Timer, load_after, load_connectome, machine_line, ratio  # noqa: E402

MODES = ("numpy", "cython", "cpp_standalone")
#: issue 10, section 5: ours at least this many times Brian2's best mode (wall time, medians)
TARGETS = {1: 3.0, 64: 10.0, 1024: 10.0}


# -- the input ------------------------------------------------------------------------------
def electrode_events(network, n_instances, n_ticks, p_stim, p_touch, seed):
    """(tick, cell, instance) int64 arrays, ordered by (tick, instance): per instance and
    tick, with probability p_stim, the touch set (p_touch) or else the food set."""
    touch = np.array([network.index[c] for c in TOUCH if c in network.index], np.int64)
    food = np.array([network.index[c] for c in FOOD if c in network.index], np.int64)
    rng = np.random.default_rng(seed)
    stim = rng.random((n_ticks, n_instances)) < p_stim
    is_touch = rng.random((n_ticks, n_instances)) < p_touch
    ticks, cells, insts = [], [], []
    for t, b in zip(*np.nonzero(stim), strict=True):
        s = touch if is_touch[t, b] else food
        ticks.append(np.full(s.size, t))
        cells.append(s)
        insts.append(np.full(s.size, b))
    if not ticks:
        z = np.zeros(0, np.int64)
        return z, z, z
    return (np.concatenate(ticks).astype(np.int64), np.concatenate(cells).astype(np.int64),
            np.concatenate(insts).astype(np.int64))


# -- ours -----------------------------------------------------------------------------------
def run_worminator(network, n_instances, n_ticks, events, repeats):
    from worminator.engine import Schedule, Simulation

    tick, cell, inst = events
    timer, cpu = Timer(), Timer()
    counts = None
    for r in range(repeats + 1):  # the first call warms up (loads or compiles the kernel)
        sim = Simulation(network, n_instances)
        schedule = Schedule(tick, cell, inst)
        c0, t0 = time.process_time(), time.perf_counter()
        sim.run(n_ticks, schedule, record=False)
        elapsed, used = time.perf_counter() - t0, time.process_time() - c0
        if r:
            timer.samples.append(elapsed)
            cpu.samples.append(used)
        counts = sim.spike_count.copy()
    run_worminator.last_v = np.ascontiguousarray(sim._state[0]["v"]).copy()
    return counts, timer, cpu


def _result_hash(counts, v) -> str:
    """Spike counts and final v of a run, hashed (the A/B's same-results check)."""
    import hashlib

    return hashlib.sha1(np.ascontiguousarray(counts, np.int64).tobytes() + v.tobytes()).hexdigest()[:12]


def run_against(args) -> int:
    """The A/B of ``--against``: ours from this tree and from ``args.against``, alternating."""
    import subprocess

    here = Path(__file__).resolve()
    mine = str(here.parents[1] / "src")
    sides = {"this": mine, "against": str(Path(args.against).resolve())}
    import hashlib

    # SRC's kernels in a cache of their own, kept between runs (its first run compiles them)
    tag = hashlib.sha1(sides["against"].encode()).hexdigest()[:8]
    caches = {"this": os.environ.get("NUMBA_CACHE_DIR"), "against": str(Path(tempfile.gettempdir()) / f"wm-nbcache-{tag}")}
    print(f"# lif A/B, ours only: this tree ({mine}) vs --against {sides['against']}; {args.ticks} ticks, "
          f"p={args.p_stim}, {args.threads} thread(s), {args.repeats} alternating rounds of one timed call")
    print("# " + machine_line())
    for B in args.batches:
        got = {k: [] for k in sides}
        for _ in range(args.repeats):
            for side, src in sides.items():
                env = dict(os.environ, PYTHONPATH=src)
                if caches[side]:
                    env["NUMBA_CACHE_DIR"] = caches[side]
                with tempfile.NamedTemporaryFile(suffix=".json") as f:
                    subprocess.run([sys.executable, str(here), "--modes", "--batches", str(B), "--repeats", "1",
                                    "--ticks", str(args.ticks), "--p-stim", str(args.p_stim), "--p-touch",
                                    str(args.p_touch), "--seed", str(args.seed), "--threads", str(args.threads),
                                    "--connectome", args.connectome, "--json", f.name],
                                   env=env, check=True, stdout=subprocess.DEVNULL)
                    row = json.loads(Path(f.name).read_text())["results"][0]
                got[side].append((row["ours_median_s"], row["ours_cpu_median_s"], row.get("result_hash")))
        med = {k: (float(np.median([g[0] for g in v])), float(np.median([g[1] for g in v]))) for k, v in got.items()}
        same = len({g[2] for v in got.values() for g in v}) == 1
        print(f"B={B:5d}  this: {med['this'][0]:.4g} s wall, {med['this'][1]:.4g} s CPU; against: "
              f"{med['against'][0]:.4g} s wall, {med['against'][1]:.4g} s CPU; this is "
              f"{med['against'][0] / med['this'][0]:.3f}x (wall), {med['against'][1] / med['this'][1]:.3f}x (CPU) "
              f"the other; results {'identical' if same else 'DIFFER'}")
    print(load_after())
    return 0


# -- Brian2 ---------------------------------------------------------------------------------
def _lif_params(network):
    p = network.populations[0].params
    out = {}
    for k in ("tau_m_s", "v_rest_mv", "v_reset_mv", "v_threshold_mv", "r_m_mohm", "refractory_s", "weight_scale_mv"):
        vals = np.unique(p[k])
        if vals.size != 1:
            raise SystemExit(f"this benchmark assumes one value of {k} for every cell")
        out[k] = float(vals[0])
    return out


def build_brian2(network, n_instances, n_ticks, events, dt_s, unless_refractory=False):
    """The Brian2 network (objects in the current scope); returns (net, spike monitor)."""
    import brian2 as b2

    n = network.n_cells
    p = _lif_params(network)
    if unless_refractory:
        # Brian2's flag also makes every write to v conditional on not_refractory, synaptic
        # ones included: refractory cells ignore input (our kernel adds it; spikes differ)
        eqs = """
        dv/dt = (v_rest - v + r_m * i_ext) / tau_m : 1 (unless refractory)
        i_ext : 1
        """
    else:
        # what the flag does to the equation, without the conditional write: no integration
        # while refractory, synaptic input still lands (our kernel's rule)
        eqs = """
        dv/dt = int(not_refractory) * (v_rest - v + r_m * i_ext) / tau_m : 1
        i_ext : 1
        """
    namespace = {"v_rest": p["v_rest_mv"], "r_m": p["r_m_mohm"], "tau_m": p["tau_m_s"] * b2.second,
                 "v_th": p["v_threshold_mv"], "v_reset": p["v_reset_mv"]}
    group = b2.NeuronGroup(n_instances * n, eqs, threshold="v > v_th", reset="v = v_reset",
                           refractory=p["refractory_s"] * b2.second, method="exact", namespace=namespace,
                           name="cells")
    group.v = p["v_rest_mv"]
    # B copies of the edges; w * scale is the same product our kernel forms per delivery
    pre = np.asarray(network.pre, np.int64)
    post = np.asarray(network.post, np.int64)
    w = np.asarray(network.weight, np.float64) * p["weight_scale_mv"]
    offs = (np.arange(n_instances, dtype=np.int64) * n)[:, None]
    syn = b2.Synapses(group, group, "w : 1", on_pre="v_post += w", name="synapses")
    syn.connect(i=(pre[None, :] + offs).ravel(), j=(post[None, :] + offs).ravel())
    syn.w = np.tile(w, n_instances)
    objects = [group, syn]
    tick, cell, inst = events
    if tick.size:
        # electrode: generator index b*N + s fires at tick t; its synapses are s's out-edges
        gen_index = inst * n + cell
        gen = b2.SpikeGeneratorGroup(n_instances * n, gen_index, tick * dt_s * b2.second, name="electrodes")
        cells_used = np.unique(cell)
        sel = np.isin(pre, cells_used)
        e_pre, e_post, e_w = pre[sel], post[sel], w[sel]
        esyn = b2.Synapses(gen, group, "w : 1", on_pre="v_post += w", name="electrode_synapses")
        esyn.connect(i=(e_pre[None, :] + offs).ravel(), j=(e_post[None, :] + offs).ravel())
        esyn.w = np.tile(e_w, n_instances)
        objects += [gen, esyn]
    monitor = b2.SpikeMonitor(group, record=False, name="spikes")
    objects.append(monitor)
    return b2.Network(*objects), monitor


def run_brian2_runtime(target, network, n_instances, n_ticks, events, dt_s, repeats, unless_refractory=False):
    """(spike counts of every repeat, timings): ``repeats`` timed runs from the same stored
    initial state (Network.store/restore), as many as ours."""
    import brian2 as b2

    b2.prefs.codegen.target = target
    b2.defaultclock.dt = dt_s * b2.second
    t0 = time.perf_counter()
    net, monitor = build_brian2(network, n_instances, n_ticks, events, dt_s, unless_refractory)
    setup = time.perf_counter() - t0
    # a zero-length run prepares the code objects (cython: compiles them, or loads them from
    # Brian2's cache) outside the timed runs
    t0 = time.perf_counter()
    net.run(0 * b2.second, namespace={})
    build = time.perf_counter() - t0
    net.store("start")
    timer, cpu, counts = Timer(), Timer(), []
    for _ in range(repeats):
        net.restore("start")
        c0 = time.process_time()
        with timer:
            net.run(n_ticks * dt_s * b2.second, namespace={})
        cpu.samples.append(time.process_time() - c0)
        counts.append(np.asarray(monitor.count[:], np.int64).reshape(n_instances, network.n_cells))
    return counts, {"setup_s": setup, "build_s": build, "timer": timer, "cpu": cpu}


def run_brian2_standalone(network, n_instances, n_ticks, events, dt_s, threads, workdir, repeats,
                          unless_refractory=False):
    """(spike counts of every repeat, timings): the built program run ``repeats`` times;
    each run's time is Brian2's own measurement of its main loop."""
    import brian2 as b2

    b2.set_device("cpp_standalone", build_on_run=False, directory=None)
    b2.prefs.devices.cpp_standalone.openmp_threads = threads
    b2.defaultclock.dt = dt_s * b2.second
    try:
        t0 = time.perf_counter()
        net, monitor = build_brian2(network, n_instances, n_ticks, events, dt_s, unless_refractory)
        net.run(n_ticks * dt_s * b2.second, namespace={})
        setup = time.perf_counter() - t0
        t0 = time.perf_counter()
        b2.device.build(directory=workdir, compile=True, run=False, clean=True)
        build = time.perf_counter() - t0
        timer, cpu, counts = Timer(), Timer(), []
        for _ in range(repeats):
            c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            b2.device.run(directory=workdir, with_output=False, run_args=[])
            c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            timer.samples.append(float(b2.device._last_run_time))
            # Brian2's main-loop time is std::clock() (CPU time) without OpenMP, omp_get_wtime()
            # (wall) with it; without OpenMP it is also the CPU figure, else the whole
            # program's CPU time (start-up and array I/O included, so an upper bound)
            cpu.samples.append(float(b2.device._last_run_time) if threads == 0 else
                               c1.ru_utime + c1.ru_stime - c0.ru_utime - c0.ru_stime)
            counts.append(np.asarray(monitor.count[:], np.int64).reshape(n_instances, network.n_cells))
    finally:
        b2.device.reinit()
        b2.device.activate()
        b2.set_device("runtime")
    return counts, {"setup_s": setup, "build_s": build, "timer": timer, "cpu": cpu}


def agreement(ours, theirs):
    same = np.all(ours == theirs, axis=1)
    return {"instances_identical": int(same.sum()), "instances": int(same.size),
            "spikes_ours": int(ours.sum()), "spikes_brian2": int(theirs.sum()),
            "cells_differing": int((ours != theirs).sum())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--connectome", default="celegans")
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024])
    ap.add_argument("--ticks", type=int, default=1000, help="ticks of dt (1 ms) per run")
    ap.add_argument("--numpy-max-batch", type=int, default=64,
                    help="skip Brian2's numpy mode above this batch (it takes minutes)")
    ap.add_argument("--modes", nargs="*", default=list(MODES), choices=MODES,
                    help="Brian2's modes; none (a bare --modes): ours only, e.g. for a before/after A/B with "
                         "PYTHONPATH=<git worktree>/src")
    ap.add_argument("--p-stim", type=float, default=0.2, help="probability of an electrode set per instance and tick")
    ap.add_argument("--p-touch", type=float, default=0.5)
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per side and mode (medians reported)")
    ap.add_argument("--threads", type=int, default=os.cpu_count(), help="threads for ours")
    ap.add_argument("--standalone-threads", type=int, nargs="+", default=sorted({1, os.cpu_count() or 1}),
                    help="Brian2 cpp_standalone OpenMP thread counts to try (1: no OpenMP); the best counts")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--unless-refractory", action="store_true",
                    help="Brian2 equation with the (unless refractory) flag: it also blocks synaptic input to "
                         "refractory cells, which our lif rule lets through, so spike counts differ (same work)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--against", default=None, metavar="SRC",
                    help="no Brian2: ours from this tree vs from SRC (another tree's src), fresh processes, "
                         "alternating --repeats rounds; medians of wall and CPU, ratios, same results or not")
    args = ap.parse_args(argv)
    if args.against:
        return run_against(args)

    import numba

    import worminator
    from worminator.engine import compile_network

    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))
    b2 = None
    if args.modes:
        import brian2 as b2

        b2.prefs.logging.console_log_level = "WARNING"
    connectome, source = load_connectome(args.connectome)
    network = compile_network(connectome, "lif")
    dt_s = network.dt_s
    print(f"# lif, worminator from {Path(worminator.__file__).parent}"
          + (f" vs Brian2 {b2.__version__}" if b2 else " (ours only)") + f": {source} ({network.n_cells} cells, {network.n_edges} edges), "
          f"{args.ticks} ticks of {dt_s * 1e3:g} ms, electrode sets with p={args.p_stim} per instance-tick")
    print("# " + machine_line())
    results = []
    workroot = Path(tempfile.mkdtemp(prefix="wm-brian2-"))
    try:
        for B in args.batches:
            events = electrode_events(network, B, args.ticks, args.p_stim, args.p_touch, args.seed)
            ours, timer, our_cpu = run_worminator(network, B, args.ticks, events, args.repeats)
            row = {"batch": B, "ticks": args.ticks, "events": int(events[0].size), "ours_median_s": timer.median,
                   "ours_min_s": timer.best, "ours_max_s": timer.worst, "ours_cpu_median_s": our_cpu.median,
                   "result_hash": _result_hash(ours, run_worminator.last_v), "brian2": {}}
            brian_timers, brian_cpu = {}, {}
            print(f"B={B:5d}  worminator: {timer.seconds()} ({B * args.ticks / timer.median / 1e6:.2f} M "
                  f"instance-ticks/s median; {int(ours.sum())} spikes); CPU {our_cpu.median:.4g} s median")
            for mode in args.modes:
                if mode == "numpy" and B > args.numpy_max_batch:
                    print(f"B={B:5d}  brian2 numpy: skipped (--numpy-max-batch {args.numpy_max_batch})")
                    continue
                variants = ([(f"cpp_standalone/{n}t", n) for n in args.standalone_threads]
                            if mode == "cpp_standalone" else [(mode, None)])
                for label, n_threads in variants:
                    b2.start_scope()
                    if mode == "cpp_standalone":
                        # openmp_threads 0 = Brian2's plain single-threaded code
                        counts, t = run_brian2_standalone(network, B, args.ticks, events, dt_s,
                                                          0 if n_threads == 1 else n_threads,
                                                          str(workroot / f"standalone_{B}_{n_threads}"),
                                                          args.repeats, args.unless_refractory)
                    else:
                        counts, t = run_brian2_runtime(mode, network, B, args.ticks, events, dt_s, args.repeats,
                                                       args.unless_refractory)
                    checks = [agreement(ours, c) for c in counts]
                    agree = checks[-1]
                    same = all(a["instances_identical"] == a["instances"] for a in checks)
                    theirs = t.pop("timer")
                    their_cpu = t.pop("cpu")
                    t.update(cpu_median_s=their_cpu.median, agreement=agree, identical=same, run_median_s=theirs.median, run_min_s=theirs.best,
                             run_max_s=theirs.worst, runs=len(theirs.samples),
                             ratio=theirs.median / timer.median if same else None,
                             cpu_ratio=their_cpu.median / our_cpu.median if same else None)
                    row["brian2"][label] = t
                    brian_timers[label] = theirs
                    brian_cpu[label] = their_cpu
                    extra = f"; build {t['build_s']:.1f} s" if t["build_s"] > 0.05 else ""
                    print(f"B={B:5d}  brian2 {label:18s} {theirs.seconds()} run (CPU {their_cpu.median:.4g} s)"
                          f"{extra}; spike counts identical in "
                          f"{agree['instances_identical']}/{agree['instances']} instances "
                          f"({agree['spikes_ours']} vs {agree['spikes_brian2']} spikes; every run: "
                          f"{'yes' if same else 'NO'}); ours is {ratio(theirs, timer, same)} faster "
                          f"(CPU: {ratio(their_cpu, our_cpu, same)})")
            if row["brian2"]:
                best_mode = min(row["brian2"], key=lambda m: row["brian2"][m]["run_median_s"])
                row["best_brian2_mode"] = best_mode
                row["ratio_to_best"] = row["brian2"][best_mode]["ratio"]
                row["cpu_ratio_to_best"] = row["brian2"][best_mode]["cpu_ratio"]
                target = TARGETS.get(B)
                row["target_ratio"] = target
                row["target_met"] = None if target is None or row["ratio_to_best"] is None else \
                    row["ratio_to_best"] >= target
                verdict = "" if target is None else (
                    f"; issue 10 section 5 asks >= {target:g}x: "
                    + {True: "met", False: "NOT met", None: "no verdict (spikes differ)"}[row["target_met"]])
                print(f"B={B:5d}  => ours vs Brian2's best ({best_mode}): "
                      f"{ratio(brian_timers[best_mode], timer, row['brian2'][best_mode]['identical'])}; CPU: "
                      f"{ratio(brian_cpu[best_mode], our_cpu, row['brian2'][best_mode]['identical'])}{verdict}")
            results.append(row)
    finally:
        shutil.rmtree(workroot, ignore_errors=True)
    print(load_after())
    if args.json:
        args.json.write_text(json.dumps({"connectome": source, "machine": machine_line(), "results": results},
                                        indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
