#!/usr/bin/env python3
"""The README's culture validation table: each statistic of the simulated culture (per stage,
under each drug) over several seeds, from `culturesim run` summaries (burst keys: README, "Burst
analysis"). Usage: scripts/culture_stats.py [--seeds 1,2,3,4,5] [--seconds 300] [--bin PATH]

Each row is one condition: the unstimulated control scene (`control_no_stimulation.toml`, the
shipped scenes' culture: the aggregated layout) with the stage or the drug set on it, the same
on the paper's uniform layout (`culture.layout=uniform`), or the clustered culture
(`clustered_culture.toml`, its first 300 s: the spontaneous epoch); the statistics are the mean
and the range over the seeds. `--only uniform` runs the uniform rows alone, `--only clustered`
the clustered ones."""
import argparse, json, statistics, subprocess, sys

ap = argparse.ArgumentParser()
ap.add_argument("--seeds", default="1,2,3,4,5")
ap.add_argument("--seconds", default="300")
ap.add_argument("--bin", default="target/release/culturesim")
ap.add_argument("--only", default="", help="run only the conditions whose name contains this")
a = ap.parse_args()
seeds = [int(s) for s in a.seeds.split(",")]

QUIET = "scenes/control_no_stimulation.toml"
CLUSTERED = "scenes/clustered_culture.toml"
CONDITIONS = [
    ("mature (default)", []),
    ("young", ["culture.stage=young"]),
    ("senescent", ["culture.stage=senescent"]),
    ("mature + bicuculline 10 µM", ["pharmacology.bicuculline_um=10"]),
    ("mature + APV 50 µM", ["pharmacology.apv_um=50"]),
    ("mature + CNQX 10 µM", ["pharmacology.cnqx_um=10"]),
    ("mature + CNQX 10 µM + APV 50 µM", ["pharmacology.cnqx_um=10", "pharmacology.apv_um=50"]),
    ("mature + TTX 1 µM", ["pharmacology.ttx_nm=1000"]),
]
UNIFORM = "culture.layout=uniform"
CONDITIONS += [("uniform " + name.replace(" (default)", ""), [UNIFORM] + sets)
               for name, sets in CONDITIONS]
CONDITIONS += [
    ("clustered", [], CLUSTERED),
    ("clustered + bicuculline 10 µM", ["pharmacology.bicuculline_um=10"], CLUSTERED),
    ("clustered + APV 50 µM", ["pharmacology.apv_um=50"], CLUSTERED),
    ("clustered + CNQX 10 µM + APV 50 µM",
     ["pharmacology.cnqx_um=10", "pharmacology.apv_um=50"], CLUSTERED),
]

def run(sets, seed, scene):
    cmd = [a.bin, "run", scene, "--engine", "cpu",
           "--duration", a.seconds, "--seed", str(seed)]
    for s in sets:
        cmd += ["--set", s]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    return json.loads(out)

def stat(rows, f):
    vals = [v for v in (f(r) for r in rows) if v is not None]
    if not vals:
        return "—"
    m = statistics.mean(vals)
    fmt = (lambda x: f"{x:.2f}") if abs(m) < 10 else (lambda x: f"{x:.0f}")
    return f"{fmt(m)} ({fmt(min(vals))}–{fmt(max(vals))})" if len(vals) > 1 else fmt(m)

cols = [
    ("rate Hz/neuron", lambda s: s["mean_rate_hz"]),
    ("network bursts /min", lambda s: s["bursts"]["neurons"]["rate_per_min"]),
    ("median burst ms", lambda s: s["bursts"]["neurons"]["median_duration_ms"]),
    ("BI", lambda s: s["bursts"]["neurons"]["burstiness_index"]),
    ("spikes in bursts", lambda s: s["bursts"]["neurons"]["fraction_in_bursts"]),
    ("recruited (min p10 / mean p50 / max p90)", None),
    ("IBI s", lambda s: s["bursts"]["neurons"]["ibi_mean_s"]),
    ("IBI CV", lambda s: s["bursts"]["neurons"]["ibi_cv"]),
    ("Fano 100 ms", lambda s: s["bursts"]["neurons"]["fano_factor_100ms"]),
    ("electrode bursts /min", lambda s: s["bursts"]["electrodes"]["rate_per_min"]),
    ("electrode BI", lambda s: s["bursts"]["electrodes"]["burstiness_index"]),
]
print("| condition | " + " | ".join(c for c, _ in cols) + " |")
print("|---" * (len(cols) + 1) + "|")
for name, sets, *scene in CONDITIONS:
    if a.only not in name:
        continue
    rows = [run(sets, s, scene[0] if scene else QUIET) for s in seeds]
    cells = []
    for c, f in cols:
        if f is None:
            r = [x["bursts"]["neurons"]["recruitment"] for x in rows]
            q = lambda k: [v[k] for v in r if v and v.get(k) is not None]
            p10, p50, p90 = q("p10"), q("p50"), q("p90")
            cells.append(f"{min(p10):.2f} / {statistics.mean(p50):.2f} / {max(p90):.2f}"
                         if p10 else "—")
        else:
            cells.append(stat(rows, f))
    print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
print(f"\n{len(seeds)} seeds ({a.seeds}), {a.seconds} s each, CPU engine.", file=sys.stderr)
