"""Tests of culturesim.nwb: round trip, nwbinspector, SpikeInterface, the run folder, errors, CLI."""

import copy
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from nwbinspector import Importance, inspect_nwbfile
from spikeinterface.extractors import read_nwb_recording, read_nwb_sorting

from conftest import NWB_PY, make_run, write_run_dir

BAD_LEVELS = {Importance.ERROR, Importance.PYNWB_VALIDATION, Importance.CRITICAL}


def _sorted_spikes(t, nid):
    t = np.asarray(t, dtype=np.int64)
    nid = np.asarray(nid, dtype=np.int64)
    order = np.lexsort((t, nid))
    return t[order], nid[order]


def _bad_messages(path):
    return [
        f"{m.importance.name} {m.check_function_name} at {m.location}: {m.message}"
        for m in inspect_nwbfile(nwbfile_path=str(path))
        if m.importance in BAD_LEVELS
    ]


def _assert_same_run(got, run, *, exact_ids=True):
    el = run["electrodes"]
    assert got["electrodes"]["name"] == list(el["name"])
    np.testing.assert_array_equal(got["electrodes"]["x_um"], np.float32(el["x_um"]))
    np.testing.assert_array_equal(got["electrodes"]["y_um"], np.float32(el["y_um"]))
    assert got["electrodes"]["reference"] == el["reference"]
    assert got["electrodes"].get("diameter_um") == el.get("diameter_um")
    assert got["pads"].dtype == np.float32
    np.testing.assert_array_equal(got["pads"], run["pads"])
    assert got["rate_hz"] == run["rate_hz"]
    assert got["pads_t0_ms"] == run["pads_t0_ms"]
    want_t, want_n = _sorted_spikes(run["spikes_t_ms"], run["spikes_neuron"])
    np.testing.assert_array_equal(got["spikes_t_ms"], want_t)
    np.testing.assert_array_equal(got["spikes_neuron"], want_n)
    for k in ("x_um", "y_um"):
        np.testing.assert_array_equal(got["cells"][k], np.float32(run["cells"][k]))
    np.testing.assert_array_equal(got["cells"]["excitatory"], np.asarray(run["cells"]["excitatory"], bool))
    for k, v in run["stimulation"].items():
        if k == "electrode":
            assert got["stimulation"][k] == list(v)
        else:
            np.testing.assert_array_equal(got["stimulation"][k], np.asarray(v, float))
    for k, v in run["drugs"].items():
        if k in ("drug", "unit"):
            assert got["drugs"][k] == list(v)
        else:
            np.testing.assert_array_equal(got["drugs"][k], np.asarray(v, float))
    for k in ("scene_toml", "scene_full_toml", "seed", "description", "array_name"):
        assert got[k] == run[k], k
    if exact_ids:
        assert got["identifier"] == run["identifier"]
        assert got["session_start_time"] == run["session_start_time"]


# ---------------------------------------------------------------------------------------------
# round trip and third-party readers


def test_round_trip(nwbmod, run, tmp_path):
    out = nwbmod.write_nwb(tmp_path / "run.nwb", **run)
    assert out == tmp_path / "run.nwb"
    _assert_same_run(nwbmod.read_nwb(out), run)
    assert sorted(os.listdir(tmp_path)) == ["run.nwb"]


def test_round_trip_no_stimulation_no_drugs_and_silent_neurons(nwbmod, tmp_path):
    run = make_run(stimulation=False, drugs=False, neurons=50, spikes=300)
    keep = run["spikes_neuron"] >= 3  # neurons 0, 1, 2 never spike
    run["spikes_t_ms"] = run["spikes_t_ms"][keep]
    run["spikes_neuron"] = run["spikes_neuron"][keep]
    run["description"] = ""
    run["pads_t0_ms"] = 250
    out = nwbmod.write_nwb(tmp_path / "run.nwb", **run)
    got = nwbmod.read_nwb(out)
    _assert_same_run(got, run)
    assert got["pads_t0_ms"] == 250
    import pynwb

    with pynwb.NWBHDF5IO(str(out), "r") as io:
        f = io.read()
        assert "stimulation" not in f.intervals and "drug_applications" not in f.intervals
        assert len(f.units) == 50
        assert all(len(f.units["spike_times"][i]) == 0 for i in range(3))
        assert f.acquisition["ElectricalSeries"].starting_time == 0.25
    assert _bad_messages(out) == []


