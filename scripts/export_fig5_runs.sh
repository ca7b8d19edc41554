#!/usr/bin/env bash
# Copy the finished runs of a fig5 experiment (their eval.csv and config.json, no models, buffers
# or snapshots) into a folder meant for git, e.g.
#   bash scripts/export_fig5_runs.sh runs/fig5/r1-authors-as-coded docs/results/r1-authors-as-coded
# then rebuild its tables there with  sumo-merge fig5 --summarise-only SPEC --out-dir DEST.
set -euo pipefail
src=$1 dest=$2
for run in "$src"/*/seed_*; do
    [ -f "$run/model.zip" ] || continue                        # unfinished: left out
    n_snapshots=0                                              # none with inline evaluation
    [ -d "$run/snapshots" ] && n_snapshots=$(find "$run/snapshots" -name '*.npz' | wc -l)
    n_rows=$(($(wc -l < "$run/eval.csv") - 1))
    [ "$n_rows" -ge "$n_snapshots" ] || { echo "$run: $n_rows rows for $n_snapshots snapshots, left out"; continue; }
    out="$dest/${run#"$src"/}"
    mkdir -p "$out"
    cp "$run/eval.csv" "$run/config.json" "$out/"
    echo "$out"
done
