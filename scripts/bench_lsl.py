#!/usr/bin/env python3
"""The Lab Streaming Layer targets, measured on loopback with pylsl as the peer:

1. ``signal``: ``loop --lsl`` streams the 60-channel signal at 25 kHz for SECONDS while the
   loop holds real time; a pylsl inlet in this process counts every sample and checks every
   timestamp step (no sample lost, none out of place).
2. ``stim``: ``loop --lsl-stim`` (``loop.batch_ms = 1``) takes a command every 50 ms from a
   pylsl outlet here; the loop's own measure of command → pulse in the dish (its summary's
   ``lsl_stimulation.latency_ms``), and the sender's view of it (command sent → the
   ``stimulated`` reply received).
3. ``live``: a pylsl outlet here replays SECONDS of a recording (the extracellular signal at
   25 kHz × 60, 1 ms chunks, paced by the clock) into ``loop --source lsl:NAME``; the loop's
   sample → arm command latency (its summary's ``sample_to_command_ms``).

Usage: scripts/bench_lsl.py [--seconds 60] [--only signal,stim,live] [--json OUT]
Needs the release binary (``cargo build --release``; or CULTURESIM_BIN), and the culturesim
package and pylsl in the Python running it (``target/python-venv/bin/python``).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np
import pylsl

import culturesim as cs

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenes" / "mea_extracellular.toml"
EXE = os.environ.get("CULTURESIM_BIN") or str(ROOT / "target" / "release" / "culturesim")


def env():
    e = dict(os.environ)
    e["CULTURESIM_LIBLSL"] = cs.find_liblsl() or ""
    return e


def name(p):
    return f"{p}-{uuid.uuid4().hex[:8]}"


def resolve(n, timeout=60):
    r = pylsl.resolve_byprop("name", n, 1, timeout)
    if not r:
        sys.exit(f"no LSL stream {n}")
    return r[0]


def cpu():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
        else:
            model = platform.processor()
        flags = open("/proc/cpuinfo").read()
        simd = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "SSE"
        return f"{model} ({os.cpu_count()} cores, {simd})"
    except OSError:
        return platform.processor()


def run(args, tmp):
    summary = Path(tmp) / f"{uuid.uuid4().hex}.json"
    p = subprocess.Popen([EXE, *args, "--summary", str(summary)], env=env(),
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    return p, summary


def done(p, summary):
    _, err = p.communicate(timeout=900)
    if p.returncode != 0:
        sys.exit(f"culturesim failed ({p.returncode}):\n{err[-2000:]}")
    return json.loads(summary.read_text())


def bench_signal(seconds, tmp):
    n = name("bench-sig")
    p, summary = run(["loop", str(SCENE), "--duration", str(seconds), "--lsl", n,
                      "--set", "lsl.wait_for_consumer_s=60"], tmp)
    inlet = pylsl.StreamInlet(resolve(n), max_buflen=30)
    count, last, bad_steps, first = 0, None, 0, None
    buf = np.empty((25_000, 60), dtype=np.float32)
    ts = np.empty(25_000, dtype=np.float64)
    while True:
        _, t = inlet.pull_chunk(timeout=0.5, max_samples=25_000, dest_obj=buf)
        k = len(t)
        if k:
            stamps = np.asarray(t)
            if last is not None:
                stamps = np.concatenate([[last], stamps])
            else:
                first = stamps[0]
            bad_steps += int((np.abs(np.diff(stamps) - 4e-5) > 1e-9).sum())
            last = stamps[-1]
            count += k
        elif p.poll() is not None:
            break
    s = done(p, summary)
    expected = int(round(seconds * 1000)) * 25
    return {
        "seconds": seconds,
        "samples_expected": expected,
        "samples_received": count,
        "lost": expected - count,
        "timestamp_steps_not_40us": bad_steps,
        "span_s": None if first is None else last - first,
        "loop_deadline_misses": s["realtime"]["deadline_misses"],
        "loop_max_lag_ms": s["realtime"]["max_lag_ms"],
        "loop_steps": s["realtime"]["steps"],
    }


def bench_stim(seconds, tmp):
    cmd, out = name("bench-cmd"), name("bench-out")
    outlet = pylsl.StreamOutlet(pylsl.StreamInfo(cmd, "Markers", 1, 0, "string", cmd))
    p, summary = run(["loop", str(SCENE), "--duration", str(seconds), "--lsl", out,
                      "--lsl-stim", cmd, "--set", "loop.batch_ms=1",
                      "--set", "perception.min_fraction=1.0"], tmp)
    replies = pylsl.StreamInlet(resolve(out + "-markers"), max_buflen=60)
    replies.open_stream(30)
    outlet.wait_for_consumers(60)
    time.sleep(0.5)
    # One command at a time, each waiting for its reply: the sender's round trip (command →
    # pulse computed → reply received) on top of the loop's own measure.
    round_trip = []
    k = 0
    t_end = time.time() + seconds - 1.5
    while time.time() < t_end:
        t = pylsl.local_clock()
        outlet.push_sample([json.dumps({"electrodes": ["44"], "id": k})])
        while True:
            m, _ = replies.pull_sample(timeout=1.0)
            if m is None:
                break
            d = json.loads(m[0])
            if d["event"] == "stimulated" and d["id"] == k:
                round_trip.append((pylsl.local_clock() - t) * 1000)
                break
        k += 1
        time.sleep(0.05)
    s = done(p, summary)
    round_trip.sort()
    q = lambda v, f: v[int(round((len(v) - 1) * f))] if v else None  # noqa: E731
    return {
        "commands": k,
        "loop": s["lsl_stimulation"],
        "sender_round_trip_ms": {"count": len(round_trip), "median": q(round_trip, 0.5),
                                 "p99": q(round_trip, 0.99),
                                 "max": round_trip[-1] if round_trip else None},
        "loop_deadline_misses": s["realtime"]["deadline_misses"],
    }


def bench_live(seconds, tmp):
    src, out = name("bench-dish"), name("bench-live")
    sets = {"stimulus.amplitude_mv": 0.0, "detector.window": 1000, "control.deadband": 0.0}
    scene = cs.load_scene(SCENE, seed=3, set=sets)
    sim = cs.Simulation(scene, history=False)
    # 5 s of the recording, looped (it bursts in its second second).
    rec = np.ascontiguousarray(sim.run(5000, samples=True).samples, dtype=np.float32)
    labels = list(sim.electrode_names)
    info = pylsl.StreamInfo(src, "EEG", 60, 25000.0, "float32", src)
    chans = info.desc().append_child("channels")
    for label in labels:
        c = chans.append_child("channel")
        c.append_child_value("label", label)
        c.append_child_value("unit", "microvolts")
    outlet = pylsl.StreamOutlet(info, chunk_size=0, max_buffered=30)
    args = ["loop", str(SCENE), "--source", f"lsl:{src}", "--duration", str(seconds),
            "--lsl", out]
    for k, v in sets.items():
        args += ["--set", f"{k}={v}"]
    p, summary = run(args, tmp)
    outlet.wait_for_consumers(60)
    total = int(round(seconds * 1000)) * 25 + 25 * 200
    t0 = pylsl.local_clock()
    late = 0.0
    for k in range(0, total, 25):
        due = t0 + (k + 25) / 25000.0
        while True:
            now = pylsl.local_clock()
            if now >= due:
                break
            time.sleep(min(0.0005, due - now))
        late = max(late, pylsl.local_clock() - due)
        i = k % len(rec)
        outlet.push_chunk(rec[i:i + 25], pylsl.local_clock())
        if p.poll() is not None:
            break
    s = done(p, summary)
    return {
        "seconds": seconds,
        "samples": s["samples"],
        "commands": len(s["commands"]),
        "sample_to_command_ms": s["sample_to_command_ms"],
        "sender_max_late_ms": late * 1000,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--only", default="signal,stim,live")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    out = {"cpu": cpu(), "liblsl": cs.find_liblsl(), "pylsl": pylsl.__version__,
           "library_version": pylsl.library_version()}
    with tempfile.TemporaryDirectory() as tmp:
        for part in a.only.split(","):
            f = {"signal": bench_signal, "stim": bench_stim, "live": bench_live}[part]
            out[part] = f(a.seconds, tmp)
            print(part, json.dumps(out[part]), file=sys.stderr, flush=True)
    text = json.dumps(out, indent=2)
    if a.json:
        a.json.write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
