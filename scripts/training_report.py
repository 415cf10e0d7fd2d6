#!/usr/bin/env python3
"""Numbers of the training experiments (scripts/training_experiments.sh) from their run
summaries; standard library only.

    training_report.py lengths SUMMARY      the cycles' stimuli, as training.yoked_stimuli takes them
    training_report.py response SUMMARY     the response electrode chosen
    training_report.py shahaf DIR           learning curves: contingent, yoked, STDP off
    training_report.py jimbo DIR            pathway changes: tetanus, no tetanus, STDP off
    training_report.py figure3 DIR          left and right moves with STDP on and off
"""

import glob
import json
import math
import os
import statistics
import sys


def load(path):
    with open(path) as f:
        return json.load(f)


def seeds(directory, stem):
    """{seed: summary} of DIR/STEM_SEED.json."""
    out = {}
    for p in glob.glob(os.path.join(directory, f"{stem}_*.json")):
        tail = os.path.basename(p)[len(stem) + 1 : -5]
        if tail.isdigit():
            out[int(tail)] = load(p)
    return dict(sorted(out.items()))


def mean_sd(xs):
    xs = [x for x in xs if x is not None and not math.isnan(x)]
    if not xs:
        return "n/a"
    if len(xs) == 1:
        return f"{xs[0]:.3g}"
    return f"{statistics.mean(xs):.3g} ± {statistics.stdev(xs):.2g}"


def curve(summary):
    """Stimuli to criterion per cycle (a cycle that never met it: its stimuli)."""
    return [
        c["stimuli_to_criterion"] if c["stimuli_to_criterion"] is not None else c["stimuli"]
        for c in summary["training"]["cycles"]
    ]


def shahaf(directory):
    conditions = [("contingent, STDP on", "sm_contingent"), ("yoked, STDP on", "sm_yoked"),
                  ("contingent, STDP off", "sm_nostdp")]
    print("| condition | seed | response electrode | baseline R/S | stimuli to criterion per cycle | slope (stimuli/cycle) | first half | second half | criterion met |")
    print("|---|---|---|---|---|---|---|---|---|")
    table = {}
    for label, stem in conditions:
        runs = seeds(directory, stem)
        table[label] = runs
        for s, d in runs.items():
            t = d["training"]
            l = t["learning"]
            print(f"| {label} | {s} | {','.join(t['response'])} | {t['baseline']['response_ratio']:.2f} | "
                  f"{' '.join(str(v) for v in curve(d))} | {l['slope_per_cycle']:.2f} | "
                  f"{l['first_half_mean']:.0f} | {l['second_half_mean']:.0f} | {l['reached_fraction']:.2f} |")
    print()
    print("| condition | seeds | slope, mean ± sd | seeds with slope < 0 | second half / first half, mean ± sd |")
    print("|---|---|---|---|---|")
    for label, runs in table.items():
        sl = [d["training"]["learning"]["slope_per_cycle"] for d in runs.values()]
        ratio = [d["training"]["learning"]["second_half_mean"] / d["training"]["learning"]["first_half_mean"]
                 for d in runs.values() if d["training"]["learning"]["first_half_mean"] > 0]
        print(f"| {label} | {len(runs)} | {mean_sd(sl)} | {sum(1 for x in sl if x < 0)}/{len(sl)} | {mean_sd(ratio)} |")


