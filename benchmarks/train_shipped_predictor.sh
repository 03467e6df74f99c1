#!/usr/bin/env bash
# How ease_cli/data/predictor.pt (the initial predictor shipped in the package) was made.
# vtest.avi: 795 frames of pedestrians from Debian's opencv-doc package.
set -euo pipefail
cd "$(dirname "$0")/.."
python benchmarks/fetch.py
ease train benchmarks/data/raw/vtest.avi -o ease_cli/data/predictor.pt --epochs 60 --seed 0
rm -f ease_cli/data/predictor.pt.state ease_cli/data/predictor.loss.csv ease_cli/data/predictor.loss.png
