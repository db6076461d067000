#!/usr/bin/env bash
# Detection speed and accuracy of this tree against an earlier commit, on the
# same machine, the two runs interleaved so that both see the same load.
# The examples detect_speed.rs and detect_accuracy.rs of this tree are built
# against the earlier commit's library (in a git worktree under target/); the
# stage timings of detect_speed.rs, which need this tree's library, are cut out.
#
#   scripts/detect_speed_compare.sh BASE_COMMIT [ROUNDS] [MODE]
#
# e.g. BASE_COMMIT = 722ae6c (the detector before the fused coarse stage).
set -euo pipefail
base="${1:?usage: detect_speed_compare.sh BASE_COMMIT [ROUNDS] [MODE]}"
rounds="${2:-3}"
mode="${3:-full}"
top="$PWD"
wt="target/base-$base"
if [ ! -d "$wt" ]; then
    git worktree add --detach "$wt" "$base"
fi
sed '/BEGIN stages/,/END stages/d' examples/detect_speed.rs >"$wt/examples/detect_speed.rs"
cp examples/detect_accuracy.rs "$wt/examples/"
# the earlier tree builds in its own target directory (one shared with this
# tree would give both the same artifact names), seeded with hard links to
# this tree's dependency builds so that only gdamp itself is compiled
if [ ! -d target/base-target/release ]; then
    mkdir -p target/base-target
    cp -al target/release target/base-target/release
    rm -rf target/base-target/release/incremental target/base-target/release/examples \
        target/base-target/release/deps/*gdamp* target/base-target/release/.fingerprint/gdamp-* \
        target/base-target/release/build/gdamp-*
fi
(cd "$wt" && CARGO_TARGET_DIR="$top/target/base-target" cargo build --release --quiet \
    --example detect_speed --example detect_accuracy)
cargo build --release --quiet --example detect_speed --example detect_accuracy
old="target/base-target/release/examples"
new="target/release/examples"
for discs in 150 600; do
    for ((k = 0; k < rounds; k++)); do
        echo "before ($base): $("$old/detect_speed" "$discs" 21 "$mode" | tr '\n' ' ')"
        echo "after:          $("$new/detect_speed" "$discs" 21 "$mode" | tr '\n' ' ')"
    done
done
if [ "${ACCURACY:-1}" = 1 ]; then
    echo "accuracy before ($base):"
    "$old/detect_accuracy" 20
    echo "accuracy after:"
    "$new/detect_accuracy" 20
fi