def jimbo(directory):
    conditions = [("tetanus, STDP on", "jimbo_tetanus"), ("no tetanus, STDP on", "jimbo_none"),
                  ("tetanus, STDP off", "jimbo_nostdp")]
    print("| condition | seed | pathways | potentiated | depressed | r(prior correlation, change) | mean change |")
    print("|---|---|---|---|---|---|---|")
    agg = {}
    for label, stem in conditions:
        rs, ups, downs, means = [], [], [], []
        for s, d in seeds(directory, stem).items():
            t = d["training"]["tetanus"]
            changes = [p["change"] for p in t["pathways"] if p["change"] is not None and p["prior_correlation"] is not None]
            m = statistics.mean(changes) if changes else float("nan")
            r = t["correlation_r"]
            rs.append(r)
            n = len(t["pathways"]) - 1
            ups.append(t["potentiated"] / n)
            downs.append(t["depressed"] / n)
            means.append(m)
            print(f"| {label} | {s} | {n} | {t['potentiated']} | {t['depressed']} | "
                  f"{'n/a' if r is None else f'{r:.2f}'} | {m:+.2f} |")
        agg[label] = (rs, ups, downs, means)
    print()
    print("| condition | seeds | r, mean ± sd | seeds with r > 0 | potentiated share | depressed share | mean change |")
    print("|---|---|---|---|---|---|---|")
    for label, (rs, ups, downs, means) in agg.items():
        good = [r for r in rs if r is not None]
        print(f"| {label} | {len(rs)} | {mean_sd(good)} | {sum(1 for r in good if r > 0)}/{len(good)} | "
              f"{mean_sd(ups)} | {mean_sd(downs)} | {mean_sd(means)} |")


def figure3(directory):
    print("| STDP | seed | left epoch | right epoch | left: s to −50 | right: s to +50 | final total motion | mean rate, Hz |")
    print("|---|---|---|---|---|---|---|---|")
    agg = {}
    for label, stem in [("off", "fig3_static"), ("on", "fig3_stdp")]:
        rows = []
        for s, d in seeds(directory, stem).items():
            left, right = epoch_motion(d)
            tl, tr = time_to(d, 5.0, -50), time_to(d, 35.0, 50)
            rows.append((left, right, tl, tr))
            print(f"| {label} | {s} | {left:+.0f} | {right:+.0f} | {fmt(tl)} | {fmt(tr)} | "
                  f"{d['final_total_motion']:+.0f} | {d['mean_rate_hz']:.2f} |")
        agg[label] = rows
    print()
    print("| STDP | seeds | left epoch, mean ± sd | right epoch, mean ± sd | s to −50 | s to +50 | seeds whose right move is the slower |")
    print("|---|---|---|---|---|---|---|")
    for label, rows in agg.items():
        slower = sum(1 for (_, _, tl, tr) in rows if (tr or 99) > (tl or 99))
        print(f"| {label} | {len(rows)} | {mean_sd([r[0] for r in rows])} | {mean_sd([r[1] for r in rows])} | "
              f"{mean_sd([r[2] for r in rows])} | {mean_sd([r[3] for r in rows])} | {slower}/{len(rows)} |")


def fmt(x):
    return "never" if x is None else f"{x:.1f}"


def time_to(d, start_s, target):
    """Seconds from start_s until the motion since start_s first reaches target (None: never
    within the 20 s epoch)."""
    tm = d["total_motion"]
    base = 0.0
    for t, v in tm:
        if t <= start_s:
            base = v
    for t, v in tm:
        if start_s < t <= start_s + 20.0 and (v - base) * (1 if target > 0 else -1) >= abs(target):
            return t - start_s
    return None


def epoch_motion(d):
    """Total motion gained in the left epoch (5–25 s) and the right epoch (35–55 s)."""
    tm = d["total_motion"]
    def at(t_s):
        last = 0.0
        for p in tm:
            if p[0] <= t_s:
                last = p[1]
        return last
    return at(25.0) - at(5.0), at(55.0) - at(35.0)


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    what, arg = sys.argv[1], sys.argv[2]
    if what == "lengths":
        print(json.dumps([c["stimuli"] for c in load(arg)["training"]["cycles"]]))
    elif what == "response":
        print(json.dumps(load(arg)["training"]["response"]))
    elif what == "shahaf":
        shahaf(arg)
    elif what == "jimbo":
        jimbo(arg)
    elif what == "figure3":
        figure3(arg)
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main()
