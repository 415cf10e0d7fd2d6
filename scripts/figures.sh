#!/bin/sh
# Regenerate the README's figures (docs/figures/: Figure 3 panels, the closed-loop tracking,
# the probe scene's evoked responses, the clustered and aggregated cultures' maps and rasters,
# Figure 3 and the bursts of the paper's uniform culture) from the shipped scenes.
# Usage: scripts/figures.sh [path/to/culturesim]   (default: target/release/culturesim)
set -eu
bin=${1:-target/release/culturesim}
out=docs/figures
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$out"
panel() { # name scene [--set ...]
    name=$1; scene=$2; shift 2
    "$bin" run "$scene" --engine cpu --plots "$tmp/$name" --summary "$tmp/$name.json" "$@" >/dev/null
    cp "$tmp/$name/total_motion.png" "$out/$name.png"
    echo "$name: final total motion $(sed -n 's/.*"final_total_motion": *\([-0-9.e]*\).*/\1/p' "$tmp/$name.json")"
}
panel figure3_culture scenes/paper_left_right.toml
cp "$tmp/figure3_culture/activation.png" "$out/activation_culture.png"
panel figure3_no_stimulation scenes/control_no_stimulation.toml
cp "$tmp/figure3_no_stimulation/raster_bursts.png" "$out/raster_bursts_mature.png"
cp "$tmp/figure3_no_stimulation/asdr.png" "$out/asdr_mature.png"
panel uniform_no_stimulation scenes/control_no_stimulation.toml --set culture.layout=uniform
cp "$tmp/uniform_no_stimulation/raster_bursts.png" "$out/raster_bursts_uniform.png"
rm "$out/uniform_no_stimulation.png"
panel figure3_artefact_only scenes/control_artefact_only.toml
panel figure3_artefact_only_unsuppressed scenes/control_artefact_only.toml \
    --set detector.blank_ms=0 --set detector.artefact_subtraction=false
"$bin" loop scenes/closed_loop_tracking.toml --engine cpu --fast --plots "$tmp/loop" \
    --summary "$tmp/loop.json" >/dev/null
cp "$tmp/loop/tracking.png" "$out/tracking_loop.png"
echo "tracking_loop: final tracking error $(sed -n 's/.*"tracking_error_deg": *\([-0-9.e]*\).*/\1/p' "$tmp/loop.json")"
"$bin" run scenes/probe_single_pulses.toml --engine cpu --plots "$tmp/probe" \
    --summary "$tmp/probe.json" >/dev/null
cp "$tmp/probe/psth.png" "$out/psth_probe.png"
cp "$tmp/probe/asdr.png" "$out/asdr_probe.png"
echo "psth_probe, asdr_probe: $(grep -c '"name"' "$tmp/probe.json") electrode responses"
culture() { # name raster-seed: the culture's map (seed 1) and a 120 s raster of its bursts
    name=$1; seed=$2
    "$bin" build "scenes/${name}_culture.toml" --output "$tmp/$name.culture" \
        --map "$out/map_$name.png" >/dev/null
    "$bin" run "scenes/${name}_culture.toml" --engine cpu --seed "$seed" --duration 120 \
        --plots "$tmp/$name" --summary "$tmp/$name.json" >/dev/null
    cp "$tmp/$name/raster_bursts.png" "$out/raster_bursts_$name.png"
    echo "map_$name, raster_bursts_$name: the $name culture (seed 1 map, seed $seed raster)"
}
culture clustered 2
culture aggregated 1
panel figure3_uniform scenes/paper_uniform.toml
