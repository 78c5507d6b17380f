"""Mixed fidelity with and without per-population time steps (docs/models.md "Time").

The issue-10 mixture (hh on the touch-reversal circuit, graded on the ventral cord and the
muscles, lif elsewhere) for one 0.2 s closed-loop period of brain time, timed as
``Simulation(net, robots).step(n_ticks=8000, want_fired=False)`` after a warm-up period:

- shared clock: every population at hh's 0.025 ms (8000 steps each);
- own steps: hh at 0.025 ms (``@dt=0.025ms``), lif and graded at 1 ms (200 steps each).

The two runs integrate lif and graded at different resolutions, so their results differ by
design: this compares costs only (no peer, no agreement check). Prints the machine line,
wall and process CPU medians over the same repeats for both, and the load average.

    python benchmarks/mixed_population_dt.py [--robots 1] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

from _common import Timer, load_after, load_connectome, machine_line

TOUCH_REVERSAL = "ALM*,AVM,PLM*,AVA*,AVD*,AVB*,PVC*"
GRADED = "DA*,DB*,DD*,VA*,VB*,VD*,AS[0-9]*,MDL*,MDR*,MVL*,MVR*"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    from worminator.engine import Simulation, compile_network

    worm, source = load_connectome()
    print(machine_line())
    print(f"# {source}, {args.robots} robot(s), one 0.2 s period per sample, {args.repeats} repeats each")
    setups = {
        "shared clock (all 0.025 ms)": [("hh", TOUCH_REVERSAL), ("graded", GRADED)],
        "own steps (hh 0.025 ms, rest 1 ms)": [("hh", f"{TOUCH_REVERSAL}@dt=0.025ms"), ("graded", GRADED)],
    }
    results = {}
    for label, pops in setups.items():
        net = compile_network(worm, "lif", populations=pops, readout="published")
        steps = net.steps_per_period(0.2)
        sim = Simulation(net, args.robots, seed=0, random_initial_state=True)
        sim.step(n_ticks=steps, want_fired=False)  # warm-up: compiles the composed kernels
        wall, cpu = Timer(), []
        for _ in range(args.repeats):
            c0 = time.process_time()
            with wall:
                sim.step(n_ticks=steps, want_fired=False)
            cpu.append(time.process_time() - c0)
        results[label] = (wall, statistics.median(cpu))
        per = ", ".join(f"{p['model']} {p['brain_dt_s'] * 1e3:g} ms x {p['steps_per_period']}"
                        for p in net.brain_time(0.2)["populations"])
        print(f"{label}: wall {wall.seconds()}, CPU median {statistics.median(cpu):.3g} s per period ({per})")
    (w0, c0), (w1, c1) = results.values()
    print(f"own steps vs shared clock: {w0.median / w1.median:.2f}x wall, {c0 / c1:.2f}x CPU (medians; "
          "results differ by design: lif and graded at 1 ms instead of 0.025 ms)")
    print(load_after())


if __name__ == "__main__":
    main()
