"""lif, izhikevich and hh on the C. elegans graph: Worminator vs Brian2 (and NEURON for hh).

Both sides run the bundled ``celegans`` connectome with the same parameters and the same
electrode input: per instance and tick, with probability ``--p-stim``, the nose-touch or the
food set fires by electrode (a fixed random schedule per instance, seeded). A batch of B
instances is, in Brian2, B copies of the network as one NeuronGroup and one Synapses.

- lif: Brian2's own exact integration, as ``benchmarks/lif_vs_brian2.py`` builds it (reused).
- izhikevich and hh: the same scheme in Brian2 as explicit update code (a ``run_regularly``
  in the groups slot with our per-cell arithmetic, no ODE): Izhikevich's two half steps of v
  then u; HH's Rush-Larsen gates and exponential-Euler v. Synaptic arrival as ours: the
  tick's raw weights summed per target (``acc``), then ``weight_scale * acc`` on v (izhikevich)
  or on g_syn / g_inh by its sign (hh), after the synapses slot and before resets.

Agreement, bounds stated before measuring:
- lif, izhikevich: spike counts identical per instance and cell (the arithmetic is the same:
  Brian2's C++ compiled with STRICT_FP_FLAGS, no -ffast-math and no FMA contraction, and the
  izhikevich update written one binary operation per statement, so that sympy, which Brian2
  passes every statement through, cannot reorder it; if counts differ the script says so and
  prints no ratio). ``--brian2-fast-math`` keeps Brian2's default flags.
- hh (ours: exp by models/vector_exp.vexp, within 2 ulp of libm's; Brian2: libm's exp):
  per instance and cell, spike counts identical (HH_COUNT_BOUND = 0, in every cell:
  HH_CELL_FRACTION = 1.0); every spike of the first HH_TIME_INSTANCES instances at the same
  step or one step apart (HH_TIME_BOUND_STEPS); the first cell's v trace (instance 0) within
  HH_V_RMS_BOUND_MV RMS. Stated before the run that checks them; a ratio is printed only
  where all hold.
- NEURON (``neuron`` on PyPI, its built-in ``hh`` mechanism, fixed dt): one cell, a
  10 uA/cm2 step for 100 ms from rest; same number of spikes and every spike time within
  NEURON_SPIKE_BOUND_MS, like with like (``neuron_check``): ours at dt against the converged
  solution (NEURON's Crank-Nicolson with exact rates at dt / 64), and ours against NEURON's
  backward Euler and Crank-Nicolson at dt / 8 (exact rates). NEURON's default at dt
  (backward Euler, rate tables) is itself 0.32 ms off the converged solution there (its
  first-order error; ours: 0.04 ms), so ours against it is printed, not checked.

Timing as lif_vs_brian2.py: our whole ``Simulation.run`` after a warm-up call; Brian2's
runtime cython mode (``net.run`` from a stored state) and cpp_standalone (its own measurement
of the main loop, 1 thread and all cores), ``--repeats`` runs each side, medians (min-max).
Beside each wall ratio a CPU ratio: ours and Brian2's runtime modes this process's CPU time
(all threads), standalone's main-loop time without OpenMP (itself std::clock() CPU time) and
the program's CPU time with it. On a shared, loaded host, where our wall time is mostly
waiting for a core while Brian2 standalone's "run" time is CPU time, read the CPU ratio.
The target verdict: ours at least 10x Brian2's best mode at B = 64 and 1024, 3x at B = 1.
On a shared machine measure short (``--ticks``) and say so; hh runs ``--hh-ticks`` of
0.025 ms and ``--hh-batches``. Needs ``.venv-bench`` (``bash benchmarks/setup_env.sh``):

    .venv-bench/bin/python benchmarks/models_vs_brian2.py
    .venv-bench/bin/python benchmarks/models_vs_brian2.py --models hh --hh-batches 1 64 --hh-ticks 2000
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

import lif_vs_brian2 as lifb  # noqa: E402
from _common import Timer, load_after, load_connectome, machine_line, ratio  # noqa: E402

HH_COUNT_BOUND = 0  # spikes per cell and instance: identical counts
HH_CELL_FRACTION = 1.0  # of the cells, in every instance
HH_TIME_INSTANCES = 16  # spike times compared in the first instances (every cell)
HH_TIME_BOUND_STEPS = 1
# last bits of exp (vexp vs libm) grow through the network's 1000 steps; a single cell's
# 4000 steps under a step current differ by 1.5e-12 mV RMS (tests/engine/test_hh_vector_step.py)
HH_V_RMS_BOUND_MV = 1e-6
NEURON_SPIKE_BOUND_MS = 0.25
TARGETS = {1: 3.0, 64: 10.0, 1024: 10.0}
# strict IEEE double arithmetic in Brian2's C++, as numba compiles ours (no fast-math flags, no
# FMA contraction): with the same operations in the same order the spikes are identical
STRICT_FP_FLAGS = ("-w", "-O3", "-march=native", "-fno-fast-math", "-ffp-contract=off", "-std=c++11")
# v <- v + half * ((((0.04 * v) * v + 5.0 * v) + 140.0) - u) + i_in), our order of operations
IZH_HALF_STEP = ["q1 = 0.04 * v", "q1 = q1 * v", "q2 = 5.0 * v", "q1 = q1 + q2", "q1 = q1 + 140.0", "q1 = q1 - u",
                 "q1 = q1 + i_in", "q1 = half * q1", "v = v + q1"]


def _one(params, key):
    vals = np.unique(params[key])
    if vals.size != 1:
        raise SystemExit(f"this benchmark assumes one value of {key} for every cell")
    return float(vals[0])


# -- Brian2 builders: (net, spike monitor, state monitor or None) ---------------------------
def _edges(network, n_instances):
    n = network.n_cells
    pre = np.asarray(network.pre, np.int64)
    post = np.asarray(network.post, np.int64)
    offs = (np.arange(n_instances, dtype=np.int64) * n)[:, None]
    return pre, post, np.asarray(network.weight, np.float64), offs


def _electrodes(b2, network, n_instances, events, dt_s, group, on_pre):
    """The electrode cells' out-synapses, driven by a SpikeGeneratorGroup."""
    tick, cell, inst = events
    if not tick.size:
        return []
    n = network.n_cells
    pre, post, w, offs = _edges(network, n_instances)
    gen = b2.SpikeGeneratorGroup(n_instances * n, inst * n + cell, tick * dt_s * b2.second, name="electrodes")
    sel = np.isin(pre, np.unique(cell))
    esyn = b2.Synapses(gen, group, "w : 1", on_pre=on_pre, name="electrode_synapses")
    esyn.connect(i=(pre[sel][None, :] + offs).ravel(), j=(post[sel][None, :] + offs).ravel())
    esyn.w = np.tile(w[sel], n_instances)
    return [gen, esyn]


