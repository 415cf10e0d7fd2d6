"""Figure 3 of Shultz et al. 2014 from Python: the arm's total motion under left, then right,
stimulation of the simulated culture, for a few seeds.

The default scene (``scenes/paper_left_right.toml``) is the paper's experiment: 5 s without
stimulation, 20 s of 10 Hz pulses on the left-half pads, 10 s without, 20 s on the right half,
5 s without. The backend decodes the culture's detected spikes into arm commands every 0.2 s;
``total_motion`` is the running sum of those commands (left -1, right +1). A seed reproduces
Figure 3, as the book counts it (docs/src/validation/figure3.md), when total motion falls by 50
or more over the left epoch and rises by 50 or more over the right one. Each seed is a new
culture and a new run of the scene's whole schedule.

    python examples/figure3.py                  # seeds 1-5, a table
    python examples/figure3.py --seeds 2        # seeds 1-2 (what CI runs)
    python examples/figure3.py --plot fig3.png  # also the time courses (needs matplotlib)
"""

import argparse
import sys
from pathlib import Path

import culturesim as cs

SCENE = Path(__file__).resolve().parent.parent / "scenes" / "paper_left_right.toml"


def motion_at(total_motion, t_s):
    """Total motion at ``t_s`` (the last decoder instant at or before it; 0 before the first)."""
    before = [v for t, v in total_motion if t <= t_s + 1e-9]
    return before[-1] if before else 0.0


def run_seed(seed):
    """Run the scene's whole schedule for one seed; return its summary."""
    scene = cs.load_scene(SCENE, seed=seed)
    total_ms = round(sum(e["duration_s"] for e in scene.get("stimulus.epochs")) * 1000)
    sim = cs.Simulation(scene)
    sim.run(total_ms)
    return sim.summary()


def epoch_motion(summary, pads):
    """The change of total motion over the (first) epoch that stimulates ``pads``."""
    e = next(e for e in summary["epochs"] if e["pads"] == pads)
    tm = summary["total_motion"]
    return motion_at(tm, e["end_s"]) - motion_at(tm, e["start_s"])


def plot(summaries, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for e in next(iter(summaries.values()))["epochs"]:
        if e["pads"] in ("left", "right"):
            colour = "tab:blue" if e["pads"] == "left" else "tab:orange"
            ax.axvspan(e["start_s"], e["end_s"], color=colour, alpha=0.15, lw=0)
            ax.text(
                (e["start_s"] + e["end_s"]) / 2,
                1.02,
                e["pads"],
                ha="center",
                transform=ax.get_xaxis_transform(),
            )
    for seed, s in summaries.items():
        t, v = zip(*s["total_motion"])
        ax.plot(t, v, lw=1.2, label=f"seed {seed}")
    ax.axhline(0, color="0.5", lw=0.5)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("total motion (commands)")
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=5, help="run seeds 1..N (default 5)")
    p.add_argument("--plot", metavar="OUT.png", help="also draw the time courses (matplotlib)")
    args = p.parse_args(argv)
    if args.seeds < 1:
        p.error("--seeds must be at least 1")

    summaries = {seed: run_seed(seed) for seed in range(1, args.seeds + 1)}

    print("total motion over each epoch (commands; left -1, right +1 each 0.2 s)")
    print(
        f"{'seed':>4} {'neurons':>7} {'left epoch':>10} {'right epoch':>11} {'final':>6}  Figure 3"
    )
    reproduced = 0
    for seed, s in summaries.items():
        left, right = epoch_motion(s, "left"), epoch_motion(s, "right")
        ok = left <= -50 and right >= 50
        reproduced += ok
        print(
            f"{seed:>4} {s['neurons']:>7} {left:>+10.0f} {right:>+11.0f} "
            f"{s['final_total_motion']:>+6.0f}  {'yes' if ok else 'no'}"
        )
    print(f"left then right: reproduced on {reproduced} of {len(summaries)} seeds")

    if args.plot:
        try:
            plot(summaries, args.plot)
            print(f"wrote {args.plot}")
        except ImportError:
            print(
                "--plot needs matplotlib (pip install matplotlib); no figure written",
                file=sys.stderr,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
