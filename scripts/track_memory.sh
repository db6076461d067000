#!/usr/bin/env bash
# Peak memory of `gdamp track` against the number of frames (issue 4: "10,000
# frames of 1 MPx run in well under 1 GB"). Synthesises N frames of
# 1000 x 1000 px (examples/synth_frames.rs, about 0.65 MB of PNG each), then
# tracks the first 500, 2,000 and all N of them under `/usr/bin/time -v` and
# prints the peak resident set size of each run.
#
#   scripts/track_memory.sh [N] [WORKDIR]     (default N = 10000, WORKDIR = /tmp/gdamp_mem)
#
# Needs GNU time (`apt-get install time`) and about N x 0.65 MB of disk.
#
# Measured 2026-12-12 (2 shared cores, load average about 10; 120 beads per
# frame, box finder on): peak RSS 18.7 MiB for 500 frames, 19.3 MiB for
# 2,000 and 21.3 MiB for 10,000 (6.3 GB of PNG, 1.2 million detections,
# 9 min wall): flat in the number of frames. Frames are decoded and measured
# 64 at a time and the linker keeps only live tracks.
set -euo pipefail
n="${1:-10000}"
work="${2:-/tmp/gdamp_mem}"
cargo build --release --quiet --bin gdamp --example synth_frames
bin=target/release/gdamp
frames="$work/f$n"
if [ ! -s "$frames/camera.toml" ]; then
    target/release/examples/synth_frames "$frames" "$n"
fi
for m in 500 2000 "$n"; do
    [ "$m" -le "$n" ] || continue
    sub="$work/sub$m"
    if [ "$m" != "$n" ]; then
        # the first m frames, as links, with the same camera.toml
        rm -rf "$sub"
        mkdir -p "$sub"
        cp "$frames/camera.toml" "$sub/"
        for ((k = 0; k < m; k++)); do
            f=$(printf "%06d.png" "$k")
            ln -s "$frames/$f" "$sub/$f"
        done
    else
        sub="$frames"
    fi
    /usr/bin/time -v "$bin" track "$sub" --out "$work/out$m" --json \
        >"$work/track$m.json" 2>"$work/time$m.txt"
    rss_kb=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$work/time$m.txt")
    wall=$(awk -F': ' '/Elapsed \(wall clock\)/ {print $2}' "$work/time$m.txt")
    dets=$(wc -l <"$work/out$m/detections.csv")
    echo "frames $m: peak RSS $((rss_kb / 1024)) MiB, wall $wall, detections.csv $((dets - 1)) rows; summary: $(cat "$work/track$m.json")"
done
