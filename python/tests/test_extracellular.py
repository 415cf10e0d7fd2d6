"""The extracellular readout (scenes/mea_extracellular.toml) against SpikeInterface: the Open
Ephys recording reads with the three readers, the noise is what MEAs record, a 5 sigma
detector finds the ground truth's units, the truth agrees with the spike file, stimulation
artefacts saturate and recover inside their windows.

One 20 s run of the scene, shared by the module (stimulation of the left pads from 5 s on).
"""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import extracellular_score as xs
from openephys_check import RECORDING, STREAM, check_openephys

DURATION_S = 20
SEED = 1
RATE = 25_000.0
UV_PER_COUNT = 0.195
# Bounds on detect_peaks (5 sigma, by channel) against the truth, pooled over electrodes, on
# these 20 s: a few points below the lowest of seeds 1, 2, 3 (precision 0.992, 0.980, 0.985;
# recall 0.451, 0.407, 0.465; isolated full-size spikes 0.798, 0.794, 0.817; measured with
# scripts/validate_extracellular.py --duration 20, 2026-12-22). Recall over all spikes is low because the
# culture bursts: in-burst spikes shrink (x(ISI/100 ms)^0.2) and overlap within 0.4 ms.
MIN_PRECISION = 0.95
MIN_RECALL = 0.37
MIN_RECALL_ISOLATED = 0.75


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    exe = xs.cli_binary()
    if not Path(exe).exists():
        pytest.fail(f"no culturesim binary at {exe}: run `cargo build --release` first")
    out = tmp_path_factory.mktemp("mea")
    paths = xs.run_cli(exe, out, DURATION_S, SEED)
    truth = xs.load_truth(paths["truth"])
    rec = xs.load_recording(paths["openephys"])
    rec_f = xs.spike_band(rec)
    noise = xs.noise_levels(rec_f)
    names = [str(c) for c in rec.get_channel_ids()]
    return dict(paths=paths, truth=truth, rec=rec, rec_f=rec_f, noise=noise, names=names)


def _ttl_edges(folder):
    ttl = Path(folder) / RECORDING / "events" / STREAM / "TTL"
    states = np.load(ttl / "states.npy")
    samples = np.load(ttl / "sample_numbers.npy")
    return [(int(s), abs(int(st)) - 1, bool(st > 0)) for s, st in zip(samples, states)]


def _mcs_names():
    return {f"{c}{r}" for c in range(1, 9) for r in range(1, 9)} - {"11", "18", "81", "88"}


def test_three_readers_read_the_recording_with_its_stimulation_lines(run):
    truth, names = run["truth"], run["names"]
    assert [e["name"] for e in truth["electrodes"]] == names
    assert set(names) == _mcs_names() and len(names) == 60
    assert truth["sample_rate_hz"] == RATE and truth["uv_per_unit"] == UV_PER_COUNT
    folder = run["paths"]["openephys"]
    edges = _ttl_edges(folder)
    check_openephys(
        folder,
        channels=names,
        rate_hz=RATE,
        n_samples=int(DURATION_S * RATE),
        bit_volts=UV_PER_COUNT,
        ttl_events=edges,
    )
    rising = [(s, line) for s, line, r in edges if r]
    assert rising, "no stimulation pulse in the TTL lines"
    # nothing before the first stimulation epoch (5 s), 10 Hz pulses after it
    assert min(s for s, _ in rising) == int(5.0 * RATE)
    # each rising edge is a pulse starting on its line's electrode: the truth's saturating
    # artefact of that electrode at that step (sample t*n is the step's first)
    a = truth["artefact_events"]
    sat = ~np.isnan(a["saturated_until_s"])
    starts = sorted(zip(np.round(a["start_s"][sat] * RATE).astype(int).tolist(), a["electrode"][sat].tolist()))
    assert starts == sorted(rising)


def test_only_the_reference_is_flat_and_the_noise_is_that_of_an_mea(run):
    names, rec, noise = run["names"], run["rec"], run["noise"]
    raw = rec.get_traces(start_frame=0, end_frame=int(3 * RATE))
    flat = [n for n, sd in zip(names, raw.std(axis=0)) if sd == 0]
    assert flat == [xs.REFERENCE]
    ref = names.index(xs.REFERENCE)
    assert noise[ref] == 0
    others = np.delete(noise, ref)
    bad = {n: round(float(v), 2) for n, v in zip(names, noise) if n != xs.REFERENCE and not 2 <= v <= 5}
    assert not bad, f"spike-band MAD noise outside 2-5 µV: {bad}"
    # and near the stated spike-band RMS of white and background noise (2.83 µV)
    stated = run["truth"]["noise"]
    stated = float(np.hypot(stated["white_uv_rms"], stated["background_uv_rms"]))
    assert abs(np.median(others) - stated) < 0.15 * stated, (np.median(others), stated)


