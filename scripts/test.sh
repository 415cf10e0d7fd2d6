#!/usr/bin/env bash
# Every test of the repository: the Rust suite (`cargo test --release`, which also builds the
# `culturesim` binary the Python tests compare against), then the Python package's: built from
# python/ into a virtual environment of its own (target/python-venv) with its test
# dependencies (pytest, pynwb, nwbinspector, spikeinterface, pandas) from the Python registry,
# then pytest over python/tests, the examples included.
set -euo pipefail
cd "$(dirname "$0")/.."

cargo test --release

venv=target/python-venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "./python[test]"
CULTURESIM_BIN="$PWD/target/release/culturesim" "$venv/bin/python" -m pytest python/tests -q