def _synapses(b2, network, n_instances, group, on_pre):
    pre, post, w, offs = _edges(network, n_instances)
    syn = b2.Synapses(group, group, "w : 1", on_pre=on_pre, name="synapses")
    syn.connect(i=(pre[None, :] + offs).ravel(), j=(post[None, :] + offs).ravel())
    syn.w = np.tile(w, n_instances)
    return syn


def build_izhikevich(b2, network, n_instances, events, dt_s, record):
    p = network.populations[0].params
    ns = {k: _one(p, k) for k in ("a", "b", "c", "d", "v_peak_mv", "v_min_mv", "weight_scale")}
    ns["half"] = 0.5 * dt_s * 1e3
    ns["dt_ms"] = dt_s * 1e3
    eqs = "v : 1\nu : 1\nacc : 1\ni_ext : 1"
    group = b2.NeuronGroup(n_instances * network.n_cells, eqs, threshold="v >= v_peak_mv",
                           reset="v = c\nu = u + d", namespace=ns, name="cells")
    group.v = -65.0
    group.u = ns["b"] * -65.0
    # our step (models/izhikevich.py), one binary operation per statement: Brian2 passes each
    # statement through sympy, which reorders a longer sum (``0.04 * v * v + 5.0 * v + 140.0 - u
    # + i_in`` became ``(140.0 + ((i_in + 0.04 * v ** 2) + 5.0 * v)) - u``, other roundings);
    # a binary operation it can only commute, which IEEE arithmetic rounds the same
    # (the step starts from v bounded to [v_min_mv, v_peak_mv], as models/izhikevich.py's does)
    group.run_regularly("\n".join(["i_in = i_ext", "v = clip(v, v_min_mv, v_peak_mv)"] + IZH_HALF_STEP * 2 +
                                   ["dt_a = dt_ms * a", "bv = b * v",
                                    "du = bv - u", "u = u + dt_a * du"]),
                        when="groups", name="step")
    group.run_regularly("v = v + weight_scale * acc\nacc = 0", when="after_synapses", name="arrive")
    return _finish(b2, network, n_instances, events, dt_s, group, "acc_post += w", record)


