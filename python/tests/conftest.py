"""Fixtures for the NWB writer's tests: the module loaded by file path, synthetic runs."""

import datetime as dt
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

NWB_PY = Path(__file__).resolve().parents[1] / "culturesim" / "nwb.py"


def _load_nwb_module():
    # culturesim/__init__.py imports the compiled extension; nwb.py must not need it, so it is
    # loaded here from its file alone.
    name = "culturesim_nwb_standalone"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, NWB_PY)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def nwbmod():
    return _load_nwb_module()


def mcs_grid(pitch_um=200.0):
    """The 60 electrodes of an MCS 8×8 grid without corners: names "12".."87", (col, row)."""
    names, xs, ys = [], [], []
    for col in range(1, 9):
        for row in range(1, 9):
            if (col, row) in ((1, 1), (1, 8), (8, 1), (8, 8)):
                continue
            names.append(f"{col}{row}")
            xs.append((col - 1) * pitch_um)
            ys.append((row - 1) * pitch_um)
    return names, np.array(xs), np.array(ys)


def make_run(steps=2000, neurons=500, spikes=4000, seed=7, stimulation=True, drugs=True):
    """Keyword arguments of write_nwb for a synthetic run of realistic shape."""
    rng = np.random.default_rng(seed)
    names, xs, ys = mcs_grid()
    pads = (rng.standard_normal((steps, len(names))) * 20e-6).astype(np.float32)
    pads[:, names.index("15")] = 0.0
    # unique (neuron, ms) pairs, in shuffled order: no neuron spikes twice in one millisecond
    flat = rng.choice(neurons * steps, size=spikes, replace=False)
    nid = (flat // steps).astype(np.int32)
    t = (flat % steps).astype(np.int64)
    perm = rng.permutation(spikes)
    stim = {
        "electrode": ["21", "72"],
        "start_s": [0.5, 1.2],
        "stop_s": [0.9, 1.6],
        "amplitude_mv": [30.0, 30.0],
        "pulse_width_ms": [1.0, 1.0],
        "pulse_rate_hz": [10.0, 10.0],
    }
    drug = {
        "drug": ["bicuculline"],
        "concentration": [10.0],
        "unit": ["µM"],
        "start_s": [1.0],
        "wash_in_s": [0.5],
    }
    empty_stim = {k: [] for k in stim}
    empty_drug = {k: [] for k in drug}
    return dict(
        electrodes={"name": names, "x_um": xs, "y_um": ys, "reference": "15", "diameter_um": 30.0},
        pads=pads,
        rate_hz=1000.0,
        pads_t0_ms=0,
        spikes_t_ms=t[perm],
        spikes_neuron=nid[perm],
        cells={
            "x_um": rng.uniform(0, 2500, neurons).astype(np.float32),
            "y_um": rng.uniform(0, 2500, neurons).astype(np.float32),
            "excitatory": rng.random(neurons) < 0.8,
        },
        stimulation=stim if stimulation else empty_stim,
        drugs=drug if drugs else empty_drug,
        scene_toml='description = "test"\n[culture]\nstage = "mature"\n',
        scene_full_toml='description = "test"\n[culture]\nstage = "mature"\nlayout = "uniform"\n',
        seed=seed,
        description="synthetic test run",
        identifier="00000000-0000-4000-8000-000000000007",
        session_start_time=dt.datetime(2026, 1, 2, 3, 4, 5, tzinfo=dt.timezone.utc),
        array_name="MCS 60MEA200/30",
    )


def write_run_dir(folder: Path, run: dict):
    """Write ``run`` as the Rust CLI's folder: manifest.json plus little-endian binary columns."""
    folder.mkdir(parents=True, exist_ok=True)
    el = run["electrodes"]
    manifest = {
        "rate_hz": run["rate_hz"],
        "pads_t0_ms": run["pads_t0_ms"],
        "steps": int(run["pads"].shape[0]),
        "electrodes": {
            "name": list(el["name"]),
            "x_um": [float(v) for v in el["x_um"]],
            "y_um": [float(v) for v in el["y_um"]],
            "reference": el["reference"],
            "diameter_um": el.get("diameter_um"),
        },
        "array_name": run["array_name"],
        "stimulation": {k: list(v) for k, v in run["stimulation"].items()},
        "drugs": {k: list(v) for k, v in run["drugs"].items()},
        "scene_toml": run["scene_toml"],
        "scene_full_toml": run["scene_full_toml"],
        "seed": run["seed"],
        "description": run["description"],
        "neurons": int(len(run["cells"]["x_um"])),
        "spikes": int(len(run["spikes_t_ms"])),
    }
    (folder / "manifest.json").write_text(json.dumps(manifest, ensure_ascii=False), encoding="utf-8")
    run["pads"].astype("<f4").tofile(folder / "pads.f32")
    np.asarray(run["spikes_t_ms"]).astype("<i8").tofile(folder / "spikes_t_ms.i64")
    np.asarray(run["spikes_neuron"]).astype("<i4").tofile(folder / "spikes_neuron.i32")
    np.asarray(run["cells"]["x_um"]).astype("<f4").tofile(folder / "cells_x_um.f32")
    np.asarray(run["cells"]["y_um"]).astype("<f4").tofile(folder / "cells_y_um.f32")
    np.asarray(run["cells"]["excitatory"]).astype("u1").tofile(folder / "cells_excitatory.u8")
    return folder


@pytest.fixture
def run():
    return make_run()