def test_culture_without_cells(nwbmod, tmp_path):
    run = make_run(neurons=1, spikes=0, steps=100)
    run["cells"] = {k: v[:0] for k, v in run["cells"].items()}
    out = nwbmod.write_nwb(tmp_path / "run.nwb", **run)
    got = nwbmod.read_nwb(out)
    assert got["spikes_t_ms"].size == 0 and got["cells"]["x_um"].size == 0
    assert _bad_messages(out) == []


def test_file_layout(nwbmod, run, tmp_path):
    """Where each part lands: the places the book documents."""
    import pynwb

    out = nwbmod.write_nwb(tmp_path / "run.nwb", **run)
    with pynwb.NWBHDF5IO(str(out), "r") as io:
        f = io.read()
        es = f.acquisition["ElectricalSeries"]
        assert es.conversion == 1.0 and es.unit == "volts" and es.rate == 1000.0
        assert list(es.electrodes.data[:]) == list(range(60))
        assert es.data.compression == "gzip" and es.data.chunks is not None
        et = f.electrodes
        for col in (
            "channel_name",
            "x",
            "y",
            "rel_x",
            "rel_y",
            "is_reference",
            "reference",
            "location",
            "group",
            "group_name",
        ):
            assert col in et.colnames or col in ("location", "group"), col
        assert list(np.flatnonzero(et["is_reference"].data[:])) == [run["electrodes"]["name"].index("15")]
        assert "15" in es.description and "15" in es.electrodes.description
        assert f.units.description.startswith(
            "simulated ground truth: every neuron of the culture, not sorted from the recording"
        )
        assert f.units.resolution == 0.001
        assert f.protocol == run["scene_toml"] and f.notes == run["scene_full_toml"]
        assert f.session_id == "seed-7"
        assert f.subject.species == "Mus musculus"
        model = f.devices["MEA"].model
        assert model.manufacturer == "Multi Channel Systems" and model.model_number == "MCS 60MEA200/30"
        st = f.intervals["stimulation"]
        assert list(st["start_time"].data[:]) == [0.5, 1.2]
        dr = f.intervals["drug_applications"]
        assert list(dr["stop_time"].data[:]) == [1.5]
        assert "bicuculline 10 µM" in f.pharmacology


def test_non_mcs_array_manufacturer(nwbmod, run, tmp_path):
    import pynwb

    run["array_name"] = "custom 4x4"
    out = nwbmod.write_nwb(tmp_path / "run.nwb", **run)
    with pynwb.NWBHDF5IO(str(out), "r") as io:
        assert io.read().devices["MEA"].model.manufacturer == "culturesim"
    assert nwbmod.read_nwb(out)["array_name"] == "custom 4x4"


def test_nwbinspector_reports_nothing_bad(nwbmod, run, tmp_path):
    out = nwbmod.write_nwb(tmp_path / "run.nwb", **run)
    assert _bad_messages(out) == []


def test_one_epoch_on_several_electrodes_is_one_row(nwbmod, run, tmp_path):
    # Per-electrode rows that all start together would trip nwbinspector's CRITICAL
    # check_time_intervals_start_time_not_constant; they are stored as one interval.
    left = ["12", "13", "14", "21", "22"]
    run["stimulation"] = {
        "electrode": left,
        "start_s": [0.5] * 5,
        "stop_s": [1.5] * 5,
        "amplitude_mv": [30.0] * 5,
        "pulse_width_ms": [1.0] * 5,
        "pulse_rate_hz": [10.0] * 5,
    }
    out = nwbmod.write_nwb(tmp_path / "run.nwb", **run)
    assert _bad_messages(out) == []
    got = nwbmod.read_nwb(out)
    assert got["stimulation"]["electrode"] == left
    np.testing.assert_array_equal(got["stimulation"]["start_s"], [0.5] * 5)
    import pynwb

    with pynwb.NWBHDF5IO(str(out), "r") as io:
        st = io.read().intervals["stimulation"]
        assert len(st) == 1
        assert list(st["electrodes"][0]) == left