def build_hh(b2, network, n_instances, events, dt_s, record):
    p = network.populations[0].params
    keys = ("g_na", "g_k", "g_l", "e_na_mv", "e_k_mv", "e_l_mv", "c_m", "celsius", "v_spike_mv", "weight_scale",
            "e_rev_mv", "e_rev_inh_mv", "syn_decay")
    ns = {k: _one(p, k) for k in keys}
    ns["dt_ms"] = dt_s * 1e3
    ns["q"] = 3.0 ** ((ns["celsius"] - 6.3) / 10.0)
    eqs = "\n".join(f"{v} : 1" for v in ("v", "m", "h", "n", "latch", "g_syn", "g_inh", "acc", "i_ext"))
    group = b2.NeuronGroup(n_instances * network.n_cells, eqs, threshold="v >= v_spike_mv and latch == 0",
                           reset="latch = 1", namespace=ns, name="cells")
    from worminator.models.hh import V_REST_MV, rates

    r = rates.py_func(V_REST_MV)
    group.v = V_REST_MV
    group.m, group.h, group.n = (r[2 * k] / (r[2 * k] + r[2 * k + 1]) for k in range(3))
    # composer's conductance input, then models/hh.py's scheme in its textbook form (hh.py
    # forms the same quantities with its operations associated for a short dependency chain
    # and libm's exp as vexp: each within a few ulp of these; vtrap's branch at |x / y| < 1e-6
    # left out: there the plain quotient is within 1e-8)
    code = """
    i_in = i_ext + g_syn * (e_rev_mv - v) + g_inh * (e_rev_inh_mv - v)
    g_syn = g_syn * syn_decay
    g_inh = g_inh * syn_decay
    a_m = 0.1 * ((-(v + 40.0)) / (exp((-(v + 40.0)) / 10.0) - 1.0))
    b_m = 4.0 * exp(-(v + 65.0) / 18.0)
    a_h = 0.07 * exp(-(v + 65.0) / 20.0)
    b_h = 1.0 / (exp(-(v + 35.0) / 10.0) + 1.0)
    a_n = 0.01 * ((-(v + 55.0)) / (exp((-(v + 55.0)) / 10.0) - 1.0))
    b_n = 0.125 * exp(-(v + 65.0) / 80.0)
    m = a_m / (a_m + b_m) + (m - a_m / (a_m + b_m)) * exp(-dt_ms * (q * (a_m + b_m)))
    h = a_h / (a_h + b_h) + (h - a_h / (a_h + b_h)) * exp(-dt_ms * (q * (a_h + b_h)))
    n = a_n / (a_n + b_n) + (n - a_n / (a_n + b_n)) * exp(-dt_ms * (q * (a_n + b_n)))
    g_na_open = g_na * m * m * m * h
    g_k_open = g_k * (n * n) * (n * n)
    g_total = g_na_open + g_k_open + g_l
    v_inf = (g_na_open * e_na_mv + g_k_open * e_k_mv + g_l * e_l_mv + i_in) / g_total
    v = v_inf + (v - v_inf) * exp(-dt_ms * g_total / c_m)
    latch = latch * int(v >= v_spike_mv)
    """
    group.run_regularly("\n".join(s.strip() for s in code.strip().splitlines()), when="groups", name="step")
    group.run_regularly("g_syn = g_syn + weight_scale * acc * int(acc >= 0)\n"
                        "g_inh = g_inh - weight_scale * acc * int(acc < 0)\nacc = 0",
                        when="after_synapses", name="arrive")
    return _finish(b2, network, n_instances, events, dt_s, group, "acc_post += w", record)


