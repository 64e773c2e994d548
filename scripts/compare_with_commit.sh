#!/usr/bin/env bash
# Reproduce the paper's three experiments (contact and rigid plant) on commit REV and on the
# working tree, and compare the result files bit for bit (scripts/compare_results.py).
#   scripts/compare_with_commit.sh REV [WORKDIR]
# Exits 0 only when every result file is identical. Takes about 3 minutes on 2 cores.
set -euo pipefail
rev=${1:?usage: scripts/compare_with_commit.sh REV [WORKDIR]}
root=$(cd "$(dirname "$0")/.." && pwd)
work=${2:-$(mktemp -d)}
mkdir -p "$work/base"
git -C "$root" archive "$rev" src | tar -x -C "$work/base"
for plant in contact rigid; do
    echo "== $rev, $plant plant" >&2
    PYTHONPATH="$work/base/src" python3 -m microhands reproduce all --plant "$plant" \
        --out "$work/base_$plant" >/dev/null
    echo "== working tree, $plant plant" >&2
    PYTHONPATH="$root/src" python3 -m microhands reproduce all --plant "$plant" \
        --out "$work/new_$plant" >/dev/null
done
status=0
for plant in contact rigid; do
    python3 "$root/scripts/compare_results.py" "$work/base_$plant" "$work/new_$plant" || status=1
done
exit $status
