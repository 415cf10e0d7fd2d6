"""Lab Streaming Layer, with pylsl (its wheel's liblsl 1.18) as the peer, on loopback.

- ``run --lsl``: every sample of the 25 kHz signal arrives, evenly stamped, with the channel
  metadata LSL tools read; the markers carry the detected spikes the summary counts.
- ``loop --lsl-stim``: commands drive the simulated dish (each answered, bad ones refused with
  the reason) and the sender sees the evoked response.
- ``loop --source lsl:NAME``: a pylsl outlet replaying a recording drives the backend and arm
  in real time, and the backend detects what it detected on the same samples offline.
- The Python API: ``Simulation.publish_lsl``, ``Simulation.lsl_stimulation``, ``live_loop``.
"""
from __future__ import annotations

import json
import os
import subprocess
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

pylsl = pytest.importorskip("pylsl")

import culturesim as cs  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "scenes" / "mea_extracellular.toml"
PAPER = ROOT / "scenes" / "paper_left_right.toml"


def exe() -> str:
    return os.environ.get("CULTURESIM_BIN") or str(ROOT / "target" / "release" / "culturesim")


def env() -> dict:
    e = dict(os.environ)
    lib = cs.find_liblsl()
    assert lib, "pylsl is installed, so its liblsl must be found"
    e["CULTURESIM_LIBLSL"] = lib
    return e


def unique(prefix: str) -> str:
    return f"{prefix}-{uuid.uuid4().hex[:10]}"


def resolve(name: str, timeout: float = 30.0):
    found = pylsl.resolve_byprop("name", name, 1, timeout)
    assert found, f"no LSL stream {name} within {timeout} s"
    return found[0]


def start(args, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [exe(), *args], env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw
    )


def finish(p: subprocess.Popen, timeout: float = 300.0):
    out, err = p.communicate(timeout=timeout)
    assert p.returncode == 0, f"exit {p.returncode}\n{err[-3000:]}"
    return out, err


def drain_markers(inlet, until, sink):
    while time.time() < until:
        chunk, stamps = inlet.pull_chunk(timeout=0.05)
        for (text,), t in zip(chunk, stamps):
            sink.append((json.loads(text), t))


def electrode_names():
    names = []
    for col in range(1, 9):
        for row in range(1, 9):
            if (col, row) not in ((1, 1), (1, 8), (8, 1), (8, 8)):
                names.append(f"{col}{row}")
    return names


def test_run_publishes_every_sample_with_metadata(tmp_path):
    name = unique("cs-run")
    summary = tmp_path / "s.json"
    p = start(
        ["run", str(SCENE), "--duration", "2", "--seed", "5", "--lsl", name,
         "--set", "lsl.wait_for_consumer_s=60", "--summary", str(summary)]
    )
    try:
        markers = pylsl.StreamInlet(resolve(name + "-markers"), max_buflen=60)
        markers.open_stream(30)
        sig = pylsl.StreamInlet(resolve(name), max_buflen=30)
        info = sig.info(30)
        chunks, stamps, got = [], [], []
        while True:
            d, t = sig.pull_chunk(timeout=0.5, max_samples=50_000)
            if t:
                chunks.append(np.asarray(d, dtype=np.float32))
                stamps.extend(t)
            m, mt = markers.pull_chunk(timeout=0.0)
            got.extend(json.loads(x[0]) for x in m)
            if p.poll() is not None and not t:
                break
        finish(p)
    finally:
        if p.poll() is None:
            p.kill()
    m, _ = markers.pull_chunk(timeout=1.0)
    got.extend(json.loads(x[0]) for x in m)
    # Metadata as LSL tools read it.
    assert info.type() == "EEG"
    assert info.channel_count() == 60
    assert info.nominal_srate() == 25000.0
    assert info.channel_format() == pylsl.cf_float32
    ch = info.desc().child("channels").child("channel")
    labels, units, xs = [], [], []
    while not ch.empty():
        labels.append(ch.child_value("label"))
        units.append(ch.child_value("unit"))
        xs.append(float(ch.child("location").child_value("X")))
        ch = ch.next_sibling()
    assert labels == electrode_names()
    assert set(units) == {"microvolts"}
    # 200 µm pitch between neighbouring columns, in mm.
    assert abs((xs[labels.index("22")] - xs[labels.index("12")]) - 0.2) < 1e-6
    assert info.desc().child("acquisition").child_value("manufacturer") == "culturesim"
    # Every sample, evenly stamped at 40 µs.
    data = np.concatenate(chunks)
    assert data.shape == (2000 * 25, 60)
    dt = np.diff(np.asarray(stamps))
    assert np.allclose(dt, 1 / 25000, rtol=0, atol=1e-9), (dt.min(), dt.max())
    # The signal is the MEA's: µV noise of a few µV on the electrodes, the reference flat.
    rms = data.std(axis=0)
    ref = labels.index("15")
    assert rms[ref] == 0.0
    others = np.delete(rms, ref)
    assert 1.0 < np.median(others) < 20.0, np.median(others)
    # The markers carry the detections the summary counts.
    s = json.loads(summary.read_text())
    spikes = [x for x in got if x["event"] == "spike"]
    assert len(spikes) == sum(s["channel_spike_counts"].values())
    assert all(labels[x["channel"]] == x["electrode"] for x in spikes)


