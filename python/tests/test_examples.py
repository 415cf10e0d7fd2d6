"""The examples in examples/ run, exit 0 and print what they claim (each as a subprocess, from
another folder than the repository root, with short options)."""

import importlib.util
import math
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run_example(name, *args, cwd):
    p = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        check=False,
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, f"{name} {' '.join(args)} exited {p.returncode}:\n{p.stderr}"
    return p


def test_figure3_turns_left_then_right_on_most_seeds(tmp_path):
    plot = tmp_path / "fig3.png"
    ran = run_example("figure3.py", "--seeds", "3", "--plot", str(plot), cwd=tmp_path)
    out = ran.stdout
    rows = re.findall(
        r"^\s*(\d+)\s+(\d+)\s+([+-]\d+)\s+([+-]\d+)\s+([+-]\d+)\s+(yes|no)$", out, re.MULTILINE
    )
    assert [int(r[0]) for r in rows] == [1, 2, 3], out
    left = [int(r[2]) for r in rows]
    right = [int(r[3]) for r in rows]
    # The book's criterion (validation/figure3.md): -50 or less over the left epoch, +50 or more
    # over the right one. It holds on 19 of 20 seeds; ask it of 2 of these 3.
    held = sum(lt <= -50 and rt >= 50 for lt, rt in zip(left, right))
    assert held >= 2, out
    assert f"reproduced on {held} of 3 seeds" in out
    assert [r[5] == "yes" for r in rows] == [lt <= -50 and rt >= 50 for lt, rt in zip(left, right)]
    if importlib.util.find_spec("matplotlib") is not None:
        assert plot.stat().st_size > 0 and f"wrote {plot}" in out
    else:  # the figure is optional: the table still comes, and a note says why no figure
        assert not plot.exists()
        assert "--plot needs matplotlib" in ran.stderr


def _pulses(out):
    m = re.search(r"^pulses sent: (\d+)", out, re.MULTILINE)
    assert m, out
    return int(m.group(1))


def _loop_stats(out):
    m = re.search(r"^loop_stats: (.*)$", out, re.MULTILINE)
    assert m, out
    return {k: float(v) for k, v in (kv.rsplit(" ", 1) for kv in m.group(1).split(", "))}


def test_closed_loop_stimulates_and_counts_its_ticks(tmp_path):
    out = run_example(
        "closed_loop.py", "--fast", "--duration-ms", "5000", "--tick-ms", "7", cwd=tmp_path
    ).stdout
    # The detector fires only after its 3 s noise window; in the 2 s after it both halves fire
    # (about 1 detection per pad per s), so the controller must have sent something.
    assert _pulses(out) >= 1, out
    stats = _loop_stats(out)
    assert stats["ticks"] == math.ceil(5000 / 7)
    assert stats["missed"] == 0 and stats["max_lag_ms"] == 0  # not paced: no lag by definition
    first = re.search(r"the first at (\d+) ms", out)
    assert first and int(first.group(1)) > 3000, out  # nothing is detected before 3 s


def test_closed_loop_paced_in_real_time_sends_the_same_pulses(tmp_path):
    fast = run_example("closed_loop.py", "--fast", "--duration-ms", "3500", cwd=tmp_path).stdout
    t0 = time.monotonic()
    paced = run_example("closed_loop.py", "--duration-ms", "3500", cwd=tmp_path).stdout
    wall = time.monotonic() - t0
    # Pacing delays when each tick is delivered, never what the culture does in it.
    assert wall >= 3.5
    assert _pulses(paced) == _pulses(fast) >= 1
    assert _loop_stats(paced)["ticks"] == 350
    assert "paced in real time" in paced


def test_drug_bursting_counts_bursts_as_the_library_does(tmp_path):
    out = run_example("drug_bursting.py", "--seconds", "30", cwd=tmp_path).stdout
    assert "bicuculline 10 µM blocks GABA_A receptors" in out
    assert "to 17% of it" in out  # 1 / (1 + 10 / 2)
    ours = re.search(r"^network bursts \(numpy\)\s+(\d+)\s+(\d+)$", out, re.MULTILINE)
    lib = re.search(r"^network bursts \(library\)\s+(\d+)\s+(\d+)$", out, re.MULTILINE)
    assert ours and lib, out
    # The same rule, non-causal here and causal in the library: they may differ by a burst at
    # a window's edge, not more.
    for a, b in zip(ours.groups(), lib.groups()):
        assert abs(int(a) - int(b)) <= 1, out
    rates = re.search(r"^mean rate per neuron \(Hz\)\s+([\d.]+)\s+([\d.]+)$", out, re.MULTILINE)
    assert rates and float(rates.group(1)) > 0 and float(rates.group(2)) > 0, out
    assert "too few bursts" in out  # 30 s is said to be too short


@pytest.mark.parametrize("name", ["figure3.py", "closed_loop.py", "drug_bursting.py"])
def test_examples_have_help(name, tmp_path):
    out = run_example(name, "--help", cwd=tmp_path).stdout
    assert out.startswith("usage:")