def test_spikeinterface_recording(nwbmod, run, tmp_path):
    out = nwbmod.write_nwb(tmp_path / "run.nwb", **run)
    rec = read_nwb_recording(out)
    names = run["electrodes"]["name"]
    assert rec.get_num_channels() == 60
    assert rec.get_num_frames() == run["pads"].shape[0]
    assert rec.get_sampling_frequency() == 1000.0
    assert [str(c) for c in rec.get_channel_ids()] == names
    loc = rec.get_channel_locations()
    np.testing.assert_allclose(loc[:, 0], run["electrodes"]["x_um"])
    np.testing.assert_allclose(loc[:, 1], run["electrodes"]["y_um"])
    uv = rec.get_traces(return_in_uV=True)
    np.testing.assert_allclose(uv, run["pads"].astype(np.float64) * 1e6, rtol=1e-6, atol=1e-6)
    is_ref = rec.get_property("is_reference")
    assert [names[i] for i in np.flatnonzero(is_ref)] == ["15"]


def test_spikeinterface_sorting(nwbmod, run, tmp_path):
    out = nwbmod.write_nwb(tmp_path / "run.nwb", **run)
    sorting = read_nwb_sorting(out, electrical_series_path="acquisition/ElectricalSeries")
    n = len(run["cells"]["x_um"])
    assert sorting.get_num_units() == n
    assert sorting.get_sampling_frequency() == 1000.0
    t, nid = _sorted_spikes(run["spikes_t_ms"], run["spikes_neuron"])
    ids = list(sorting.get_unit_ids())
    assert [int(u) for u in ids] == list(range(n))
    for u in (0, 1, n // 2, n - 1):
        # 1 kHz and a 0 ms start: frame = ms
        np.testing.assert_array_equal(sorting.get_unit_spike_train(ids[u]), t[nid == u])
    total = sum(len(sorting.get_unit_spike_train(u)) for u in ids)
    assert total == len(t)
    np.testing.assert_array_equal(
        np.asarray(sorting.get_property("excitatory"), bool), np.asarray(run["cells"]["excitatory"], bool)
    )


# ---------------------------------------------------------------------------------------------
# the run folder


def test_folder_gives_the_same_file(nwbmod, run, tmp_path):
    folder = write_run_dir(tmp_path / "out", run)
    direct = nwbmod.read_nwb(nwbmod.write_nwb(tmp_path / "direct.nwb", **run))
    via = nwbmod.read_nwb(nwbmod.write_nwb_from_dir(folder, tmp_path / "via.nwb"))
    _assert_same_run(via, run, exact_ids=False)
    for k in set(direct) - {"identifier", "session_start_time"}:
        a, b = direct[k], via[k]
        if isinstance(a, dict):
            assert a.keys() == b.keys(), k
            for kk in a:
                np.testing.assert_array_equal(np.asarray(a[kk]), np.asarray(b[kk]), err_msg=f"{k}.{kk}")
        elif isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=k)
        else:
            assert a == b, k
    assert via["identifier"] != direct["identifier"]


@pytest.mark.parametrize(
    "damage, needle",
    [
        (lambda f: (f / "pads.f32").write_bytes(b"\0" * 12), "pads.f32"),
        (lambda f: (f / "spikes_neuron.i32").unlink(), "spikes_neuron.i32"),
        (lambda f: (f / "cells_excitatory.u8").write_bytes(b"\1"), "cells_excitatory.u8"),
        (lambda f: (f / "manifest.json").write_text("{"), "manifest.json"),
        (lambda f: (f / "manifest.json").write_text('{"rate_hz": 1000}'), "missing keys"),
    ],
)
def test_folder_errors_name_the_file(nwbmod, run, tmp_path, damage, needle):
    folder = write_run_dir(tmp_path / "out", run)
    damage(folder)
    with pytest.raises(ValueError, match=needle):
        nwbmod.write_nwb_from_dir(folder, tmp_path / "x.nwb")
    assert not (tmp_path / "x.nwb").exists()


