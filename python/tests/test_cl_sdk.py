"""culturesim as the CL SDK's simulator data source (culturesim.cl_source), through the public
cl-sdk 1.0 package: an application written for a CL1 (``cl.open()``, ``neurons.read``,
``neurons.stim``, ``neurons.loop``, ``neurons.record``) runs unchanged with a simulated culture
behind it.

cl-sdk needs Python ≥ 3.12: scripts/test.sh runs this file in target/python312-venv, where
cl-sdk==1.0.0 is installed; under an older Python the module is skipped. Where cl-sdk is missing
from a 3.12 interpreter the module is skipped too, unless CULTURESIM_REQUIRE_CL=1 (CI), which
makes it a failure.

Most tests run in the SDK's accelerated time (``CL_SDK_ACCELERATED_TIME=1``); one runs in real
time. The culture is the default one (the command line's default scene with the extracellular
readout), seeded.
"""

import contextlib
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

if sys.version_info < (3, 12):
    pytest.skip(
        f"cl-sdk needs Python ≥ 3.12 (this is {sys.version.split()[0]}); scripts/test.sh runs "
        "this file in target/python312-venv",
        allow_module_level=True,
    )
try:
    import cl
    from cl.util import RecordingView
except ImportError as e:
    if os.environ.get("CULTURESIM_REQUIRE_CL") == "1":
        raise RuntimeError(f"CULTURESIM_REQUIRE_CL=1 but cl-sdk does not import: {e}") from e
    pytest.skip(f"cl-sdk is not installed ({e}): pip install cl-sdk==1.0.0", allow_module_level=True)

import culturesim as cs
from culturesim import cl_source

ROOT = Path(__file__).resolve().parents[2]
FACTORY = "culturesim.cl_source:source"
SEED = 1
FPS = 25_000
UV = 0.195
CORNERS = [0, 7, 56, 63]
REFERENCE = 4  # electrode 15
# Electrode 44 (column 4, row 4), near the dish's centre.
STIM_CHANNEL = cl_source.channel_of("44")
PULSE = cl.StimDesign(160, -1.0, 160, 1.0)


@contextlib.contextmanager
def sdk(monkeypatch, tmp_path, config=None, accelerated=True, culturesim=True):
    """``cl.open()`` with culturesim (or, with ``culturesim=False``, the SDK's own random
    source) behind it; yields (neurons, stats), stats filled with the source's statistics once
    the block ends (the producer is stopped then, and the source writes them as it closes)."""
    monkeypatch.setenv("CL_SDK_VISUALISATION", "0")
    monkeypatch.setenv("CL_SDK_ACCELERATED_TIME", "1" if accelerated else "0")
    monkeypatch.setenv("CL_SDK_RANDOM_SEED", "11")
    monkeypatch.setenv("CL_SDK_REPLAY_START_OFFSET", "0")
    monkeypatch.chdir(tmp_path)  # the SDK reads a .env from the working directory
    stats_path = tmp_path / "stats.json"
    stats = {}
    if culturesim:
        cfg = {"seed": SEED, "stats": str(stats_path)}
        cfg.update(config or {})
        cl.sim.set_simulator_data_source(FACTORY, cfg)
    else:
        cl.sim.clear_simulator_data_source()
    try:
        with cl.open() as neurons:
            yield neurons, stats
    finally:
        cl.sim.clear_simulator_data_source()
    if culturesim:
        stats.update(json.loads(stats_path.read_text()))


def test_frames_are_the_cultures_extracellular_signal_on_the_sdks_64_channels(monkeypatch, tmp_path):
    """(1) ``neurons.read``: int16 (n, 64); the corners are flat; the 59 recording electrodes
    carry MEA noise (σ of a few µV); the reference (channel 4, electrode 15) reads what
    culturesim records there, 0; and frame for frame they are culturesim's own samples of the
    same scene and seed (``Simulation.run(ms, samples=True)``) after the source's warm-up, in
    counts of 0.195 µV, channel c being electrode (c // 8 + 1)(c % 8 + 1)."""
    with sdk(monkeypatch, tmp_path) as (neurons, _):
        assert neurons.get_channel_count() == 64 and neurons.get_frames_per_second() == FPS
        frames = neurons.read(5000, 0)
        later = neurons.read(2500, None)
        assert neurons.timestamp() >= 7500
    assert frames.shape == (5000, 64) and frames.dtype == np.int16 and later.shape == (2500, 64)
    assert not frames[:, CORNERS].any() and not frames[:, REFERENCE].any()
    rec = [c for c in range(64) if c not in CORNERS + [REFERENCE]]
    sd_uv = frames[:, rec].std(axis=0) * UV
    assert 2.0 < sd_uv.min() and sd_uv.max() < 20.0, sd_uv

    scene = cs.load_scene(
        None, set={"readout.model": "extracellular", "stimulus.pulse_rate_hz": 0.0}, seed=SEED
    )
    sim = cs.Simulation(scene, history=False)
    sim.run(1000)  # the source's default warm-up
    samples = sim.run(200, samples=True).samples
    want = np.zeros((5000, 64), dtype=np.int16)
    for e, name in enumerate(sim.electrode_names):
        want[:, cl_source.channel_of(name)] = np.rint(samples[:, e] / UV).astype(np.int16)
    np.testing.assert_array_equal(frames, want)


