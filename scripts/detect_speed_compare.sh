#!/usr/bin/env bash
# Detection speed and accuracy of this tree against an earlier commit, on the
# same machine, the two runs interleaved so that both see the same load.
# The examples detect_speed.rs and detect_accuracy.rs of this tree are built
# against the earlier commit's library (in a git worktree under target/).
#
#   scripts/detect_speed_compare.sh BASE_COMMIT [ROUNDS]
#
# e.g. BASE_COMMIT = 04b9553 (the detector before the f32 refinement).
set -euo pipefail
base="${1:?usage: detect_speed_compare.sh BASE_COMMIT [ROUNDS]}"
rounds="${2:-3}"
wt="target/base-$base"
if [ ! -d "$wt" ]; then
    git worktree add --detach "$wt" "$base"
fi
cp examples/detect_speed.rs examples/detect_accuracy.rs "$wt/examples/"
(cd "$wt" && CARGO_TARGET_DIR="$PWD/../base-target" cargo build --release --quiet \
    --example detect_speed --example detect_accuracy)
cargo build --release --quiet --example detect_speed --example detect_accuracy
old="target/base-target/release/examples"
new="target/release/examples"
for discs in 150 600; do
    for ((k = 0; k < rounds; k++)); do
        echo "before ($base): $("$old/detect_speed" "$discs" 21 | tr '\n' ' ')"
        echo "after:          $("$new/detect_speed" "$discs" 21 | tr '\n' ' ')"
    done
done
echo "accuracy before ($base):"
"$old/detect_accuracy" 20
echo "accuracy after:"
"$new/detect_accuracy" 20