def test_detect_peaks_finds_the_ground_truth(run):
    truth, rec_f, noise = run["truth"], run["rec_f"], run["noise"]
    det = xs.detect(rec_f, noise)
    s = xs.score(det, truth, RATE)
    print(
        f"\nprecision {s['precision']:.3f} recall {s['recall']:.3f} "
        f"(tp {s['tp']} weak {s['weak']} fp {s['fp']} fn {s['fn']})"
    )
    assert s["tp"] > 500, {k: v for k, v in s.items() if k != "per_electrode"}
    assert s["precision"] >= MIN_PRECISION, s
    assert s["recall"] >= MIN_RECALL, s
    iso = xs.isolated_recall(truth, det, RATE)
    print(f"recall over isolated full-size spikes {iso:.3f}")
    assert iso >= MIN_RECALL_ISOLATED


def test_truth_spikes_are_in_the_spike_file(run):
    sp = run["truth"]["spike_events"]
    assert sp["neuron"].size > 0
    csv = pd.read_csv(run["paths"]["spikes"], dtype={"t_ms": np.int64, "neuron": np.int64})
    assert list(csv.columns) == ["t_ms", "neuron"]
    n_cells = int(max(csv["neuron"].max(), sp["neuron"].max())) + 1
    keys = np.unique(csv["t_ms"].to_numpy() * n_cells + csv["neuron"].to_numpy())
    # the trough is 0.5 + u ms after its step began (u in [0, 1)); step n is stamped n + 1 ms
    x = sp["trough_s"] * 1000.0 - 0.5
    t_ms = np.floor(x + 1e-9).astype(np.int64) + 1
    found = np.isin(t_ms * n_cells + sp["neuron"], keys)
    missing = [(float(a), int(b)) for a, b in zip(sp["trough_s"][~found][:5], sp["neuron"][~found][:5])]
    assert found.all(), f"{(~found).sum()} of {found.size} truth spikes not in the spike file, e.g. {missing}"
    # trough_sample is trough_s * rate - 1
    np.testing.assert_allclose(sp["trough_sample"], sp["trough_s"] * RATE - 1, atol=1e-6)
    # the truth's units are exactly the cells it lists, and only their spikes are events
    units = {u["neuron"] for u in run["truth"]["units"]}
    assert set(np.unique(sp["neuron"]).tolist()) <= units
    assert run["truth"]["spikes"] == sp["neuron"].size


def test_stimulated_pads_saturate_and_recover_within_their_windows(run):
    truth, rec, names = run["truth"], run["rec"], run["names"]
    a = truth["artefact_events"]
    sat = ~np.isnan(a["saturated_until_s"])
    assert sat.sum() > 0
    # the rail as int16 counts of 0.195 µV hold it: 6000 µV is 30769.2 counts, stored 30769
    rail = truth["range_uv"] - UV_PER_COUNT
    sp = truth["spike_events"]
    spike_frame = np.round(sp["trough_sample"]).astype(np.int64)
    checked, skipped, fails = 0, 0, []
    for e in np.unique(a["electrode"][sat]):
        trace = rec.get_traces(channel_ids=[rec.get_channel_ids()[e]])[:, 0]
        # sigma: the pad's raw (broadband) noise before the first stimulation epoch
        sigma = float(np.std(trace[: int(5 * RATE)]))
        units = [u["neuron"] for u in truth["electrodes"][e]["units"]]
        own = np.sort(spike_frame[np.isin(sp["neuron"], units)])
        for k in np.flatnonzero(sat & (a["electrode"] == e)):
            g0 = int(round(a["start_s"][k] * RATE))  # the pulse's first sample
            g_sat = int(np.ceil(a["saturated_until_s"][k] * RATE - 1))
            g_end = int(np.ceil(a["end_s"][k] * RATE - 1))
            if g_end + 13 >= trace.size:
                continue
            if not (np.abs(trace[g0 : g_sat + 1]) >= rail).any():
                fails.append((names[e], a["start_s"][k], "not saturated"))
            # back within 5 sigma of the 2 ms before the pulse, over the 0.5 ms from end_s;
            # unless a unit's spike (its waveform 0.5 ms before to 2 ms after the trough) is
            # there: stimulation evokes spikes within milliseconds
            lo, hi = np.searchsorted(own, [g0 - int(2.5e-3 * RATE), g_end + int(3e-3 * RATE)])
            if hi > lo:
                skipped += 1
                continue
            checked += 1
            base = np.median(trace[g0 - int(2e-3 * RATE) : g0 - 5])
            after = np.median(trace[g_end : g_end + 13])
            if abs(after - base) > 5 * sigma:
                fails.append((names[e], a["start_s"][k], f"{after - base:+.1f} µV at end_s, sigma {sigma:.2f}"))
    assert not fails, f"{len(fails)} of {checked} pulses: {fails[:10]}"
    # most pulses are free of evoked spikes at their end
    assert checked > 0.8 * (checked + skipped), (checked, skipped)


