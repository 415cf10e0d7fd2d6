"""The Python API against the command line and itself: the same spikes as `culturesim run
--spikes`, chunked runs equal to one run, stimulation, drugs, checkpoints, the summary, the
loop, NWB files, sweeps, errors and Ctrl-C."""

import csv
import json
import os
import subprocess
import sys
import threading
import _thread
from pathlib import Path

import numpy as np
import pytest

import culturesim as cs

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "scenes" / "paper_left_right.toml"
PROBE = ROOT / "scenes" / "probe_single_pulses.toml"


def cli_binary():
    """The culturesim binary the Rust tests built (`cargo test --release` builds it)."""
    exe = os.environ.get("CULTURESIM_BIN") or str(ROOT / "target" / "release" / "culturesim")
    if not Path(exe).exists():
        pytest.fail(f"no culturesim binary at {exe}: run `cargo build --release` first")
    return exe


def cli_spikes(tmp_path, *args):
    out = tmp_path / "spikes.csv"
    summary = tmp_path / "summary.json"
    subprocess.run(
        [cli_binary(), "run", *map(str, args), "--spikes", str(out), "--summary", str(summary)],
        check=True,
        capture_output=True,
    )
    with open(out, newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["t_ms", "neuron"]
    t = np.array([int(r[0]) for r in rows[1:]], dtype=np.int64)
    n = np.array([int(r[1]) for r in rows[1:]], dtype=np.int32)
    return t, n, json.loads(summary.read_text())


@pytest.fixture(scope="module")
def scene():
    return cs.load_scene(SCENE, seed=3)


@pytest.fixture(scope="module")
def culture(scene):
    return cs.build(scene)


def test_python_spikes_equal_the_cli_spike_file(tmp_path, scene):
    t, n, summary = cli_spikes(tmp_path, SCENE, "--seed", 3, "--duration", 3)
    sim = cs.Simulation(scene, engine="cpu")
    c = sim.run(3000)
    assert len(t) > 100, "too few spikes to compare"
    np.testing.assert_array_equal(c.spikes_t_ms, t)
    np.testing.assert_array_equal(c.spikes_neuron, n)
    s = sim.summary()
    # The whole summary but its timings is the CLI's.
    timing = {"wall_seconds", "realtime_factor", "build_seconds"}
    for k, v in summary.items():
        if k not in timing:
            assert s[k] == v, k


@pytest.mark.parametrize("sizes", [[1, 1, 998, 1000], [7] * 285 + [5], [333, 667, 1000], [2000]])
def test_chunks_of_any_size_give_the_spikes_of_one_run(scene, culture, sizes):
    one = cs.Simulation(scene, culture=culture).run(2000)
    sim = cs.Simulation(scene, culture=culture)
    parts = [sim.run(k) for k in sizes]
    assert sum(p.steps for p in parts) == 2000 == sim.time_ms
    np.testing.assert_array_equal(np.concatenate([p.spikes_t_ms for p in parts]), one.spikes_t_ms)
    np.testing.assert_array_equal(
        np.concatenate([p.spikes_neuron for p in parts]), one.spikes_neuron
    )
    np.testing.assert_array_equal(np.concatenate([p.pads for p in parts]), one.pads)
    assert [p.t0_ms for p in parts] == list(np.cumsum([0] + sizes[:-1]))


def test_chunk_arrays(scene, culture):
    sim = cs.Simulation(scene, culture=culture)
    c = sim.run(500)
    assert c.spikes_t_ms.dtype == np.int64 and c.spikes_neuron.dtype == np.int32
    assert c.pads.dtype == np.float32 and c.pads.shape == (500, 60)
    assert len(sim.electrode_names) == 60
    ref = culture.electrodes["reference"]
    assert ref.sum() == 1 and np.all(c.pads[:, ref] == 0), "the reference electrode reads 0"
    assert np.all((c.spikes_t_ms >= 1) & (c.spikes_t_ms <= 500))
    assert np.all(np.diff(c.spikes_t_ms) >= 0)
    assert c.spikes_neuron.max(initial=0) < culture.neurons


def test_the_culture_as_arrays(culture):
    cells = culture.cells
    assert set(cells) == {"x_um", "y_um", "excitatory"}
    assert len(cells["x_um"]) == culture.neurons
    assert 0.6 < cells["excitatory"].mean() < 0.95
    syn = culture.synapses
    assert len(syn["pre"]) == culture.n_synapses == len(syn["post"])
    assert syn["delay_ms"].min() >= 1
    exc_pre = cells["excitatory"][syn["pre"]]
    assert np.all(syn["weight"][exc_pre] > 0) and np.all(syn["weight"][~exc_pre] < 0)
    e = culture.electrodes
    assert e["name"][:3] == ["12", "13", "14"] and len(e["x_um"]) == 60


def test_culture_info_equals_the_cli(tmp_path, culture):
    path = tmp_path / "c.culture"
    culture.save(path)
    out = subprocess.run(
        [cli_binary(), "info", str(path), "--json"], check=True, capture_output=True, text=True
    )
    assert culture.info() == json.loads(out.stdout)
    again = cs.Culture.load(path)
    assert again.neurons == culture.neurons and again.n_synapses == culture.n_synapses
    np.testing.assert_array_equal(again.synapses["weight"], culture.synapses["weight"])


def test_a_built_culture_runs_as_the_scene_would(scene, culture):
    a = cs.Simulation(scene).run(1000)
    b = cs.Simulation(scene, culture=culture).run(1000)
    np.testing.assert_array_equal(a.spikes_neuron, b.spikes_neuron)


def test_scene_access_and_overrides():
    s = cs.load_scene(SCENE, set={"culture.stage": "young", "run.duration_s": 2.5}, seed=4)
    assert s.get("culture.stage") == "young" and s.get("run.seed") == 4
    assert s.get("run.duration_s") == 2.5
    assert s.to_dict()["culture"]["layout"] == "aggregated"
    assert s.get("stimulus.epochs.1.pads") == "left"
    with pytest.raises(KeyError, match="run.nope"):
        s.get("run.nope")
    default = cs.load_scene()
    assert default.path is None and default.get("culture.layout") == "aggregated"
    assert cs.load_scene(defaults=True).get("culture.layout") == "uniform"
    assert "[culture]" in s.to_toml()


def test_scene_errors_name_the_key_the_file_and_the_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[growth]\nsigma_um = -5.0\n')
    with pytest.raises(cs.SceneError) as e:
        cs.load_scene(bad)
    msg = str(e.value)
    assert "growth.sigma_um" in msg and f"{bad}:2" in msg
    assert isinstance(e.value, ValueError)
    with pytest.raises(cs.SceneError, match="culture.stage"):
        cs.load_scene(SCENE, set={"culture.stage": "ancient"})
    with pytest.raises(cs.SceneError, match="nope.toml"):
        cs.load_scene(tmp_path / "nope.toml")
    with pytest.raises(TypeError, match="set"):
        cs.load_scene(SCENE, set={"run.seed": object()})
    with pytest.raises(ValueError, match="seed"):
        cs.load_scene(SCENE, seed=-1)


def test_bad_arguments_are_python_errors(tmp_path, scene, culture):
    with pytest.raises(ValueError, match="engine"):
        cs.Simulation(scene, engine="tpu")
    sim = cs.Simulation(scene, culture=culture)
    with pytest.raises(ValueError, match="99"):
        sim.stimulate(["99"])
    with pytest.raises(ValueError, match="reference"):
        sim.stimulate(["15"])
    with pytest.raises(ValueError, match="amplitude_mv"):
        sim.stimulate(["44"], amplitude_mv=float("nan"))
    with pytest.raises(ValueError, match="columns"):
        sim.set_stimulus(["44", "45"], np.zeros((10, 3)))
    with pytest.raises(ValueError, match="drug"):
        sim.apply_drug("caffeine", 1.0)
    with pytest.raises(ValueError, match="concentration"):
        sim.apply_drug("ttx", -1.0)
    with pytest.raises(OverflowError):
        sim.run(-5)
    garbage = tmp_path / "g.culture"
    garbage.write_bytes(b"not a culture")
    with pytest.raises(cs.CultureError, match="g.culture"):
        cs.Culture.load(garbage)
    assert sim.time_ms == 0, "a refused call changes nothing"


def test_a_pulse_evokes_spikes_and_set_stimulus_is_the_same_pulse(culture):
    scene = cs.load_scene(SCENE, seed=3, set={"stimulus.epochs.1.pads": "none"})
    base = cs.Simulation(scene, culture=culture)
    base.run(1000)
    quiet = base.run(60)
    a = cs.Simulation(scene, culture=culture)
    a.run(1000)
    a.stimulate(["44", "45", "54", "55"], amplitude_mv=80.0)
    pulsed = a.run(60)
    assert len(pulsed.spikes_neuron) > len(quiet.spikes_neuron) + 5
    width = int(scene.get("stimulus.pulse_width_ms"))
    b = cs.Simulation(scene, culture=culture)
    b.run(1000)
    b.set_stimulus(["44", "45", "54", "55"], np.full(width, 80.0))
    same = b.run(60)
    np.testing.assert_array_equal(same.spikes_neuron, pulsed.spikes_neuron)
    np.testing.assert_array_equal(same.pads, pulsed.pads)


def test_apply_drug_equals_the_scene_application(culture):
    scene = cs.load_scene(SCENE, seed=3)
    sim = cs.Simulation(scene, culture=culture)
    sim.run(1500)
    sim.apply_drug("bicuculline", 10.0, wash_in_s=0.5)
    after = sim.run(2000)
    scheduled = cs.load_scene(
        SCENE,
        seed=3,
        set=[
            "pharmacology.applications=[{drug = \"bicuculline\", concentration = 10.0, "
            "start_s = 1.5, wash_in_s = 0.5}]"
        ],
    )
    ref = cs.Simulation(scheduled, culture=culture)
    ref.run(1500)
    expected = ref.run(2000)
    np.testing.assert_array_equal(after.spikes_t_ms, expected.spikes_t_ms)
    np.testing.assert_array_equal(after.spikes_neuron, expected.spikes_neuron)
    untreated = cs.Simulation(scene, culture=culture)
    untreated.run(1500)
    assert not np.array_equal(untreated.run(2000).spikes_neuron, after.spikes_neuron)


def test_restore_state_goes_back_in_time(scene, culture):
    sim = cs.Simulation(scene, culture=culture)
    sim.run(700)
    state = sim.save_state()
    assert state.time_ms == 700
    sim.stimulate(["44"])
    a = sim.run(800)
    s_a = sim.summary()
    sim.restore_state(state)
    assert sim.time_ms == 700
    sim.stimulate(["44"])
    b = sim.run(800)
    np.testing.assert_array_equal(a.spikes_neuron, b.spikes_neuron)
    np.testing.assert_array_equal(a.pads, b.pads)
    s_b = sim.summary()
    for k in ("steps", "spikes_total", "commands", "total_motion", "bursts"):
        assert s_a[k] == s_b[k], k


def test_the_loop_runs_its_ticks_and_feeds_back(culture):
    scene = cs.load_scene(SCENE, seed=3)
    sim = cs.Simulation(scene, culture=culture)
    # The detector learns its noise in its first window (3 s); the schedule stimulates the
    # left half from 5 s, and the culture's answers are detected.
    sim.run(5000)
    stimulated = 0
    ticks = 0
    for tick in sim.loop(tick_ms=5, realtime=False, duration_ms=2003):
        ticks += 1
        assert tick.pads.shape == (tick.steps, 60)
        if tick.detected:
            sim.stimulate(["44"])
            stimulated += 1
    assert ticks == 401 and tick.steps == 3 and sim.time_ms == 7003
    assert stimulated > 0
    st = sim.loop_stats()
    assert st["ticks"] == 401 and st["missed"] == 0


def test_a_real_time_loop_keeps_the_wall_clock():
    scene = cs.load_scene(SCENE, seed=3)
    sim = cs.Simulation(scene)
    import time

    t0 = time.monotonic()
    n = sum(1 for _ in sim.loop(tick_ms=10, realtime=True, duration_ms=300))
    wall = time.monotonic() - t0
    assert n == 30
    # Paced: never ahead of the wall clock (the bound above is generous for a shared machine).
    assert wall >= 0.299
    st = sim.loop_stats()
    assert st["ticks"] == 30 and st["max_lag_ms"] >= 0 and st["p99_lag_ms"] <= st["max_lag_ms"]


def test_ctrl_c_stops_a_long_run_with_keyboard_interrupt(scene, culture):
    sim = cs.Simulation(scene, culture=culture)
    timer = threading.Timer(0.3, _thread.interrupt_main)
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        sim.run(10_000_000)
    timer.cancel()
    stopped = sim.time_ms
    assert 0 < stopped < 10_000_000
    # It stopped at a batch's end and goes on from there.
    assert stopped % 100 == 0
    sim.run(100)
    assert sim.time_ms == stopped + 100


def test_write_nwb_reads_back_and_passes_the_inspector(tmp_path, culture):
    pynwb = pytest.importorskip("pynwb")
    scene = cs.load_scene(SCENE, seed=3)
    sim = cs.Simulation(scene, culture=culture)
    c = sim.run(2000)
    sim.stimulate(["44"])
    c2 = sim.run(500)
    path = sim.write_nwb(tmp_path / "run.nwb")
    with pynwb.NWBHDF5IO(str(path), "r") as io:
        f = io.read()
        es = f.acquisition["ElectricalSeries"]
        data = es.data[:]
        assert data.shape == (2500, 60) and es.rate == 1000.0
        np.testing.assert_array_equal(data, np.concatenate([c.pads, c2.pads]))
        units = f.units.to_dataframe()
        assert len(units) == culture.neurons
        n_spikes = sum(len(s) for s in units["spike_times"])
        assert n_spikes == len(c.spikes_neuron) + len(c2.spikes_neuron)
        stim = f.intervals["stimulation"].to_dataframe()
        assert any("44" in list(e) for e in stim["electrodes"])
        assert "paper_left_right" in f.protocol or "[culture]" in f.protocol
    from nwbinspector import inspect_nwbfile, Importance

    bad = [
        m
        for m in inspect_nwbfile(nwbfile_path=str(path))
        if m.importance in (Importance.CRITICAL, Importance.PYNWB_VALIDATION, Importance.ERROR)
    ]
    assert bad == [], bad
    # SpikeInterface reads the recording and the units, on one clock: a spike of step n is at
    # frame n, the frame of that step's dish state.
    from spikeinterface.extractors import read_nwb_recording, read_nwb_sorting

    rec = read_nwb_recording(path)
    assert rec.get_num_channels() == 60 and rec.get_num_frames() == 2500
    np.testing.assert_allclose(
        rec.get_traces(return_in_uV=True),
        np.concatenate([c.pads, c2.pads]).astype(np.float64) * 1e6,
        rtol=1e-6,
        atol=1e-6,
    )
    sorting = read_nwb_sorting(path, electrical_series_path="acquisition/ElectricalSeries")
    assert sorting.get_num_units() == culture.neurons
    t = np.concatenate([c.spikes_t_ms, c2.spikes_t_ms])
    n = np.concatenate([c.spikes_neuron, c2.spikes_neuron])
    busiest = int(np.bincount(n).argmax())
    unit = sorting.get_unit_ids()[busiest]
    np.testing.assert_array_equal(sorting.get_unit_spike_train(unit), np.sort(t[n == busiest] - 1))
    # The simulation goes on after writing.
    sim.run(100)
    assert sim.time_ms == 2600


def test_run_nwb_on_the_command_line_equals_write_nwb(tmp_path, culture):
    pynwb = pytest.importorskip("pynwb")
    out = tmp_path / "cli.nwb"
    env = dict(os.environ, CULTURESIM_PYTHON=sys.executable)
    subprocess.run(
        [cli_binary(), "run", str(SCENE), "--seed", "3", "--duration", "1.5", "--nwb", str(out)],
        check=True,
        capture_output=True,
        env=env,
    )
    sim = cs.Simulation(cs.load_scene(SCENE, seed=3), culture=culture)
    sim.run(1500)
    mine = sim.write_nwb(tmp_path / "py.nwb")
    with pynwb.NWBHDF5IO(str(out), "r") as a, pynwb.NWBHDF5IO(str(mine), "r") as b:
        fa, fb = a.read(), b.read()
        np.testing.assert_array_equal(
            fa.acquisition["ElectricalSeries"].data[:], fb.acquisition["ElectricalSeries"].data[:]
        )
        ua, ub = fa.units.to_dataframe(), fb.units.to_dataframe()
        for x, y in zip(ua["spike_times"], ub["spike_times"]):
            np.testing.assert_array_equal(x, y)


def test_run_nwb_without_pynwb_exits_2_before_any_work(tmp_path):
    out = tmp_path / "x.nwb"
    lvm = tmp_path / "x.lvm"
    env = dict(os.environ, CULTURESIM_PYTHON=str(tmp_path / "no-python-here"))
    r = subprocess.run(
        [cli_binary(), "run", str(SCENE), "--duration", "1", "--nwb", str(out), "--lvm", str(lvm)],
        capture_output=True,
        text=True,
        env=env,
    )
    assert r.returncode == 2
    assert "pip install" in r.stderr and "pynwb" in r.stderr
    assert not out.exists() and not lvm.exists()


def test_sweep_returns_its_table(tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text(
        f'scene = "{SCENE.as_posix()}"\ncommand = "run"\nout = "out"\n'
        'columns = ["spikes_total", "seed"]\n'
        '[set]\n"run.duration_s" = 1.0\n"run.engine" = "cpu"\n'
        '[grid]\n"run.seed" = [1, 2, 3]\n'
    )
    table = cs.sweep(sweep, jobs=2)
    try:
        import pandas as pd

        assert isinstance(table, pd.DataFrame)
        cols = {c: list(table[c]) for c in table.columns}
    except ImportError:
        cols = table
    assert cols["status"] == ["ok", "ok", "ok"]
    assert cols["seed"] == [1, 2, 3]
    assert len(set(cols["spikes_total"])) == 3
    # Points done are not run again.
    again = cs.sweep(sweep, jobs=1)
    assert list(again["spikes_total"]) == cols["spikes_total"]
    with pytest.raises(cs.SweepError, match="s2.toml"):
        cs.sweep(tmp_path / "s2.toml")


def test_the_package_is_typed():
    pkg = Path(cs.__file__).parent
    assert (pkg / "py.typed").exists() and (pkg / "_culturesim.pyi").exists()
    for name in cs.__all__:
        assert getattr(cs, name) is not None
        obj = getattr(cs, name)
        if callable(obj) and not isinstance(obj, type(BaseException)):
            assert obj.__doc__, f"{name} has no docstring"


def test_errors_are_culturesim_errors_of_the_builtin_kind(tmp_path):
    for cls, builtin in [
        (cs.SceneError, ValueError),
        (cs.CultureError, ValueError),
        (cs.SimulationError, RuntimeError),
        (cs.SweepError, RuntimeError),
    ]:
        assert issubclass(cls, cs.CulturesimError) and issubclass(cls, builtin), cls
    with pytest.raises(cs.CulturesimError):
        cs.load_scene(tmp_path / "missing.toml")


def test_a_tick_names_each_electrode_once_and_the_last_tick_is_due_at_the_end(culture):
    sim = cs.Simulation(cs.load_scene(SCENE, seed=3), culture=culture)
    sim.run(5000)
    ticks = list(sim.loop(tick_ms=50, realtime=False, duration_ms=2000))
    assert any(len(t.detected) > 1 for t in ticks)
    for t in ticks:
        assert len(set(t.detected)) == len(t.detected)
        assert sorted(t.detected, key=sim.electrode_names.index) == t.detected
        assert set(t.detected) == {sim.electrode_names[e] for e in t.detected_electrode}
        assert np.all((t.detected_t_ms > t.t_ms) & (t.detected_t_ms <= t.t_ms + t.steps))
    # A shorter last tick is due when its last step is, not a whole tick after the one before.
    list(sim.loop(tick_ms=10, realtime=True, duration_ms=25))
    assert sim.loop_stats()["missed"] == 0


def test_set_stimulus_takes_a_named_set_and_a_state_of_another_culture_is_refused(culture):
    scene = cs.load_scene(SCENE, seed=3)
    sim = cs.Simulation(scene, culture=culture)
    sim.set_stimulus("left", np.ones(3))
    other = cs.Simulation(cs.load_scene(SCENE, seed=4))
    with pytest.raises(ValueError, match="another culture"):
        sim.restore_state(other.save_state())


def test_sweep_warns_of_a_column_no_summary_has(tmp_path):
    sweep = tmp_path / "w.toml"
    sweep.write_text(
        f'scene = "{SCENE.as_posix()}"\ncommand = "run"\nout = "out"\n'
        'columns = ["spikes_totl"]\n'
        '[set]\n"run.duration_s" = 0.2\n"run.engine" = "cpu"\n'
        '[grid]\n"run.seed" = [1]\n'
    )
    with pytest.warns(RuntimeWarning, match="spikes_totl"):
        cs.sweep(sweep, jobs=1)


def _vulkan_driver():
    """A Vulkan driver is installed (as build.rs decides for the Rust GPU tests)."""
    if os.environ.get("CULTURESIM_REQUIRE_GPU") or os.environ.get("VK_ICD_FILENAMES"):
        return True
    dirs = ["/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d"]
    return any(Path(d).is_dir() and any(Path(d).glob("*.json")) for d in dirs)


@pytest.mark.skipif(not _vulkan_driver(), reason="no Vulkan driver installed (the GPU engine needs one; mesa-vulkan-drivers gives llvmpipe)")
def test_the_gpu_engine_gives_the_cpu_engine_s_spikes(culture):
    scene = cs.load_scene(SCENE, seed=3)
    gpu = cs.Simulation(scene, culture=culture, engine="gpu")
    assert gpu.engine == "gpu"
    a = gpu.run(1500)
    b = cs.Simulation(scene, culture=culture, engine="cpu").run(1500)
    np.testing.assert_array_equal(a.spikes_t_ms, b.spikes_t_ms)
    np.testing.assert_array_equal(a.spikes_neuron, b.spikes_neuron)
    np.testing.assert_array_equal(a.pads, b.pads)


def test_scenes_and_cultures_pickle(tmp_path, culture):
    import pickle

    scene = cs.load_scene(SCENE, set={"culture.stage": "young"}, seed=5)
    again = pickle.loads(pickle.dumps(scene))
    assert again.to_toml() == scene.to_toml() and again.path == scene.path
    assert again.get("culture.stage") == "young"
    c = pickle.loads(pickle.dumps(culture))
    assert c.neurons == culture.neurons and c.seed == culture.seed
    np.testing.assert_array_equal(c.synapses["weight"], culture.synapses["weight"])
    s3 = cs.load_scene(SCENE, seed=3)
    a = cs.Simulation(pickle.loads(pickle.dumps(s3)), culture=c).run(1000)
    b = cs.Simulation(s3, culture=culture).run(1000)
    np.testing.assert_array_equal(a.spikes_neuron, b.spikes_neuron)
    with pytest.raises(cs.CultureError, match="pickled culture"):
        cs._culturesim._culture_from_bytes(b"not a culture")
