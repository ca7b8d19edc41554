#!/usr/bin/env bash
# Copy the finished runs of a fig5 experiment (their eval.csv and config.json; with --models also
# the final greedy policy, policy.npz, in the snapshot format; never SB3's model.zip, buffers,
# checkpoints or snapshots) into a folder meant for git, e.g.
#   bash scripts/export_fig5_runs.sh runs/fig5/r1-authors-as-coded docs/results/r1-authors-as-coded
# then rebuild its tables there with  sumo-merge fig5 --summarise-only SPEC --out-dir DEST.
# Copied back into an experiment's out-dir on another machine (cp -r DEST/. runs/fig5/NAME/), the
# exported runs are finished runs: fig5 skips them (without their models too: their eval.csv
# reaches the budget) and trains the rest. With --models `sumo-merge behaviour` can also roll
# their agents out.
set -euo pipefail
models=0
args=()
for arg in "$@"; do
    case $arg in
        --models) models=1 ;;
        -*) echo "export_fig5_runs.sh: unknown option $arg (expected --models)" >&2; exit 2 ;;
        *) args+=("$arg") ;;
    esac
done
[ "${#args[@]}" -eq 2 ] || { echo "usage: export_fig5_runs.sh [--models] SRC DEST" >&2; exit 2; }
src=${args[0]} dest=${args[1]}
for run in "$src"/*/seed_* "$src"/*/*/seed_*; do
    [ -f "$run/model.zip" ] || continue                        # unfinished (or no match): left out
    n_snapshots=0                                              # none with inline evaluation
    [ -d "$run/snapshots" ] && n_snapshots=$(find "$run/snapshots" -name '*.npz' | wc -l)
    n_rows=$(($(wc -l < "$run/eval.csv") - 1))
    [ "$n_rows" -ge "$n_snapshots" ] || { echo "$run: $n_rows rows for $n_snapshots snapshots, left out"; continue; }
    out="$dest/${run#"$src"/}"
    mkdir -p "$out"
    cp "$run/eval.csv" "$run/config.json" "$out/"
    [ "$models" -eq 0 ] || cp "$run/policy.npz" "$out/"
    echo "$out"
done