def _finish(b2, network, n_instances, events, dt_s, group, on_pre, record):
    objects = [group, _synapses(b2, network, n_instances, group, on_pre)]
    objects += _electrodes(b2, network, n_instances, events, dt_s, group, on_pre)
    spikes = b2.SpikeMonitor(group, record=False, name="spikes")
    objects.append(spikes)
    state = None
    if record is not None:
        state = b2.StateMonitor(group, "v", record=[int(record)], when="end", name="trace")
        # spike times of the first instances (hh's bound on spike times)
        times = b2.SpikeMonitor(group[:min(n_instances, HH_TIME_INSTANCES) * network.n_cells], record=True,
                                name="spike_times")
        objects += [state, times]
        state = (state, times)
    return b2.Network(*objects), spikes, state


def build_lif(b2, network, n_instances, events, dt_s, record):
    net, spikes = lifb.build_brian2(network, n_instances, 0, events, dt_s)
    return net, spikes, None


BUILDERS = {"lif": build_lif, "izhikevich": build_izhikevich, "hh": build_hh}


# -- running Brian2 ---------------------------------------------------------------------------
def _counts(spikes, network, n_instances):
    return np.asarray(spikes.count[:], np.int64).reshape(n_instances, network.n_cells)


def run_brian2(model, mode, network, n_instances, n_ticks, events, repeats, workdir, threads, record):
    """(counts of every repeat, v trace of the last or None, timings)."""
    import brian2 as b2

    dt_s = network.dt_s
    standalone = mode == "cpp_standalone"
    if standalone:
        b2.set_device("cpp_standalone", build_on_run=False, directory=None)
        b2.prefs.devices.cpp_standalone.openmp_threads = threads
    else:
        b2.prefs.codegen.target = mode
    b2.defaultclock.dt = dt_s * b2.second
    timer, cpu, counts = Timer(), Timer(), []
    try:
        t0 = time.perf_counter()
        net, spikes, state = BUILDERS[model](b2, network, n_instances, events, dt_s, record)
        if standalone:
            net.run(n_ticks * dt_s * b2.second, namespace={})
            setup = time.perf_counter() - t0
            t0 = time.perf_counter()
            b2.device.build(directory=workdir, compile=True, run=False, clean=True)
            build = time.perf_counter() - t0
            for _ in range(repeats):
                c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                b2.device.run(directory=workdir, with_output=False, run_args=[])
                c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                timer.samples.append(float(b2.device._last_run_time))
                # as lif_vs_brian2.py: the main-loop time is std::clock() (CPU) without OpenMP;
                # with it, the whole program's CPU time (start-up included: an upper bound)
                cpu.samples.append(float(b2.device._last_run_time) if threads == 0 else
                                   c1.ru_utime + c1.ru_stime - c0.ru_utime - c0.ru_stime)
                counts.append(_counts(spikes, network, n_instances))
        else:
            setup = time.perf_counter() - t0
            t0 = time.perf_counter()
            net.run(0 * b2.second, namespace={})  # compiles (or loads) the code objects untimed
            build = time.perf_counter() - t0
            net.store("start")
            for _ in range(repeats):
                net.restore("start")
                c0 = time.process_time()
                with timer:
                    net.run(n_ticks * dt_s * b2.second, namespace={})
                cpu.samples.append(time.process_time() - c0)
                counts.append(_counts(spikes, network, n_instances))
        trace = None
        if state is not None:  # (v of the recorded cell, (instance, cell, tick) of each spike)
            trace_mon, times = state
            i = np.asarray(times.i[:], np.int64)
            tick = np.rint(np.asarray(times.t[:] / b2.second) / dt_s).astype(np.int64)
            trace = (np.asarray(trace_mon.v[0], np.float64), _spike_table(i // network.n_cells,
                                                                          i % network.n_cells, tick))
    finally:
        if standalone:
            b2.device.reinit()
            b2.device.activate()
            b2.set_device("runtime")
    return counts, trace, {"setup_s": setup, "build_s": build, "timer": timer, "cpu": cpu}


