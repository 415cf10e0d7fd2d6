"""A closed loop written in Python: a controller reads the culture's detected spikes each tick
and picks the pads to stimulate.

The controller balances the two halves of the array: in each tick (10 ms by default) it counts
the backend's spike detections on the left-half and the right-half pads, and when one half
fired more than the other it sends one pulse of the scene's shape (30 mV, 1 ms) to every pad of
the *other* half, at most one pulse each 100 ms (the paper's 10 Hz). What it sends acts from
the next tick, as on a real rig.

The scene is ``scenes/control_no_stimulation.toml``: the paper's culture with no scheduled
stimulation, so every pulse is the controller's. The detector estimates its noise over its
first 3 s (``detector.window``) and detects nothing before, so the loop starts acting after
3 s. The same seed is then run open loop (no stimulation, not paced) for comparison.

    python examples/closed_loop.py                       # 10 s, paced in real time
    python examples/closed_loop.py --fast --duration-ms 5000   # not paced (CI)
"""

import argparse
import sys
from pathlib import Path

import culturesim as cs
import numpy as np

SCENE = Path(__file__).resolve().parent.parent / "scenes" / "control_no_stimulation.toml"
MIN_INTERVAL_MS = 100


def detections_per_half(chunk_or_tick, left):
    """Detections on the left-half and right-half pads (``left``: a mask over electrodes)."""
    e = chunk_or_tick.detected_electrode
    n_left = int(left[e].sum())
    return n_left, len(e) - n_left


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration-ms", type=int, default=10_000, help="loop length (default 10000)")
    p.add_argument("--tick-ms", type=int, default=10, help="tick length (default 10)")
    p.add_argument("--fast", action="store_true", help="do not pace the loop in real time")
    p.add_argument("--seed", type=int, default=1, help="culture and run seed (default 1)")
    args = p.parse_args(argv)
    if args.duration_ms < 1 or args.tick_ms < 1:
        p.error("--duration-ms and --tick-ms must be at least 1")

    scene = cs.load_scene(SCENE, seed=args.seed)
    culture = cs.build(scene)
    # The halves as `stimulate("left")` / `stimulate("right")` take them: left and right of the
    # array's centre (the MCS grid's columns 1-4 and 5-8).
    x = np.asarray(culture.electrodes["x_um"])
    left = x < (x.min() + x.max()) / 2
    records = ~np.asarray(culture.electrodes["reference"])  # the reference records nothing
    n_pads = {"left": int((left & records).sum()), "right": int((~left & records).sum())}

    sim = cs.Simulation(scene, culture=culture)
    pulses = {"left": 0, "right": 0}
    seen = np.zeros(2, dtype=int)
    last_pulse = -MIN_INTERVAL_MS
    first_pulse = None
    for tick in sim.loop(
        tick_ms=args.tick_ms, realtime=not args.fast, duration_ms=args.duration_ms
    ):
        n_left, n_right = detections_per_half(tick, left)
        seen += (n_left, n_right)
        if n_left != n_right and tick.t_ms - last_pulse >= MIN_INTERVAL_MS:
            side = "right" if n_left > n_right else "left"
            sim.stimulate(side)
            pulses[side] += 1
            last_pulse = tick.t_ms
            if first_pulse is None:
                first_pulse = sim.time_ms  # the pulse's step: the tick after this one
    stats = sim.loop_stats()
    closed = sim.summary()

    # The same culture and seed without the controller, for comparison (not paced).
    control = cs.Simulation(scene, culture=culture)
    open_loop = detections_per_half(control.run(args.duration_ms), left)
    unstimulated = control.summary()

    seconds = args.duration_ms / 1000

    def per_pad(counts):
        return counts[0] / n_pads["left"] / seconds, counts[1] / n_pads["right"] / seconds

    print(
        f"closed loop: {args.duration_ms} ms in ticks of {args.tick_ms} ms, "
        f"{'not paced' if args.fast else 'paced in real time'}, seed {args.seed}"
    )
    sent = pulses["left"] + pulses["right"]
    first = f"; the first at {first_pulse} ms" if sent else ""
    print(f"pulses sent: {sent} (left half {pulses['left']}, right half {pulses['right']}){first}")
    print(
        "detected spikes per pad per s, left / right half: "
        "closed loop {:.2f} / {:.2f}, open loop {:.2f} / {:.2f}".format(
            *per_pad(seen), *per_pad(open_loop)
        )
    )
    print(
        f"mean rate per neuron: closed loop {closed['mean_rate_hz']:.2f} Hz, "
        f"open loop {unstimulated['mean_rate_hz']:.2f} Hz"
    )
    print(
        f"arm total motion at the end: closed loop {closed['final_total_motion']:+.0f}, "
        f"open loop {unstimulated['final_total_motion']:+.0f}"
    )
    print(
        "loop_stats:",
        ", ".join(f"{k} {v}" if isinstance(v, int) else f"{k} {v:.3g}" for k, v in stats.items()),
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
