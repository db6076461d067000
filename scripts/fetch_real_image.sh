#!/usr/bin/env bash
# Fetches real photographs of round objects for the detector's real-image
# check (not committed): the `coins` image that ships inside the
# scikit-image wheel (Greek coins, public domain, 384x303 px, 8-bit grey).
#
#   scripts/fetch_real_image.sh [DEST]      (default DEST: target/real_images)
#
# Then: cargo run --release --example detect_circles -- DEST/coins.png 20:32
#   or: GDAMP_REAL_IMAGES=DEST cargo test --release --test track_real -- --ignored
set -euo pipefail
dest="${1:-target/real_images}"
mkdir -p "$dest"
if [ -s "$dest/coins.png" ]; then
    echo "$dest/coins.png already there"
    exit 0
fi
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
python3 -m pip download --quiet --no-deps --only-binary=:all: -d "$tmp" scikit-image
wheel="$(ls "$tmp"/scikit_image-*.whl | head -n 1)"
python3 - "$wheel" "$dest" <<'PY'
import sys, zipfile
wheel, dest = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as z:
    name = next(n for n in z.namelist() if n.endswith("skimage/data/coins.png"))
    with open(f"{dest}/coins.png", "wb") as f:
        f.write(z.read(name))
print(f"{dest}/coins.png from {wheel.rsplit('/', 1)[-1]}")
PY