def run_ours(network, n_instances, n_ticks, events, repeats, record):
    from worminator.engine import Schedule, Simulation

    tick, cell, inst = events
    timer, cpu, counts, trace = Timer(), Timer(), None, None
    for r in range(repeats + 1):  # the first call warms up (loads or compiles the kernel)
        sim = Simulation(network, n_instances)
        schedule = Schedule(tick, cell, inst)
        c0, t0 = time.process_time(), time.perf_counter()
        sim.run(n_ticks, schedule, record=False)
        if r:
            timer.samples.append(time.perf_counter() - t0)
            cpu.samples.append(time.process_time() - c0)  # all threads of this process
        counts = sim.spike_count.copy()
    if record is not None:  # untimed: one cell's v (instance 0), the first instances' spikes
        sim = Simulation(network, n_instances)
        sim.record(network.cells[record])
        v = sim.run(n_ticks, Schedule(tick, cell, inst)).state[:, 0, 0].astype(np.float64)
        k = min(n_instances, HH_TIME_INSTANCES)
        keep = inst < k
        sim = Simulation(network, k)
        sim.record()
        t_f, i_f, c_f = np.nonzero(sim.run(n_ticks, Schedule(tick[keep], cell[keep], inst[keep])).fired)
        trace = (v, _spike_table(i_f, c_f, t_f))
    return counts, trace, timer, cpu


def _spike_table(inst, cell, tick):
    """(K, 3) int64 rows (instance, cell, tick), sorted."""
    rows = np.stack([np.asarray(inst, np.int64), np.asarray(cell, np.int64), np.asarray(tick, np.int64)], axis=1)
    return rows[np.lexsort((rows[:, 2], rows[:, 1], rows[:, 0]))]


def _spike_time_error(ours, theirs):
    """Largest |tick difference| between the k-th spikes of each (instance, cell), or None
    when some (instance, cell) spiked a different number of times."""
    if ours.shape != theirs.shape or not np.array_equal(ours[:, :2], theirs[:, :2]):
        return None
    return int(np.abs(ours[:, 2] - theirs[:, 2]).max()) if ours.size else 0


def agree(model, ours, theirs, our_trace, their_trace):
    """(within the stated bounds, description)."""
    same = np.all(ours == theirs, axis=1)
    text = (f"counts identical in {int(same.sum())}/{same.size} instances ({int(ours.sum())} vs "
            f"{int(theirs.sum())} spikes)")
    if model != "hh":
        return bool(same.all()), text
    close = np.abs(ours - theirs) <= HH_COUNT_BOUND
    frac = float(close.mean())
    (our_v, our_spikes), (their_v, their_spikes) = our_trace, their_trace
    rms = float(np.sqrt(np.mean((our_v - their_v) ** 2)))
    steps = _spike_time_error(our_spikes, their_spikes)
    ok = frac >= HH_CELL_FRACTION and rms <= HH_V_RMS_BOUND_MV and steps is not None and steps <= HH_TIME_BOUND_STEPS
    k = int(our_spikes[:, 0].max()) + 1 if our_spikes.size else 0
    return ok, (f"{text}; cells within {HH_COUNT_BOUND} spike: {frac:.4f} (bound {HH_CELL_FRACTION}); "
                f"spike times of {k} instances ({our_spikes.shape[0]} spikes): "
                f"{'counts differ' if steps is None else f'at most {steps} step(s) apart'} "
                f"(bound {HH_TIME_BOUND_STEPS}); v RMS {rms:.3g} mV (bound {HH_V_RMS_BOUND_MV})")


