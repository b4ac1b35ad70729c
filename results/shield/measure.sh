#!/usr/bin/env bash
# The safety-shield baseline (issue 12) over the committed FRARL policies, both worlds.
# Usage: results/shield/measure.sh ba|acc   (run from the repository root; one system per call,
# so the two systems can run as two processes). Copies each run's config.yaml, status.json and
# model.zip to results/shield/runs/ (results/study/runs is never written), then runs
# `frarl falsify --shield` (3 runs, budget 1000, spaces train and rich) and
# `frarl evaluate --shield` (test and random) in the hold and reverse worlds.
set -euo pipefail
system="$1"
frarl="${FRARL:-.venv/bin/frarl}"
for seed in 0 1 2 3 4 5; do
  src="results/study/runs/${system}_frarl/seed_${seed}"
  run="results/shield/runs/${system}_frarl/seed_${seed}"
  mkdir -p "$run"
  for f in config.yaml status.json model.zip; do
    [ -e "$run/$f" ] || cp "$src/$f" "$run/$f"
  done
  for world in hold reverse; do
    for space in train rich; do
      out="$run/falsification_${space}_${world}_shield"
      [ -e "$out/summary.json" ] && continue
      "$frarl" falsify "$run" --runs 3 --budget 1000 --space "$space" --standstill "$world" \
        --shield --out "$out" || [ $? -eq 1 ]  # exit 1: a counterexample was found
    done
    for set in test random; do
      "$frarl" evaluate "$run" --scenarios "$set" --standstill "$world" --shield
    done
  done
done
