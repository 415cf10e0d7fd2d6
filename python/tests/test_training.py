"""Training protocols from Python: a scene with [training] stepped by Simulation gives the
CLI's per-cycle numbers; bad [training] keys are refused by name; save_culture writes the
learned weights, and a culture loaded from it runs on from them (as `--save-culture` and
`--culture` do)."""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import culturesim as cs

ROOT = Path(__file__).resolve().parents[2]
CONTINGENT = ROOT / "scenes" / "training_contingent.toml"
# A short protocol: 5 baseline stimuli, 3 cycles of at most 25 stimuli, 5 s rests.
SHORT = [
    "training.start_s=4",
    "training.baseline_stimuli=5",
    "training.cycles=3",
    "training.max_stimuli=25",
    "training.rest_s=5",
]


def cli_binary():
    exe = os.environ.get("CULTURESIM_BIN") or str(ROOT / "target" / "release" / "culturesim")
    if not Path(exe).exists():
        pytest.fail(f"no culturesim binary at {exe}: run `cargo build --release` first")
    return exe


def test_training_from_python_equals_the_cli(tmp_path):
    scene = cs.load_scene(CONTINGENT, set=SHORT, seed=2)
    sim = cs.Simulation(scene, engine="cpu", history=False)
    assert sim.training_done() is False
    got = sim.train(chunk_ms=777)
    assert sim.training_done() is True
    assert got["protocol"] == "contingent" and got["complete"]
    assert len(got["cycles"]) == 3
    for c in got["cycles"]:
        assert 1 <= c["stimuli"] <= 25
        assert c["response_ratio"] == pytest.approx(c["responses"] / c["stimuli"])
        assert c["reached"] == (c["stimuli_to_criterion"] is not None)
    assert sim.summary()["training"] == got

    summary = tmp_path / "summary.json"
    args = [cli_binary(), "run", str(CONTINGENT), "--engine", "cpu", "--seed", "2"]
    for s in SHORT:
        args += ["--set", s]
    subprocess.run([*args, "--summary", str(summary)], check=True, capture_output=True)
    assert json.loads(summary.read_text())["training"] == got


def test_no_training_section_without_the_table():
    sim = cs.Simulation(cs.load_scene(ROOT / "scenes" / "paper_left_right.toml"), engine="cpu")
    assert sim.training() is None and sim.training_done() is None
    assert sim.train() is None
    assert "training" not in sim.summary()


@pytest.mark.parametrize(
    "sets, key",
    [
        (["training.rate_hz=0"], "training.rate_hz"),
        (["training.window_end_ms=30"], "training.window_end_ms"),
        (["training.probe=[\"99\"]"], "training.probe"),
        (["training.protocol=\"yoked\""], "training.yoked_stimuli"),
        (["training.unknown=1"], "unknown"),
    ],
)
def test_bad_training_keys_are_named(sets, key):
    with pytest.raises(cs.SceneError) as e:
        cs.load_scene(CONTINGENT, set=sets)
    assert key in str(e.value)


def test_save_culture_resumes_with_learned_weights(tmp_path):
    scene = cs.load_scene(CONTINGENT, set=SHORT + ["training.cycles=1"], seed=4)
    built = cs.build(scene)
    sim = cs.Simulation(scene, culture=built, engine="cpu", history=False)
    sim.train()
    path = tmp_path / "trained.culture"
    sim.save_culture(str(path))
    trained = cs.Culture.load(str(path))
    before = built.synapses["weight"]
    after = trained.synapses["weight"]
    assert after.shape == before.shape
    assert np.count_nonzero(after != before) > 0, "STDP changed no weight"

    # The CLI's --save-culture writes the same weights for the same run.
    cli = tmp_path / "cli.culture"
    args = [cli_binary(), "run", str(CONTINGENT), "--engine", "cpu", "--seed", "4"]
    for s in SHORT + ["training.cycles=1"]:
        args += ["--set", s]
    subprocess.run([*args, "--save-culture", str(cli)], check=True, capture_output=True)
    assert np.array_equal(cs.Culture.load(str(cli)).synapses["weight"], after)

    # Resumed from the file, the culture starts from the learned weights (not the built ones).
    again = cs.Simulation(scene, culture=trained, engine="cpu", history=False)
    again.run(1)
    resumed = tmp_path / "resumed.culture"
    again.save_culture(str(resumed))
    w = cs.Culture.load(str(resumed)).synapses["weight"]
    assert np.abs(w - after).max() < np.abs(w - before).max()
    assert np.allclose(w, after, atol=1e-3)