def test_folder_bad_value_names_folder_and_argument(nwbmod, run, tmp_path):
    run["spikes_neuron"] = run["spikes_neuron"].copy()
    run["spikes_neuron"][3] = 10_000
    folder = write_run_dir(tmp_path / "out", run)
    with pytest.raises(ValueError, match=r"out: spikes_neuron: index 10000 at position 3"):
        nwbmod.write_nwb_from_dir(folder, tmp_path / "x.nwb")


# ---------------------------------------------------------------------------------------------
# input errors, atomic writes


def _set(path, value):
    def f(run):
        d = run
        for k in path[:-1]:
            d = d[k]
        d[path[-1]] = value(d[path[-1]]) if callable(value) else value

    return f


BAD_INPUTS = [
    (_set(["pads"], lambda p: p[:, :59]), r"pads: shape \(2000, 59\) does not match the 60 electrodes"),
    (_set(["pads"], lambda p: p[0]), "pads: must be two-dimensional"),
    (_set(["pads"], lambda p: p.astype(np.int16)), "pads: must be floating point"),
    (_set(["electrodes", "x_um"], lambda x: x[:-1]), "electrodes: columns differ in length"),
    (_set(["electrodes", "reference"], "99"), r"electrodes\['reference'\]: '99' is not one of"),
    (_set(["electrodes", "name"], lambda n: n[1:2] + n[1:]), r"electrodes\['name'\]: names must be unique"),
    (
        _set(["spikes_neuron"], lambda n: np.where(np.arange(n.size) == 5, 500, n)),
        "spikes_neuron: index 500 at position 5 is out of range of the 500 cells",
    ),
    (_set(["spikes_neuron"], lambda n: n[:-1]), "spikes_t_ms and spikes_neuron differ in length"),
    (
        _set(["spikes_t_ms"], lambda t: np.where(np.arange(t.size) == 2, -1, t)),
        "spikes_t_ms: negative time at index 2",
    ),
    (_set(["spikes_t_ms"], lambda t: t.astype(float)), "spikes_t_ms: must be integers"),
    (_set(["cells", "excitatory"], lambda e: e[:-1]), "cells: columns differ in length"),
    (_set(["stimulation", "stop_s"], [0.9]), "stimulation: columns differ in length"),
    (_set(["stimulation", "start_s"], [-0.5, 1.2]), r"stimulation\['start_s'\]: must not be negative"),
    (_set(["stimulation", "electrode"], ["21", "11"]), r"stimulation\['electrode'\]\[1\]: '11' is not"),
    (_set(["stimulation", "stop_s"], [0.4, 1.6]), "stimulation: stop_s before start_s at row 0"),
    (_set(["drugs", "wash_in_s"], [-1.0]), r"drugs\['wash_in_s'\]: must not be negative"),
    (_set(["drugs", "unit"], []), "drugs: columns differ in length"),
    (_set(["rate_hz"], 0.0), "rate_hz: must be positive"),
    (_set(["pads_t0_ms"], -1), "pads_t0_ms: must not be negative"),
    (_set(["seed"], -3), "seed: must be a non-negative integer"),
    (_set(["scene_toml"], None), "scene_toml: must be a string"),
    (
        _set(["session_start_time"], lambda d: d.replace(tzinfo=None)),
        "session_start_time: must carry a time zone",
    ),
]


@pytest.mark.parametrize("damage, message", BAD_INPUTS, ids=[m.split(":")[0] for _, m in BAD_INPUTS])
def test_bad_inputs_raise_value_error_naming_the_argument(nwbmod, run, tmp_path, damage, message):
    run = copy.deepcopy(run)
    damage(run)
    with pytest.raises(ValueError, match=message):
        nwbmod.write_nwb(tmp_path / "bad.nwb", **run)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("exc", [RuntimeError("disk on fire"), KeyboardInterrupt()])