def test_a_pulse_is_reported_and_acts_from_its_frame_on_its_electrode(monkeypatch, tmp_path):
    """(2) ``neurons.stim``: the SDK reports the pulse (``read(analysis=True)``) at its frame;
    the culture sees it from the first whole 1 ms step at or after that frame (the source's
    delay), never before: the stimulated electrode's signal is noise up to there and saturates
    from there (the artefact), and the culture answers with spikes after the blanking."""
    with sdk(monkeypatch, tmp_path, {"threshold_sd": 4.5}) as (neurons, stats):
        neurons.read(2500, None)
        t0 = neurons.timestamp()
        neurons.stim(cl.ChannelSet(STIM_CHANNEL), PULSE)
        res = neurons.read(12500, t0, analysis=True)
        frames = neurons.read(12500, t0)
        # The reference electrode (channel 4) takes a pulse in the SDK and stimulates nothing.
        t1 = neurons.timestamp()
        neurons.stim(cl.ChannelSet(REFERENCE), PULSE)
        ref = neurons.read(2500, t1, analysis=True)
        ref_frames = neurons.read(2500, t1)
    assert [(s.timestamp, s.channel) for s in res.stims] == [(t0 + 2, STIM_CHANNEL)]
    assert [(s.timestamp, s.channel) for s in ref.stims] == [(t1 + 2, REFERENCE)]
    assert stats["pulses"] == 2 and stats["ignored_pulses"] == 1 and len(stats["delays_frames"]) == 1
    assert np.abs(ref_frames.astype(np.int32)).max() * UV < 500.0  # no artefact anywhere
    ts = res.stims[0].timestamp
    (delay,) = stats["delays_frames"]  # the stimulated pulse's
    act = ts + delay
    assert 0 <= delay and act % 25 == 0 and delay < 75
    x = frames[:, STIM_CHANNEL].astype(np.float64) * UV
    i = act - t0
    assert np.abs(x[:i]).max() < 100.0  # noise (and perhaps a spike) before the pulse acts
    assert np.abs(x[i : i + 12]).min() > 1000.0  # the pulse's artefact saturates its pad
    spikes = [s for s in res.spikes if s.timestamp >= act]
    assert len(spikes) >= 5, f"{len(spikes)} spikes in the 500 ms after a pulse"
    # None in the blanking: 2 ms on every electrode, 5 ms on the stimulated one.
    assert all(s.timestamp >= act + 50 for s in spikes)
    assert all(s.timestamp >= act + 125 for s in spikes if s.channel == STIM_CHANNEL)
    rec = [c for c in range(64) if c not in CORNERS + [REFERENCE]]
    sigma = dict(zip(rec, stats["sigma_uv"]))
    for s in res.spikes:
        assert s.channel in sigma
        assert s.samples.shape == (75,) and s.samples.dtype == np.float32
        # The waveform is the frames around the trigger, the first sample below −4.5 σ.
        j = s.timestamp - t0
        if 25 <= j <= len(frames) - 50:
            np.testing.assert_allclose(s.samples, frames[j - 25 : j + 50, s.channel] * UV, rtol=1e-6)
        thr = -4.5 * sigma[s.channel]
        assert s.samples[25] < thr + 1e-4 and s.samples[24] >= thr - 1e-4, s.samples[20:30]