def _commands_outlet(name):
    info = pylsl.StreamInfo(name, "Markers", 1, 0, "string", name + "-src")
    return pylsl.StreamOutlet(info)


def test_loop_takes_stimulation_commands_and_the_sender_sees_the_response(tmp_path):
    cmd, out = unique("cs-cmd"), unique("cs-out")
    outlet = _commands_outlet(cmd)
    summary = tmp_path / "loop.json"
    # Perception never stimulates (no frame is that red): every pulse is a command's.
    p = start(
        ["loop", str(SCENE), "--duration", "8", "--seed", "1", "--lsl", out, "--lsl-stim", cmd,
         "--set", "loop.batch_ms=1", "--set", "perception.min_fraction=1.0",
         "--set", "detector.window=1000", "--summary", str(summary)]
    )
    got = []
    try:
        markers = pylsl.StreamInlet(resolve(out + "-markers"), max_buflen=60)
        markers.open_stream(30)
        assert outlet.wait_for_consumers(30)
        # The detector learns the noise over its first second (detector.window).
        drain_markers(markers, time.time() + 1.5, got)
        bad = [
            "not json",
            json.dumps({"electrodes": ["99"], "id": "bad-electrode"}),
            json.dumps({"electrodes": ["44"], "volts": 3, "id": "bad-key"}),
            json.dumps({"electrodes": ["44"], "amplitude_mv": 1e9, "id": "bad-amplitude"}),
            json.dumps({"electrodes": ["44"], "at_ms": 1, "id": "bad-time"}),
        ]
        for b in bad:
            outlet.push_sample([b])
        sent = 0
        for k in range(20):
            outlet.push_sample([json.dumps({"electrodes": ["43", "44", "53", "54"],
                                            "amplitude_mv": 30, "id": k})])
            sent += 1
            drain_markers(markers, time.time() + 0.25, got)
        drain_markers(markers, time.time() + 8.0, got)
        finish(p)
    finally:
        if p.poll() is None:
            p.kill()
    drain_markers(markers, time.time() + 1.0, got)
    events = [m for m, _ in got]
    refused = {m.get("id"): m["reason"] for m in events if m["event"] == "refused"}
    assert set(refused) == {None, "bad-electrode", "bad-key", "bad-amplitude", "bad-time"}
    assert "not JSON" in refused[None]
    assert "99" in refused["bad-electrode"]
    assert "volts" in refused["bad-key"]
    assert "amplitude_mv" in refused["bad-amplitude"]
    assert "past" in refused["bad-time"]
    done = [m for m in events if m["event"] == "stimulated"]
    assert sorted(m["id"] for m in done) == list(range(sent))
    assert all(m["latency_ms"] is not None and 0 < m["latency_ms"] < 1000 for m in done)
    s = json.loads(summary.read_text())
    st = s["lsl_stimulation"]
    assert (st["accepted"], st["refused"]) == (sent, len(bad))
    assert st["latency_ms"]["count"] == sent and st["latency_ms"]["p99"] is not None
    # The pulses reached the dish: each shows as a pulse marker on its electrodes ...
    pulses = [m for m in events if m["event"] == "pulse"]
    assert len(pulses) == sent
    assert all(set(m["electrodes"]) == {"43", "44", "53", "54"} for m in pulses)
    # ... and the culture answers: more detected spikes in the 60 ms after a pulse than in the
    # 60 ms before it.
    spikes = np.array([m["t_s"] for m in events if m["event"] == "spike"])
    onsets = np.array([m["t_s"] for m in pulses])
    after = sum(((spikes > t + 0.003) & (spikes <= t + 0.063)).sum() for t in onsets)
    before = sum(((spikes > t - 0.060) & (spikes <= t)).sum() for t in onsets)
    print("evoked: after", after, "before", before)
    assert after > 2 * before + 5, (after, before)