def test_temporary_file_removed_on_error(nwbmod, run, tmp_path, monkeypatch, exc):
    import pynwb

    seen = []

    def boom(self, *a, **k):
        seen.append(sorted(os.listdir(tmp_path)))
        raise exc

    monkeypatch.setattr(pynwb.NWBHDF5IO, "write", boom)
    with pytest.raises(type(exc)):
        nwbmod.write_nwb(tmp_path / "run.nwb", **run)
    assert seen == [[f".tmp{os.getpid()}.run.nwb"]]
    assert os.listdir(tmp_path) == []


def test_existing_file_refused_unless_overwrite(nwbmod, run, tmp_path):
    target = tmp_path / "run.nwb"
    target.write_bytes(b"keep me")
    with pytest.raises(FileExistsError, match="run.nwb"):
        nwbmod.write_nwb(target, **run)
    assert target.read_bytes() == b"keep me"
    assert os.listdir(tmp_path) == ["run.nwb"]
    nwbmod.write_nwb(target, overwrite=True, **run)
    assert nwbmod.read_nwb(target)["seed"] == run["seed"]
    assert os.listdir(tmp_path) == ["run.nwb"]


def test_missing_pynwb_raises_missing_packages(nwbmod, run, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pynwb", None)
    with pytest.raises(nwbmod.MissingPackages, match="pip install pynwb") as e:
        nwbmod.write_nwb(tmp_path / "run.nwb", **run)
    assert isinstance(e.value, ImportError)
    assert e.value.packages == ("pynwb",)
    with pytest.raises(nwbmod.MissingPackages):
        nwbmod.read_nwb(tmp_path / "run.nwb")


# ---------------------------------------------------------------------------------------------
# the command


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(NWB_PY.parents[1])] + env.get("PYTHONPATH", "").split(os.pathsep)
    )
    return env


def test_command_by_file_path(nwbmod, run, tmp_path):
    folder = write_run_dir(tmp_path / "out", run)
    out = tmp_path / "run.nwb"
    cmd = [sys.executable, str(NWB_PY), str(folder), str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True, env=_env(), timeout=120)
    assert p.returncode == 0, p.stderr
    _assert_same_run(nwbmod.read_nwb(out), run, exact_ids=False)
    # again: refused, then replaced with --overwrite
    p = subprocess.run(cmd, capture_output=True, text=True, env=_env(), timeout=120)
    assert p.returncode == 1 and "exists" in p.stderr
    p = subprocess.run(cmd + ["--overwrite"], capture_output=True, text=True, env=_env(), timeout=120)
    assert p.returncode == 0, p.stderr


def test_command_bad_input_exits_1(tmp_path):
    p = subprocess.run(
        [sys.executable, str(NWB_PY), str(tmp_path / "nothing"), str(tmp_path / "x.nwb")],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=120,
    )
    assert p.returncode == 1
    assert "manifest.json" in p.stderr


def test_command_without_pynwb_exits_2(run, tmp_path):
    folder = write_run_dir(tmp_path / "out", run)
    # Runs nwb.py as __main__ with the import of pynwb blocked.
    code = textwrap.dedent(
        f"""
        import runpy, sys
        sys.modules["pynwb"] = None
        sys.argv = ["nwb.py", {str(folder)!r}, {str(tmp_path / "x.nwb")!r}]
        runpy.run_path({str(NWB_PY)!r}, run_name="__main__")
        """
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_env(), timeout=120)
    assert p.returncode == 2, p.stderr
    assert "pip install pynwb" in p.stderr
    assert not (tmp_path / "x.nwb").exists()


def test_command_as_module(nwbmod, run, tmp_path):
    """``python -m culturesim.nwb``, from the installed package (its extension built)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    folder = write_run_dir(tmp_path / "out", run)
    out = tmp_path / "run.nwb"
    p = subprocess.run(
        [sys.executable, "-m", "culturesim.nwb", str(folder), str(out)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    assert nwbmod.read_nwb(out)["seed"] == run["seed"]