# -- NEURON, hh second opinion ----------------------------------------------------------------
#: the converged solution: NEURON's Crank-Nicolson with its exact rates at dt / NEURON_FINE_DT_DIV ** 2
NEURON_FINE_DT_DIV = 8


def _neuron_spikes(dt_ms, secondorder, use_table, amp_ua_cm2, t_ms):
    """Spike times (ms) of NEURON's built-in hh, one cell under a step current from rest.
    secondorder: 0 backward Euler (NEURON's default), 2 Crank-Nicolson; use_table: NEURON's
    default rate tables (hh.mod's TABLE, 1 mV apart, interpolated) or its exact rates."""
    from neuron import h

    h.load_file("stdrun.hoc")
    soma = h.Section(name="soma")
    soma.L = soma.diam = 10.0  # um; the current is scaled by the area below
    soma.nseg, soma.cm = 1, 1.0
    soma.insert("hh")
    seg = soma(0.5)
    seg.hh.el = -54.3
    seg.ena, seg.ek = 50.0, -77.0
    stim = h.IClamp(seg)
    stim.delay, stim.dur = 0.0, t_ms
    stim.amp = amp_ua_cm2 * h.area(0.5, sec=soma) * 1e-8 * 1e3  # uA/cm2 * um2 -> nA
    times = h.Vector()
    nc = h.NetCon(seg._ref_v, None, sec=soma)
    nc.threshold = 0.0
    nc.record(times)
    h.usetable_hh = 1 if use_table else 0
    h.dt, h.celsius, h.secondorder = dt_ms, 6.3, secondorder
    h.finitialize(-65.0)
    h.continuerun(t_ms)
    return np.asarray(times)


def _our_spikes(dt_ms, amp_ua_cm2, t_ms):
    from worminator.connectome.types import Connectome
    from worminator.engine import Simulation, compile_network

    none = np.zeros(0, np.int64)
    net = compile_network(Connectome(["c0"], none, none, np.zeros(0)), "hh", readout=None, dt_s=dt_ms * 1e-3)
    sim = Simulation(net, 1)
    sim.stimulate("c0", mode="inject", value=amp_ua_cm2, ticks=[0])
    return (np.flatnonzero(sim.run(round(t_ms / dt_ms)).fired[:, 0, 0]) + 1) * dt_ms


def _max_error_ms(a, b):
    return float(np.max(np.abs(a - b))) if a.size == b.size and a.size else float("nan")


