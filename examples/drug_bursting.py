"""A drug washed into a running culture, and its effect on network bursts measured with numpy.

The culture of the paper scene, unstimulated (``scenes/control_no_stimulation.toml``), runs a
baseline; then ``sim.apply_drug("bicuculline", 10.0, wash_in_s=5.0)`` starts a wash-in, which
runs unanalysed, and the same length again is recorded under the drug. Network bursts are found
in each window's neuron spikes (``Chunk.spikes_t_ms``, ``Chunk.spikes_neuron``) with numpy: the
population's spikes in 10 ms bins; a bin is active when it holds at least 5 x the window's
median count and at least 0.5 % of the neurons; active bins less than 50 ms apart make one
burst, kept when at least 5 % of the neurons spiked in it. That is the library's neuron-level
rule (docs/src/model/bursts.md) made non-causal (one median per window), and its count is
printed beside the library's own (``sim.summary()["bursts"]["neurons"]["count"]``).

What bicuculline does in this model (docs/src/model/pharmacology.md): it blocks GABA_A
receptors, i.e. it scales the inhibitory synaptic input by 1 / (1 + c / 2 uM) (IC50 2 uM,
Hill 1), and nothing else. The book measures, on this culture over 300 s: the rate up 40-60 %,
bursts about 20 % longer, about as many bursts a minute. With a few bursts a minute, windows
much shorter than the default 300 s are too few bursts to show it.

    python examples/drug_bursting.py                 # 300 s baseline, 300 s under the drug
    python examples/drug_bursting.py --seconds 10    # quick (CI): too short to mean much
"""

import argparse
import math
import sys
from pathlib import Path

import culturesim as cs
import numpy as np

SCENE = Path(__file__).resolve().parent.parent / "scenes" / "control_no_stimulation.toml"
BICUCULLINE_IC50_UM = 2.0  # docs/src/model/pharmacology.md
BIN_MS = 10
MERGE_MS = 50


def network_bursts(chunk, neurons):
    """Network bursts of a chunk: a list of (start_ms, end_ms, spikes, recruitment)."""
    steps = chunk.spikes_t_ms - 1 - chunk.t0_ms  # a spike of step n is stamped n + 1 ms
    counts = np.bincount(steps // BIN_MS, minlength=-(-chunk.steps // BIN_MS))
    threshold = max(5 * np.median(counts), 0.005 * neurons)
    active = np.flatnonzero(counts >= threshold)
    if active.size == 0:
        return []
    split = np.diff(active) * BIN_MS > MERGE_MS
    starts = np.r_[active[0], active[1:][split]] * BIN_MS
    ends = (np.r_[active[:-1][split], active[-1]] + 1) * BIN_MS
    bursts = []
    for a, b in zip(starts, ends):
        inside = (steps >= a) & (steps < b)
        recruitment = np.unique(chunk.spikes_neuron[inside]).size / neurons
        if recruitment >= 0.05:
            bursts.append((chunk.t0_ms + a, chunk.t0_ms + b, int(inside.sum()), recruitment))
    return bursts


def statistics(chunk, neurons):
    b = network_bursts(chunk, neurons)
    minutes = chunk.steps / 60_000
    starts = np.array([x[0] for x in b], dtype=float)
    return {
        "rate_hz": len(chunk.spikes_t_ms) / neurons / (chunk.steps / 1000),
        "bursts": len(b),
        "per_min": len(b) / minutes,
        "median_ms": float(np.median([x[1] - x[0] for x in b])) if b else float("nan"),
        "recruitment": float(np.median([x[3] for x in b])) if b else float("nan"),
        "ibi_s": float(np.mean(np.diff(starts)) / 1000) if len(b) > 1 else float("nan"),
        "in_bursts": sum(x[2] for x in b) / max(1, len(chunk.spikes_t_ms)),
    }


def library_count(sim):
    return sim.summary()["bursts"]["neurons"]["count"]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--seconds",
        type=float,
        default=300.0,
        help="length of the baseline and of the drug window (default 300)",
    )
    p.add_argument("--concentration", type=float, default=10.0, help="µM (default 10)")
    p.add_argument("--wash-in-s", type=float, default=5.0, help="wash-in, s (default 5)")
    p.add_argument("--seed", type=int, default=1, help="culture and run seed (default 1)")
    args = p.parse_args(argv)
    ms = round(args.seconds * 1000)
    if ms < 1000:
        p.error("--seconds must be at least 1")

    sim = cs.Simulation(cs.load_scene(SCENE, seed=args.seed))
    neurons = sim.neurons
    baseline = sim.run(ms)
    lib_baseline = library_count(sim)
    sim.apply_drug("bicuculline", args.concentration, wash_in_s=args.wash_in_s)
    sim.run(round(args.wash_in_s * 1000))
    lib_before = library_count(sim)
    drug = sim.run(ms)
    lib_drug = library_count(sim) - lib_before

    left = 1 / (1 + args.concentration / BICUCULLINE_IC50_UM)
    print(
        f"bicuculline {args.concentration:g} µM blocks GABA_A receptors: in this model it "
        f"scales the inhibitory synaptic input alone, to {left:.0%} of it"
    )
    print(
        f"seed {args.seed}, {neurons} neurons, no stimulation; {args.seconds:g} s each, "
        f"the drug's window after a {args.wash_in_s:g} s wash-in"
    )
    a, b = statistics(baseline, neurons), statistics(drug, neurons)
    rows = [
        ("mean rate per neuron (Hz)", "rate_hz", "{:.3f}"),
        ("network bursts (numpy)", "bursts", "{:d}"),
        ("  per minute", "per_min", "{:.1f}"),
        ("  median duration (ms)", "median_ms", "{:.0f}"),
        ("  median recruitment", "recruitment", "{:.2f}"),
        ("  mean inter-burst interval (s)", "ibi_s", "{:.1f}"),
        ("  spikes in bursts", "in_bursts", "{:.0%}"),
    ]

    def show(fmt, v):
        return "-" if isinstance(v, float) and math.isnan(v) else fmt.format(v)  # NaN: undefined

    print(f"{'':32} {'baseline':>10} {'bicuculline':>12}")
    for label, key, fmt in rows:
        print(f"{label:32} {show(fmt, a[key]):>10} {show(fmt, b[key]):>12}")
    print(f"{'network bursts (library)':32} {lib_baseline:>10d} {lib_drug:>12d}")

    def change(k):
        return show("{:+.0%}", b[k] / a[k] - 1 if a[k] else float("nan"))

    print(
        f"under bicuculline: rate {change('rate_hz')}, bursts a minute "
        f"{change('per_min')}, median burst duration {change('median_ms')}"
    )
    print(
        "the book's measurement on this culture (Culture statistics, Drugs): rate +40 to +60 %, "
        "bursts about 20 % longer, about as many a minute"
    )
    if args.seconds < 120:
        print(
            f"(only {args.seconds:g} s per window: too few bursts for these changes to mean much)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