@pytest.mark.parametrize("lead_us", [80, 2000])
def test_a_closed_loop_on_detected_spikes_with_a_lead_time(monkeypatch, tmp_path, lead_us):
    """(3) ``neurons.loop``: each tick, spikes detected away from the stimulating electrode
    trigger a pulse (at most one per 100 ms). The SDK reports each pulse in a later tick at
    iteration_timestamp + lead; the source hears of every pulse before its frames are served
    (none late). With the SDK's default lead (80 µs, 2 frames) the source has already simulated
    that step and rolls back; the pulse acts from the next step start, 23 frames later, or 48
    where a spike served in the tick has its waveform there (a held pulse). With a lead of 2 ms (whole ms, past
    any served waveform) each pulse acts at exactly its frame, no rollback needed."""
    tps = 200
    issued, reported, spikes = [], [], 0
    with sdk(monkeypatch, tmp_path) as (neurons, stats):
        last = -(10**9)
        for tick in neurons.loop(tps, stop_after_seconds=3.0):
            a = tick.analysis
            assert a.start_timestamp + 125 == a.stop_timestamp == tick.iteration_timestamp
            reported += [(s.timestamp, s.channel) for s in a.stims]
            spikes += len(a.spikes)
            near = [s for s in a.spikes if s.channel != STIM_CHANNEL]
            if near and tick.iteration_timestamp - last >= FPS // 10:
                neurons.stim(cl.ChannelSet(STIM_CHANNEL), PULSE, lead_time_us=lead_us)
                last = tick.iteration_timestamp
                issued.append(tick.iteration_timestamp + lead_us // 40)
    assert len(issued) >= 3, f"only {len(issued)} pulses in 3 s ({spikes} spikes)"
    # The last may fall after the loop's end.
    assert [t for t, _ in reported] == issued[: len(reported)] and len(reported) >= len(issued) - 1
    assert all(c == STIM_CHANNEL for _, c in reported)
    assert stats["late_pulses"] == 0
    if lead_us == 80:
        assert stats["rollbacks"] >= stats["delays_frames"].count(23) >= 1
        assert set(stats["delays_frames"]) <= {23, 48}
        assert stats["delays_frames"].count(48) <= stats["held_pulses"]
    else:
        assert set(stats["delays_frames"]) == {0} and stats["held_pulses"] == 0


def test_a_recording_reads_back_with_the_sdks_recording_view(monkeypatch, tmp_path):
    """(4) ``neurons.record``: the HDF5 file opens with ``cl.util.RecordingView``: 1 s of
    frames, the scale, the two pulses, and spikes whose waveforms are the recorded frames
    around them, none on a corner or the reference."""
    with sdk(monkeypatch, tmp_path) as (neurons, _):
        rec = neurons.record(file_location=str(tmp_path), stop_after_seconds=1.0)
        neurons.read(2500, None)
        neurons.stim(cl.ChannelSet(STIM_CHANNEL), PULSE)
        neurons.read(10000, None)
        neurons.stim(cl.ChannelSet(STIM_CHANNEL), PULSE)
        neurons.read(15000, None)
        rec.wait_until_stopped()
        path = rec.file["path"]
    with RecordingView(path) as view:
        assert view.attributes["uV_per_sample_unit"] == pytest.approx(UV)
        assert view.attributes["channel_count"] == 64
        samples = view.samples[:]
        assert samples.shape == (FPS, 64) and samples.dtype == np.int16
        stims = view.stims[:]
        spikes = view.spikes[:]
    assert list(stims["channel"]) == [STIM_CHANNEL, STIM_CHANNEL]
    assert len(spikes) >= 10
    assert not set(spikes["channel"].tolist()) & set(CORNERS + [REFERENCE])
    checked = 0
    for s in spikes:
        t, ch = int(s["timestamp"]), int(s["channel"])
        if 25 <= t <= FPS - 50:
            np.testing.assert_allclose(s["samples"], samples[t - 25 : t + 50, ch] * UV, rtol=1e-6)
            checked += 1
    assert checked >= 10


def _evoked(neurons, pulses, every=3 * FPS, window=FPS // 5):
    """Spikes in the `window` frames (200 ms) before each pulse and in those from it on,
    pulses `every` frames (3 s) apart: a culture's network bursts need seconds to recover.
    Returns (baseline, evoked) totals."""
    base = evoked = 0
    for _ in range(pulses):
        neurons.read(every - window, None)
        t = neurons.timestamp()
        neurons.stim(cl.ChannelSet(STIM_CHANNEL), PULSE)
        after = neurons.read(window, t, analysis=True)
        before = neurons.read(window, t - window, analysis=True)
        (stim,) = after.stims
        assert stim.timestamp - t < window // 10
        base += len(before.spikes)
        evoked += sum(1 for s in after.spikes if s.timestamp >= stim.timestamp)
    return base, evoked


def test_a_pulse_evokes_a_network_response_the_sdks_own_simulator_cannot(monkeypatch, tmp_path):
    """(5) The point of a culture behind the SDK: spikes in the 200 ms after each pulse far
    above those in the 200 ms before it (a pulse near cells evokes a network burst once the
    culture has recovered from the last), while the SDK's random source, which ignores
    stimulation, gives about as many after as before."""
    pulses = 8
    with sdk(monkeypatch, tmp_path) as (neurons, _):
        base, evoked = _evoked(neurons, pulses)
    with sdk(monkeypatch, tmp_path, culturesim=False) as (neurons, _):
        r_base, r_evoked = _evoked(neurons, pulses)
    print(f"culturesim: {base} before, {evoked} after; random source: {r_base}, {r_evoked}")
    assert evoked >= 5 * base + 10 * pulses
    assert r_base > 5 * pulses  # it does spike ...
    assert r_evoked < 1.5 * r_base + 3 * math.sqrt(r_base)  # ... whatever the pulses


def test_in_real_time_pulses_are_delivered_and_the_source_keeps_up(monkeypatch, tmp_path):
    """(5, real time) Two pulses of the same protocol on the wall clock (6 s): the SDK
    publishes a pulse made outside a loop only once it is due, so the source may hear of it
    after its frame was served; it then acts from the first frame not yet served, and the
    delay is counted. Both pulses are delivered, their delays stay under 100 ms, and the source
    makes its culture faster than real time.

    The response itself is asserted in accelerated time only (the test above): here the delay
    depends on the wall clock (8 to 48 frames in seven local runs), the culture's response is
    all or none and depends on the step a pulse lands in, and in two of those seven runs neither
    pulse evoked a burst (2 and 4 spikes after, against 96 to 190 in the others)."""
    pulses = 2
    with sdk(monkeypatch, tmp_path, accelerated=False) as (neurons, stats):
        base, evoked = _evoked(neurons, pulses)
    print(
        f"real time: {base} before, {evoked} after; source {stats['speed_x_realtime']:.1f}× "
        f"real time, {stats['late_pulses']} late, delays {stats['delays_frames']} frames"
    )
    assert stats["pulses"] == pulses
    assert len(stats["delays_frames"]) == pulses
    assert all(0 <= d < 2500 for d in stats["delays_frames"])  # under 100 ms
    assert stats["speed_x_realtime"] > 1.0  # it keeps up


@pytest.mark.parametrize(
    "config, match",
    [
        ({"bogus": 1}, "unknown config key.*bogus"),
        ({"seed": "3"}, "'seed'"),
        ({"seed": -1}, "'seed'"),
        ({"seed": 1.5}, "'seed'"),
        ({"scene": "no/such/scene.toml"}, "'scene'.*no such file"),
        ({"scene": str(ROOT / "scenes" / "paper_left_right.toml")}, "readout.model"),
        ({"set": {"readout.sample_rate_hz": 30000.0}}, "readout.sample_rate_hz"),
        ({"set": {"readout.uv_per_unit": 0.1}}, "readout.uv_per_unit"),
        ({"set": {"no_such.key": 1}}, "no_such"),
        ({"set": ["readout.model=extracellular"]}, "'set'"),
        ({"threshold_sd": 0}, "'threshold_sd'"),
        ({"stim_mv_per_nc": -2.0}, "'stim_mv_per_nc'"),
        ({"engine": "tpu"}, "'engine'"),
    ],
)
def test_a_bad_config_is_an_error_that_names_what_is_wrong(config, match):
    with pytest.raises(ValueError, match=match):
        cl_source.source(**config)


def test_a_bad_config_fails_cl_open_with_its_message(monkeypatch, tmp_path):
    """Through the SDK: the factory runs in the application's process first (for the
    metadata), so ``cl.open()`` raises the source's error, not a dead producer's."""
    monkeypatch.setenv("CL_SDK_VISUALISATION", "0")
    monkeypatch.chdir(tmp_path)
    cl.sim.set_simulator_data_source(FACTORY, {"scene": "missing.toml"})
    try:
        with pytest.raises(ValueError, match="missing.toml"):
            with cl.open():
                pass
    finally:
        cl.sim.clear_simulator_data_source()


def test_the_mapping_and_the_gain_are_documented_numbers():
    """Channel c is MCS electrode (c // 8 + 1)(c % 8 + 1); the default gain makes the SDK's
    shorthand pulse (1 µA, 160 µs a phase) the scene's stimulus.amplitude_mv, and `set`
    reaches it."""
    assert [cl_source.electrode_of(c) for c in (1, 4, 8, 27, 62)] == ["12", "15", "21", "44", "87"]
    assert all(cl_source.channel_of(cl_source.electrode_of(c)) == c for c in range(64))
    s = cl_source.source()
    assert s.stim_mv_per_nc == pytest.approx(30.0 / 0.16)
    s = cl_source.source(set={"stimulus.amplitude_mv": 20.0})
    assert s.stim_mv_per_nc == pytest.approx(20.0 / 0.16)
    assert cl_source.source(stim_mv_per_nc=50).stim_mv_per_nc == 50.0