def neuron_check(dt_ms=0.025, amp_ua_cm2=10.0, t_ms=100.0):
    """NEURON's hh vs ours, one cell under a step: [(ok or None, text), ...]; ok None: a
    figure printed for the record, not a check.

    Like with like: ours (Rush-Larsen gates, exponential-Euler v) and NEURON's two fixed-step
    schemes (secondorder=0: backward Euler, its default; 2: Crank-Nicolson) are different
    discretisations of the same equations, each with its own O(dt) or O(dt^2) error, and
    NEURON by default interpolates its rates in tables 1 mV apart (``usetable_hh``). So the
    checks (every spike within NEURON_SPIKE_BOUND_MS, same count) compare each scheme at
    dt with the converged solution (NEURON, Crank-Nicolson, exact rates, dt / 64), and ours
    with NEURON at dt / 8 where both schemes converge; ours against NEURON's default at dt,
    where the difference is mostly backward Euler's own error, is printed beside them."""
    try:
        import neuron  # noqa: F401
    except ImportError:
        return [(None, "NEURON not installed (pip install neuron into .venv-bench)")]
    from neuron import h

    fine = dt_ms / NEURON_FINE_DT_DIV
    ref = _neuron_spikes(fine / NEURON_FINE_DT_DIV, 2, False, amp_ua_cm2, t_ms)
    ours, ours_fine = _our_spikes(dt_ms, amp_ua_cm2, t_ms), _our_spikes(fine, amp_ua_cm2, t_ms)
    head = f"NEURON {h.nrnversion(5)} hh, one cell, {amp_ua_cm2:g} uA/cm2 for {t_ms:g} ms"

    def check(a, b, what, note=None):
        """(ok, text) of a check; with ``note``, (None, text): a figure for the record."""
        err = _max_error_ms(a, b)
        ok = a.size == b.size and bool(np.all(np.abs(a - b) <= NEURON_SPIKE_BOUND_MS))
        verdict = ("within" if ok else "OUTSIDE") if note is None else note
        bound = f" (bound {NEURON_SPIKE_BOUND_MS} ms)" if note is None else ""
        return (ok if note is None else None,
                f"{head}: {what}: {b.size} vs {a.size} spikes, max spike-time difference {err:.3g} ms{bound}: "
                f"{verdict}")

    conv = f"the converged solution (NEURON Crank-Nicolson, exact rates, dt {fine / NEURON_FINE_DT_DIV:g} ms)"
    out = [check(ours, ref, f"ours at dt {dt_ms} ms vs {conv}")]
    for order, name in ((0, "backward Euler"), (2, "Crank-Nicolson")):
        for table in (True, False):
            rates = "rate tables (its default)" if table else "exact rates"
            theirs = _neuron_spikes(dt_ms, order, table, amp_ua_cm2, t_ms)
            out.append(check(theirs, ref, f"NEURON {name} (secondorder={order}), {rates}, dt {dt_ms} ms vs "
                                          f"{conv}", note="NEURON's own error at this dt, for the record"))
            if order == 0 and table:
                out.append(check(ours, theirs, f"ours vs NEURON's default (backward Euler, rate tables) at dt "
                                               f"{dt_ms} ms", note="not a check: mostly backward Euler's own error "
                                                                   "at this dt (the line above)"))
    for order, name in ((0, "backward Euler"), (2, "Crank-Nicolson")):
        theirs = _neuron_spikes(fine, order, False, amp_ua_cm2, t_ms)
        out.append(check(ours_fine, theirs, f"ours vs NEURON {name} (secondorder={order}), exact rates, both at dt "
                                            f"{fine:g} ms"))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--connectome", default="celegans")
    ap.add_argument("--models", nargs="+", default=["lif", "izhikevich", "hh"], choices=list(BUILDERS))
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024])
    ap.add_argument("--ticks", type=int, default=1000, help="ticks of 1 ms (lif, izhikevich)")
    ap.add_argument("--hh-batches", type=int, nargs="+", default=[1, 64, 1024])
    ap.add_argument("--hh-ticks", type=int, default=4000, help="ticks of 0.025 ms (hh)")
    ap.add_argument("--modes", nargs="+", default=["cython", "cpp_standalone"], choices=["numpy", "cython",
                                                                                           "cpp_standalone"])
    ap.add_argument("--standalone-threads", type=int, nargs="+", default=sorted({1, os.cpu_count() or 1}))
    ap.add_argument("--p-stim", type=float, default=0.2, help="probability of an electrode set per instance-tick")
    ap.add_argument("--p-touch", type=float, default=0.5)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--brian2-fast-math", action="store_true",
                    help="compile Brian2 with its default flags (-ffast-math: may reassociate, spikes may differ); "
                         f"default: {' '.join(STRICT_FP_FLAGS)}")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)

    import brian2 as b2

    from worminator.engine import compile_network

    b2.prefs.logging.console_log_level = "WARNING"
    if not args.brian2_fast_math:
        b2.prefs.codegen.cpp.extra_compile_args_gcc = list(STRICT_FP_FLAGS)
    flags = " ".join(b2.prefs.codegen.cpp.extra_compile_args_gcc)
    connectome, source = load_connectome(args.connectome)
    print(f"# models vs Brian2 {b2.__version__}: {source}; electrode sets with p={args.p_stim} per instance-tick; "
          f"{args.repeats} timed runs per side; Brian2's C++ (cython and standalone) compiled with: {flags}")
    print("# " + machine_line())
    results, verdicts = [], []
    workroot = Path(tempfile.mkdtemp(prefix="wm-models-"))
    try:
        if "hh" in args.models:
            # like with like: each scheme against the converged solution, and both converged
            # (neuron_check's docstring); ours vs NEURON's default at dt printed, not checked
            for ok, text in neuron_check():
                print(f"# {text}")
                results.append({"neuron_check": text, "ok": ok})
        for model in args.models:
            network = compile_network(connectome, model)
            batches = args.hh_batches if model == "hh" else args.batches
            n_ticks = args.hh_ticks if model == "hh" else args.ticks
            record = 0 if model == "hh" else None
            print(f"## {model}: {network.n_cells} cells, {network.n_edges} edges, {n_ticks} ticks of "
                  f"{network.dt_s * 1e3:g} ms")
            for B in batches:
                events = lifb.electrode_events(network, B, n_ticks, args.p_stim, args.p_touch, args.seed)
                ours, our_trace, timer, our_cpu = run_ours(network, B, n_ticks, events, args.repeats, record)
                print(f"{model} B={B:5d}  worminator {timer.seconds()}; CPU {our_cpu.median:.4g} s median")
                row = {"model": model, "batch": B, "ticks": n_ticks, "ours_median_s": timer.median,
                       "ours_cpu_median_s": our_cpu.median, "brian2": {}}
                best = None
                for mode in args.modes:
                    for threads in (args.standalone_threads if mode == "cpp_standalone" else [None]):
                        label = mode if threads is None else f"{mode}/{threads}t"
                        b2.start_scope()
                        counts, trace, t = run_brian2(model, mode, network, B, n_ticks, events, args.repeats,
                                                      str(workroot / f"{model}_{B}_{threads}"),
                                                      0 if threads == 1 else threads, record)
                        checks = [agree(model, ours, c, our_trace, trace) for c in counts]
                        ok = all(c[0] for c in checks)
                        theirs, their_cpu = t.pop("timer"), t.pop("cpu")
                        cpu_ratio = (f"{their_cpu.median / our_cpu.median:.1f}x (CPU {their_cpu.median:.4g} s)"
                                     if ok else "no ratio")
                        print(f"{model} B={B:5d}  brian2 {label:18s} {theirs.seconds()} (build {t['build_s']:.1f} s); "
                              f"{checks[-1][1]}; {'within bounds' if ok else 'NOT within bounds'}; ours is "
                              f"{ratio(theirs, timer, ok)} faster; CPU ratio {cpu_ratio}")
                        row["brian2"][label] = {"median_s": theirs.median, "agree": ok, "detail": checks[-1][1],
                                                "ratio": theirs.median / timer.median if ok else None,
                                                "cpu_median_s": their_cpu.median,
                                                "cpu_ratio": their_cpu.median / our_cpu.median if ok else None}
                        if best is None or theirs.median < best[1].median:
                            best = (label, theirs, ok)
                if best is not None:
                    target = TARGETS.get(B)
                    value = best[1].median / timer.median
                    verdict = ("no verdict: results disagree" if not best[2] else
                               f"{'MET' if target and value >= target else 'NOT MET'} (target {target}x)"
                               if target else "no target at this batch")
                    print(f"{model} B={B:5d}  => vs Brian2's best ({best[0]}): {ratio(best[1], timer, best[2])}; "
                          f"{verdict}")
                    row.update(best_mode=best[0], verdict=verdict)
                    verdicts.append(f"{model} B={B}: {verdict}")
                results.append(row)
    finally:
        shutil.rmtree(workroot, ignore_errors=True)
    print("# verdicts: " + "; ".join(verdicts))
    print(load_after())
    if args.json:
        args.json.write_text(json.dumps({"connectome": source, "machine": machine_line(), "results": results},
                                        indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
