#!/bin/sh
# The training experiments of the book's validation chapter (docs/src/validation/training.md),
# over several seeds, each with its controls; the summaries go to $OUT (default
# target/training), the tables to stdout (scripts/training_report.py) and the figures to
# docs/figures/ (examples/training_figure.rs).
# Usage: scripts/training_experiments.sh [shahaf] [jimbo] [figure3] [figures]   (default: all)
# Environment: SEEDS (default "1 2 3 4 5"), BIN (default target/release/culturesim), OUT.
set -eu
bin=${BIN:-target/release/culturesim}
seeds=${SEEDS:-1 2 3 4 5}
out=${OUT:-target/training}
mkdir -p "$out"
what=${*:-shahaf jimbo figure3 figures}
run() { "$bin" run --engine cpu "$@" >/dev/null 2>&1; }

# Shahaf and Marom 2001, shortened: 15 cycles, 2 min rests (not 5), at most 300 stimuli (5 min)
# per cycle. Controls: the same contingent protocol with STDP off (same seed), and yoked: the
# cycle lengths of the next seed's contingent run replayed on this seed's culture (the same
# seed's would replay its own stimulation exactly, and the run with it: a simulation is
# deterministic), its response electrode chosen from its own baseline.
sm="--set training.cycles=15 --set training.rest_s=120 --set training.max_stimuli=300"
case " $what " in *" shahaf "*)
    for s in $seeds; do
        # shellcheck disable=SC2086
        run scenes/training_contingent.toml --seed "$s" $sm --summary "$out/sm_contingent_$s.json"
        # shellcheck disable=SC2086
        run scenes/training_contingent.toml --seed "$s" $sm --set plasticity.stdp.enabled=false \
            --summary "$out/sm_nostdp_$s.json"
        echo "shahaf: seed $s done" >&2
    done
esac
case " $what " in *" shahaf "*|*" yoked "*)
    first=""; prev=""
    for s in $seeds $seeds; do
        if [ -z "$first" ]; then first=$s; elif [ "$s" = "$first" ]; then break; fi
        if [ -n "$prev" ]; then
            lengths=$(python3 scripts/training_report.py lengths "$out/sm_contingent_$s.json")
            # shellcheck disable=SC2086
            run scenes/training_contingent.toml --seed "$prev" $sm --set training.protocol=yoked \
                --set "training.yoked_stimuli=$lengths" --summary "$out/sm_yoked_$prev.json"
            echo "yoked: seed $prev on seed $s's cycle lengths done" >&2
        fi
        prev=$s
    done
    lengths=$(python3 scripts/training_report.py lengths "$out/sm_contingent_$first.json")
    # shellcheck disable=SC2086
    run scenes/training_contingent.toml --seed "$prev" $sm --set training.protocol=yoked \
        --set "training.yoked_stimuli=$lengths" --summary "$out/sm_yoked_$prev.json"
    python3 scripts/training_report.py shahaf "$out"
esac

# Jimbo et al. 1999: the tetanus, and on the same seed no tetanus for the same time, and the
# tetanus with STDP off.
case " $what " in *" jimbo "*)
    for s in $seeds; do
        run scenes/training_tetanus.toml --seed "$s" --summary "$out/jimbo_tetanus_$s.json"
        run scenes/training_tetanus.toml --seed "$s" --set training.tetanus_bursts=0 \
            --set training.rest_s=110 --summary "$out/jimbo_none_$s.json"
        run scenes/training_tetanus.toml --seed "$s" --set plasticity.stdp.enabled=false \
            --summary "$out/jimbo_nostdp_$s.json"
        echo "jimbo: seed $s done" >&2
    done
    python3 scripts/training_report.py jimbo "$out"
esac

# The paper's Figure 3 with STDP on, against the static culture, seed by seed.
case " $what " in *" figure3 "*)
    for s in $seeds; do
        run scenes/paper_left_right.toml --seed "$s" --summary "$out/fig3_static_$s.json"
        run scenes/paper_left_right.toml --seed "$s" --set plasticity.stdp.enabled=true \
            --summary "$out/fig3_stdp_$s.json"
    done
    python3 scripts/training_report.py figure3 "$out"
esac

case " $what " in *" figures "*)
    cargo run --release --quiet --example training_figure -- "$out" docs/figures
esac