def test_the_nwb_file_holds_the_same_25_khz_signal_for_spikeinterface(run, tmp_path):
    """`run --nwb` of the same scene and seed: SpikeInterface's NWB reader gets the Open Ephys
    recording's samples (the same µV, at 25 kHz), so the detection scored above holds on it."""
    import os
    import subprocess
    import sys

    from spikeinterface.extractors import read_nwb_recording

    pytest.importorskip("pynwb")
    out = tmp_path / "mea.nwb"
    seconds = 2
    subprocess.run(
        [str(xs.cli_binary()), "run", str(xs.SCENE), "--seed", str(SEED), "--duration", str(seconds),
         "--engine", "cpu", "--nwb", str(out)],
        check=True, capture_output=True, env=dict(os.environ, CULTURESIM_PYTHON=sys.executable),
    )
    nwb = read_nwb_recording(out)
    assert nwb.get_sampling_frequency() == RATE
    assert nwb.get_num_samples() == int(seconds * RATE)
    oe = run["rec"]
    ids = [i for i in oe.get_channel_ids() if i in set(nwb.get_channel_ids())]
    assert len(ids) == 60, nwb.get_channel_ids()
    a = nwb.get_traces(channel_ids=ids, return_in_uV=True)
    b = oe.get_traces(channel_ids=ids, end_frame=int(seconds * RATE), return_in_uV=True)
    # float32 volts against int16 counts of 0.195 µV: the same samples to float32 precision
    np.testing.assert_allclose(a, b, atol=1e-3 + 1e-6 * np.abs(b).max())
    assert np.std(a, axis=0)[[i != "15" for i in ids]].min() > 1.0  # no flat electrode


def test_the_python_api_gives_every_sample_of_the_recording(run):
    """`Simulation.run(ms, samples=True)`: the Open Ephys recording's samples, in µV, from
    Python (the same scene and seed); None unless asked; refused for the paper model."""
    import culturesim as cs

    sim = cs.Simulation(cs.load_scene(xs.SCENE, seed=SEED), engine="cpu", history=False)
    assert sim.run(100).samples is None
    chunk = sim.run(400, samples=True)
    assert chunk.samples.shape == (400 * 25, 60) and chunk.samples.dtype == np.float32
    oe = run["rec"]
    want = oe.get_traces(start_frame=100 * 25, end_frame=500 * 25, return_in_uV=True)
    np.testing.assert_allclose(chunk.samples, want, atol=1e-3)
    # int16 storage: whole counts of 0.195 µV
    counts = chunk.samples / UV_PER_COUNT
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-3)
    paper = cs.Simulation(cs.load_scene(xs.ROOT / "scenes" / "paper_left_right.toml"), engine="cpu", history=False)
    with pytest.raises(ValueError, match="extracellular"):
        paper.run(10, samples=True)


def test_restore_state_restores_the_extracellular_readout():
    """`save_state` / `restore_state` bring back the readout's own state too (the waveforms
    still to come, the background noise's filters, a pulse's artefact residual): the samples
    after a restore are the first pass's, bit for bit, the steps just after a pulse included."""
    import culturesim as cs

    sim = cs.Simulation(cs.load_scene(xs.SCENE, seed=SEED), engine="cpu", history=False)
    sim.run(300)
    sim.set_stimulus(["44"], np.array([30.0], dtype=np.float32))
    sim.run(1)
    state = sim.save_state()
    first = sim.run(40, samples=True).samples
    sim.restore_state(state)
    again = sim.run(40, samples=True).samples
    assert np.abs(first).max() > 100.0  # the artefact's residual and spikes are in it
    np.testing.assert_array_equal(first, again)
