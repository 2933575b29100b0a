#!/usr/bin/env bash
# Sets the committed results (docs/results/, ~90 MB of runs and checkpoints) aside for a device
# call and puts them back after it. The device tool sends the working tree (tracked and
# untracked-not-ignored files) and refuses more than 64 MiB in all; the GPU check needs none of
# the results. Nothing is committed or lost: `out` removes the folder from the index and moves
# it beside the repository, `back` moves it home and restores the index.
#
#   scripts/results_aside.sh out     # before the device call
#   scripts/results_aside.sh back    # after it, before any commit
#
# MAPS_RESULTS_ASIDE: where the folder waits (default: ../maps-results-aside beside the repo).
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
aside="${MAPS_RESULTS_ASIDE:-$(dirname "$repo")/maps-results-aside}"
results=docs/results
cd "$repo"

say() { echo "results_aside.sh: $*" >&2; }
travelling_kib() {
  git ls-files -co --exclude-standard -z | du -cb --files0-from=- 2>/dev/null | tail -1 | cut -f1 |
    awk '{print int($1 / 1024)}'
}

case "${1:-}" in
  out)
    if [[ -e "$aside" ]]; then
      say "error: $aside exists (results set aside before and not put back?); run \`$0 back\` first, or move it away"
      exit 2
    fi
    if [[ ! -d "$results" ]]; then
      say "error: $results is not here; nothing to set aside"
      exit 2
    fi
    if [[ -n "$(git status --porcelain -- "$results")" ]]; then
      say "error: $results has uncommitted changes; commit them first (the index of $results is rebuilt from HEAD by \`back\`)"
      git status --short -- "$results" | head -5 >&2
      exit 2
    fi
    git rm -r -q --cached -- "$results"
    mv "$results" "$aside"
    say "moved $results to $aside; the working tree that travels is now $(travelling_kib) KiB"
    say "after the device call: $0 back"
    ;;
  back)
    if [[ ! -d "$aside" ]]; then
      say "error: $aside is not there; nothing to put back"
      exit 2
    fi
    if [[ -e "$results" ]]; then
      say "error: $results exists again; move it away (or merge by hand) before putting $aside back"
      exit 2
    fi
    mv "$aside" "$results"
    git reset -q -- "$results"
    if [[ -n "$(git status --porcelain -- "$results")" ]]; then
      say "error: $results differs from HEAD after putting it back:"
      git status --short -- "$results" | head -5 >&2
      exit 1
    fi
    say "$results is back, as committed ($(travelling_kib) KiB travel)"
    ;;
  *)
    say "usage: $0 out|back"
    exit 2
    ;;
esac