def _replay(outlet, samples, per_push=25, rate=25000.0):
    """Push `samples` (n × channels, µV) in real time, `per_push` at a time, each chunk stamped
    with the clock at its last sample."""
    t0 = pylsl.local_clock()
    for k in range(0, len(samples), per_push):
        due = t0 + (k + per_push) / rate
        while pylsl.local_clock() < due:
            time.sleep(max(0.0, min(0.0005, due - pylsl.local_clock())))
        outlet.push_chunk(samples[k:k + per_push], pylsl.local_clock())


def _signal_outlet(name, labels, rate=25000.0, unit="microvolts"):
    info = pylsl.StreamInfo(name, "EEG", len(labels), rate, "float32", name + "-src")
    chans = info.desc().append_child("channels")
    for label in labels:
        c = chans.append_child("channel")
        c.append_child_value("label", label)
        c.append_child_value("unit", unit)
    return pylsl.StreamOutlet(info, chunk_size=0, max_buffered=30)


# No stimulation; the detector learns the noise over 1 s; no dead band, so that the decoder
# commands the arm every control period once spikes come.
LIVE_SETS = {"stimulus.amplitude_mv": 0.0, "detector.window": 1000, "control.deadband": 0.0}


@pytest.fixture(scope="module")
def recording():
    """3 s of the extracellular signal with no stimulation, and what the backend detected."""
    # Seed 3's culture bursts in its second second: hundreds of detections to compare.
    scene = cs.load_scene(SCENE, seed=3, set=LIVE_SETS)
    sim = cs.Simulation(scene, history=False)
    c = sim.run(3000, samples=True)
    return scene, list(sim.electrode_names), np.ascontiguousarray(c.samples, dtype=np.float32), c


def test_a_replayed_recording_drives_the_live_loop(tmp_path, recording):
    scene, names, samples, chunk = recording
    src, out = unique("cs-dish"), unique("cs-live")
    # Stream channels in another order, with one extra channel no electrode has.
    order = list(reversed(names)) + ["AUX1"]
    data = np.concatenate([samples[:, ::-1], np.zeros((len(samples), 1), np.float32)], axis=1)
    outlet = _signal_outlet(src, order)
    summary = tmp_path / "live.json"
    p = start(
        ["loop", str(SCENE), "--source", f"lsl:{src}", "--duration", "2.9", "--lsl", out,
         *[a for k, v in LIVE_SETS.items() for a in ("--set", f"{k}={v}")],
         "--summary", str(summary)]
    )
    got = []
    try:
        markers = pylsl.StreamInlet(resolve(out + "-markers"), max_buflen=60)
        markers.open_stream(30)
        assert outlet.wait_for_consumers(30)
        th = threading.Thread(target=drain_markers, args=(markers, time.time() + 8, got))
        th.start()
        _replay(outlet, data)
        th.join()
        finish(p)
    finally:
        if p.poll() is None:
            p.kill()
    s = json.loads(summary.read_text())
    assert s["source"] == f"lsl:{src}"
    assert s["steps"] == 2900 and s["samples"] == 2900 * 25
    assert s["ignored_channels"] == ["AUX1"]
    assert s["sample_to_command_ms"]["count"] == len(s["commands"]) > 0
    assert s["sample_to_command_ms"]["p99"] is not None
    # The backend saw the recording's samples: it detects what the simulation's own backend
    # detected on them (to the step; float32 µV over the wire changes nothing that matters).
    # A spike marker's t_s is the end of its step, as the Python API's detected_t_ms is.
    live = {(round(m["t_s"] * 1000), m["channel"]) for m, _ in got if m["event"] == "spike"}
    offline = {(int(t), int(e)) for t, e in zip(chunk.detected_t_ms, chunk.detected_electrode)
               if t <= 2900}
    assert len(offline) > 20
    both = len(live & offline)
    assert both >= 0.95 * len(offline) and both >= 0.95 * len(live), (len(live), len(offline), both)


