#!/usr/bin/env bash
# One prepared run on a machine with a GPU (no Rust toolchain needed there): carry the release
# binary built elsewhere (target/release/culturesim) and, where the machine has no Vulkan
# loader, the loader packages unpacked under .gl/ (see the device notes). Writes everything to
# ${OUT:-out}/ : the adapters, a GPU run beside a CPU run of the same scene and seed (their LVM
# files and summaries compared), `culturesim bench` over neuron counts on both engines, and
# `bench --cultures` (GPU batches of 1, 16, 64, 256 paper-size cultures, beside the CPU
# running 16 one after another).
# The timeouts add up to under 9 minutes (one device call may run 10).
set -uo pipefail
out=${OUT:-out}
mkdir -p "$out"
bin=${CULTURESIM:-target/release/culturesim}
if [ -d .gl ]; then
  for f in .gl/*.deb; do dpkg -x "$f" /; done
  ldconfig
fi
{
  date -u +"%Y-%m-%dT%H:%M:%SZ"
  nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>/dev/null || true
  "$bin" devices
} > "$out/devices.txt" 2>&1
"$bin" devices --json > "$out/devices.json" 2>/dev/null

# Same scene and seed on both engines: summaries and pad voltages.
for e in gpu cpu; do
  timeout 30 "$bin" run scenes/paper_left_right.toml --engine "$e" --duration "${RUN_S:-10}" --seed 1 \
    --lvm "$out/run_$e.lvm" --summary "$out/run_$e.json" 2> "$out/run_$e.log"
done
# Headers carry the wall-clock time; compare from the column line on.
if cmp -s <(sed -n '/^X_Value/,$p' "$out/run_gpu.lvm") <(sed -n '/^X_Value/,$p' "$out/run_cpu.lvm"); then
  echo "GPU and CPU pad voltages identical" > "$out/parity.txt"
else
  echo "GPU and CPU pad voltages DIFFER" > "$out/parity.txt"
fi
rm -f "$out"/run_*.lvm
# The summaries' simulated numbers (not the machine's keys) must agree too.
strip='del(.engine, .adapter, .build_seconds, .wall_seconds, .realtime_factor)'
if command -v jq > /dev/null; then
  if cmp -s <(jq -S "$strip" "$out/run_gpu.json") <(jq -S "$strip" "$out/run_cpu.json"); then
    echo "GPU and CPU summaries identical" >> "$out/parity.txt"
  else
    echo "GPU and CPU summaries DIFFER" >> "$out/parity.txt"
  fi
fi

# Many cultures per device: aggregate neuron-steps/s and the real-time factor per culture.
timeout 120 "$bin" bench --engine gpu --cultures "${CULTURES:-1,16,64,256}" --duration 2 --json \
  > "$out/bench_cultures_gpu.json" 2> "$out/bench_cultures_gpu.log"
timeout 40 "$bin" bench --engine cpu --cultures 16 --duration 2 --json \
  > "$out/bench_cultures_cpu.json" 2> "$out/bench_cultures_cpu.log"

# Benchmarks: GPU up to 10 M neurons, CPU up to 1 M.
timeout 240 "$bin" bench --engine gpu --neurons "${GPU_NEURONS:-10000,100000,1000000,10000000}" --duration 2 --json \
  > "$out/bench_gpu.json" 2> "$out/bench_gpu.log"
timeout 70 "$bin" bench --engine cpu --neurons "${CPU_NEURONS:-10000,100000,1000000}" --duration 2 --json \
  > "$out/bench_cpu.json" 2> "$out/bench_cpu.log"
cat "$out"/*.txt "$out"/bench_*.log
