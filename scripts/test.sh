#!/usr/bin/env bash
# Every test of the repository: the Rust suite (`cargo test --release`, which also builds the
# `culturesim` binary the Python tests compare against), then the Python package's (pylsl
# among its test dependencies, as the LSL tests' peer). The package
# is built once, as one abi3 wheel (target/wheels), and installed in two virtual environments:
# target/python-venv (python3, with the test dependencies: pytest, pynwb, nwbinspector,
# spikeinterface, pandas, from the Python registry), where pytest runs over python/tests, the
# examples included; and target/python312-venv (CPython >= 3.12, with cl-sdk==1.0.0 and
# pytest), where python/tests/test_cl_sdk.py runs culturesim behind the Cortical Labs SDK,
# which needs 3.12. Where no CPython >= 3.12 is found that file is skipped, with the reason,
# unless CULTURESIM_REQUIRE_CL=1, which makes it a failure.
#
# The LSL tests need liblsl: pylsl's wheel (from the registry) carries one, so pylsl is
# installed first and CULTURESIM_LIBLSL points at its liblsl for both suites; then
# CULTURESIM_REQUIRE_LSL=1 makes a liblsl that does not load a failure, not a skip.
set -euo pipefail
cd "$(dirname "$0")/.."

venv=target/python-venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
pip=("$venv/bin/python" -m pip --disable-pip-version-check)
"${pip[@]}" install --quiet "pylsl>=1.16,<2"
if [ -z "${CULTURESIM_LIBLSL:-}" ]; then
  CULTURESIM_LIBLSL=$("$venv/bin/python" -c '
import importlib.util, pathlib
lib = pathlib.Path(importlib.util.find_spec("pylsl").submodule_search_locations[0]) / "lib"
print(sorted(lib.glob("liblsl*.so*"))[0])')
  export CULTURESIM_LIBLSL
fi
export CULTURESIM_REQUIRE_LSL=1

cargo test --release

# The wheel, built once for both interpreters (a stale one must not be picked up).
rm -f target/wheels/culturesim-*.whl
"${pip[@]}" wheel --quiet --no-deps ./python -w target/wheels
wheel=$(ls target/wheels/culturesim-*.whl)
"${pip[@]}" uninstall --quiet --yes culturesim >/dev/null 2>&1 || true
"${pip[@]}" install --quiet "${wheel}[test]"
CULTURESIM_BIN="$PWD/target/release/culturesim" "$venv/bin/python" -m pytest python/tests -q

# A CPython >= 3.12 for cl-sdk, the oldest found (3.12, which cl-sdk 1.0 was tested with):
# python3.1x on PATH, else one of pyenv's versions.
at_least_312() { "$1" -c 'import sys; sys.exit(sys.version_info < (3, 12))' >/dev/null 2>&1; }
py312=""
for c in python3.12 python3.13 python3.14; do
  if command -v "$c" >/dev/null 2>&1 && at_least_312 "$c"; then
    py312=$(command -v "$c")
    break
  fi
done
if [ -z "$py312" ] && command -v pyenv >/dev/null 2>&1; then
  for v in $(pyenv versions --bare 2>/dev/null | sort -V); do
    p="$(pyenv root)/versions/$v/bin/python3"
    if [ -x "$p" ] && at_least_312 "$p"; then
      py312=$p
      break
    fi
  done
fi
if [ -z "$py312" ]; then
  msg="python/tests/test_cl_sdk.py: no CPython >= 3.12 found (python3.12 on PATH or a pyenv version), which cl-sdk needs"
  if [ "${CULTURESIM_REQUIRE_CL:-0}" = "1" ]; then
    echo "error: $msg, and CULTURESIM_REQUIRE_CL=1" >&2
    exit 1
  fi
  echo "skipped $msg"
  exit 0
fi
venv312=target/python312-venv
if [ ! -x "$venv312/bin/python" ] || ! at_least_312 "$venv312/bin/python"; then
  rm -rf "$venv312"
  "$py312" -m venv "$venv312"
fi
pip312=("$venv312/bin/python" -m pip --disable-pip-version-check)
"${pip312[@]}" uninstall --quiet --yes culturesim >/dev/null 2>&1 || true
"${pip312[@]}" install --quiet "$wheel" "cl-sdk==1.0.0" "pytest>=7"
CULTURESIM_REQUIRE_CL=1 "$venv312/bin/python" -m pytest python/tests/test_cl_sdk.py -q