def test_live_source_refuses_unfit_streams(tmp_path):
    # No such stream.
    r = subprocess.run(
        [exe(), "loop", str(SCENE), "--source", "lsl:" + unique("nothing"), "--duration", "1",
         "--set", "lsl.timeout_s=0.5"], env=env(), capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "no stream of that name" in r.stderr, r.stderr
    # Wrong labels: the missing electrodes are named.
    name = unique("cs-wrong")
    outlet = _signal_outlet(name, [f"CH{k}" for k in range(60)])
    r = subprocess.run(
        [exe(), "loop", str(SCENE), "--source", f"lsl:{name}", "--duration", "1"],
        env=env(), capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "no channel labelled 12, 13" in r.stderr, r.stderr
    del outlet
    # Wrong rate for the scene's readout.
    name = unique("cs-rate")
    outlet = _signal_outlet(name, electrode_names(), rate=1000.0)
    r = subprocess.run(
        [exe(), "loop", str(SCENE), "--source", f"lsl:{name}", "--duration", "1"],
        env=env(), capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "1000 Hz" in r.stderr and "25000 Hz" in r.stderr, r.stderr
    del outlet
    # Not a source spec at all.
    r = subprocess.run([exe(), "loop", str(SCENE), "--source", "camera"], env=env(),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "--source camera" in r.stderr, r.stderr


def test_python_simulation_publishes_and_takes_commands():
    out, cmd = unique("py-out"), unique("py-cmd")
    outlet = _commands_outlet(cmd)
    scene = cs.load_scene(SCENE, seed=2, set={"stimulus.amplitude_mv": 0.0,
                                               "lsl.signal_rate_hz": 1000.0})
    sim = cs.Simulation(scene, history=False)
    with pytest.raises(ValueError):
        sim.publish_lsl("")
    sim.publish_lsl(out)
    sig = pylsl.StreamInlet(resolve(out), max_buflen=30)
    info = sig.info(30)
    assert info.nominal_srate() == 1000.0  # decimated by lsl.signal_rate_hz
    markers = pylsl.StreamInlet(resolve(out + "-markers"), max_buflen=30)
    markers.open_stream(30)
    sig.open_stream(30)
    sim.lsl_stimulation(cmd)
    assert outlet.wait_for_consumers(30)
    time.sleep(0.5)
    for k in range(5):
        outlet.push_sample([json.dumps({"electrodes": ["44"], "width_ms": 2, "id": k})])
    outlet.push_sample(["{"])
    time.sleep(0.5)
    sim.run(500)
    s = sim.lsl_stimulation_summary()
    assert (s["accepted"], s["refused"]) == (5, 1)
    got = []
    drain_markers(markers, time.time() + 1.0, got)
    done = [m for m, _ in got if m["event"] == "stimulated"]
    assert [m["id"] for m in done] == list(range(5))
    # Commands queued before a batch all act at its first step.
    assert {m["t_s"] for m in done} == {0.0}
    d, t = sig.pull_chunk(timeout=2.0, max_samples=10_000)
    assert len(t) == 500 and np.asarray(d).shape == (500, 60)


def test_python_live_loop(recording):
    scene, names, samples, _ = recording
    src = unique("py-dish")
    outlet = _signal_outlet(src, names)

    def send():
        assert outlet.wait_for_consumers(30)
        _replay(outlet, samples[: 1200 * 25])

    th = threading.Thread(target=send)
    th.start()
    s = cs.live_loop(scene, f"lsl:{src}", duration_s=1.0, lsl=unique("py-live"))
    th.join()
    assert s["steps"] == 1000 and s["samples"] == 25_000
    with pytest.raises(ValueError):
        cs.live_loop(scene, "sim")
