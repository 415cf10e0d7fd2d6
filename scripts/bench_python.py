#!/usr/bin/env python3
"""Benchmarks of the Python package against the command line, in one run on one machine
(the book's Performance page, "Python"). Run from the repository root, with the package
installed and the release binary built:

    python scripts/bench_python.py [--repeats 5] [--loop-seconds 30] [--json out.json]

1. `sim.run(60_000)` of the default scene against `culturesim run` of the same scene and seed,
   one process each, alternating: the wall time of the 60 s run inside each process (the
   summary's `wall_seconds` for the CLI, the time around `sim.run` in Python; the culture is
   built before either clock starts) and of the whole process; and in the Python process a
   second `sim.run(60_000)` of a new Simulation of the same culture after the first.
2. `sim.loop` at 1 kHz in real time with a controller doing a little numpy per tick (the
   population rate of the tick, a threshold on the detected electrodes, a stimulus now and
   then): ticks, missed deadlines, lag.
3. The loop's own cost per tick: `loop(tick_ms=1, realtime=False)` over N ticks against one
   `run(N)`, per tick.
4. `write_nwb` of the 60 s run.
"""

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import culturesim as cs

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "scenes" / "paper_left_right.toml"
PY_RUN = """
import sys, time, culturesim as cs
scene = cs.load_scene(sys.argv[1], seed=int(sys.argv[2]))
culture = cs.build(scene)
times = []
for _ in range(2):
    sim = cs.Simulation(scene, culture=culture, engine="cpu", history=False)
    t = time.perf_counter(); c = sim.run(60_000); times.append(time.perf_counter() - t)
print(*times, len(c.spikes_neuron))
"""


def cpu_model():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def simd_level():
    try:
        flags = next(l for l in open("/proc/cpuinfo") if l.startswith("flags")).split()
    except (OSError, StopIteration):
        return "unknown"
    for level in ("avx512f", "avx2", "sse4_2"):
        if level in flags:
            return level.upper().replace("F", "F")
    return "baseline"


def bench_run(exe, repeats, seed, env=None):
    cli, py, py_second, cli_proc, py_proc = [], [], [], [], []
    with tempfile.TemporaryDirectory() as d:
        summary = Path(d) / "s.json"
        for _ in range(repeats):
            t = time.perf_counter()
            subprocess.run(
                [exe, "run", str(SCENE), "--seed", str(seed), "--duration", "60",
                 "--engine", "cpu", "--summary", str(summary)],
                check=True, capture_output=True,
            )
            cli_proc.append(time.perf_counter() - t)
            cli.append(json.loads(summary.read_text())["wall_seconds"])
            t = time.perf_counter()
            out = subprocess.run(
                [sys.executable, "-c", PY_RUN, str(SCENE), str(seed)],
                check=True, capture_output=True, text=True, env=env,
            )
            py_proc.append(time.perf_counter() - t)
            first, second = out.stdout.split()[:2]
            py.append(float(first))
            py_second.append(float(second))
    return {
        "cli_run_s": cli, "python_run_s": py, "python_second_run_s": py_second,
        "cli_process_s": cli_proc, "python_process_s": py_proc,
        "ratio_median": statistics.median(py) / statistics.median(cli),
        "ratio_second_median": statistics.median(py_second) / statistics.median(cli),
    }


def bench_loop(seconds, seed):
    scene = cs.load_scene(SCENE, seed=seed)
    sim = cs.Simulation(scene, engine="cpu", history=False)
    sim.run(1000)
    names = sim.electrode_names
    left = [n for n in names if int(n[0]) <= 4 and n != "15"]
    rates = []
    for tick in sim.loop(tick_ms=1, realtime=True, duration_ms=int(seconds * 1000)):
        # A little numpy per tick: the tick's population count and pad power, a decision.
        rates.append(tick.spikes_neuron.size)
        power = float(np.square(tick.pads).mean())
        if len(tick.detected) >= 3 and power >= 0.0:
            sim.stimulate(left[:4])
    return sim.loop_stats()


def bench_overhead(ticks, seed):
    scene = cs.load_scene(SCENE, seed=seed)
    culture = cs.build(scene)
    a = cs.Simulation(scene, culture=culture, engine="cpu", history=False)
    a.run(1000)
    t = time.perf_counter()
    a.run(ticks)
    one = time.perf_counter() - t
    b = cs.Simulation(scene, culture=culture, engine="cpu", history=False)
    b.run(1000)
    t = time.perf_counter()
    for _ in b.loop(tick_ms=1, realtime=False, duration_ms=ticks):
        pass
    looped = time.perf_counter() - t
    return {
        "ticks": ticks,
        "run_us_per_step": one / ticks * 1e6,
        "loop_us_per_tick": looped / ticks * 1e6,
        "overhead_us_per_tick": (looped - one) / ticks * 1e6,
    }


def bench_nwb(seed):
    scene = cs.load_scene(SCENE, seed=seed)
    sim = cs.Simulation(scene, engine="cpu")
    sim.run(60_000)
    import culturesim.nwb  # noqa: F401  (pynwb imported before the clock starts)
    import pynwb  # noqa: F401

    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        sim.write_nwb(Path(d) / "run.nwb")
        wall = time.perf_counter() - t
        size = (Path(d) / "run.nwb").stat().st_size
    return {"write_s": wall, "bytes": size}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--loop-seconds", type=float, default=30.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", type=Path)
    p.add_argument("--exe", default=os.environ.get("CULTURESIM_BIN", str(ROOT / "target/release/culturesim")))
    a = p.parse_args(argv)
    result = {
        "date": time.strftime("%Y-%m-%d"),
        "cpu": cpu_model(),
        "simd": simd_level(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "run_60s": bench_run(a.exe, a.repeats, a.seed),
        # numpy's OpenBLAS starts a thread per core that spins while idle: on two cores it takes
        # time from the engine's threads. The same with its pool at one thread.
        "run_60s_openblas_1": bench_run(
            a.exe, a.repeats, a.seed, env=dict(os.environ, OPENBLAS_NUM_THREADS="1")
        ),
        "loop_1khz": bench_loop(a.loop_seconds, a.seed),
        "loop_overhead": bench_overhead(20_000, a.seed),
        "nwb_60s": bench_nwb(a.seed),
    }
    text = json.dumps(result, indent=2)
    print(text)
    if a.json:
        a.json.write_text(text + "\n")


if __name__ == "__main__":
    main()
