"""Regenerate the bundled demo clip ease_cli/data/example.mp4 and its truth file.

    python examples/make_example.py
"""

from pathlib import Path

from ease_cli.synthetic import make_video, write_truth_csv

data = Path(__file__).resolve().parent.parent / "ease_cli" / "data"
truth = make_video(data / "example.mp4", scenes=(50, 60, 50), freeze=(80, 25), size=(320, 240), fps=25.0, seed=7)
write_truth_csv(truth, data / "example.gt.csv", "example.mp4")
print(truth)
