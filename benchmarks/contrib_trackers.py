"""The OpenCV contrib trackers (KCF, CSRT, MOSSE, TLD) + PID, measured in their own virtual environment.

    python benchmarks/contrib_trackers.py [--trackers kcf,csrt,mosse,tld] [--envs Room,City,UrbanCity]
                                          [--episodes 20] [--seed 10000] [--venv benchmarks/out/contrib-venv]

These trackers live only in ``opencv-contrib-python-headless``, and that wheel must never share
an environment with ``opencv-python-headless`` (both install the same ``cv2`` package; the
second overwrites files of the first, and uninstalling either breaks the other).  So this
script makes a virtual environment of its own: the project's dependencies without
``opencv-python-headless``, then ``opencv-contrib-python-headless`` (the same major version),
then the project itself with ``--no-deps``.  It checks that the environment holds the contrib
wheel only, and runs ``ease track eval`` there (test seeds from 10000, as docs/tracking.md).

The environment is kept for the next run (``--fresh`` rebuilds it).  Results: a table on
stdout and ``benchmarks/out/contrib_trackers.json``.  Costs a download of the wheels on the
first run; nothing is downloaded at run time after that.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "benchmarks" / "out"
PLAIN, CONTRIB = "opencv-python-headless", "opencv-contrib-python-headless"


def run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    print("+", " ".join(cmd), file=sys.stderr, flush=True)
    return subprocess.run(cmd, check=True, **kw)


def requirements() -> tuple[list[str], str]:
    """The project's dependencies less OpenCV, and the contrib requirement with OpenCV's version range."""
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    opencv = [d for d in deps if re.match(rf"{PLAIN}\b", d)]
    if len(opencv) != 1:
        raise SystemExit(f"pyproject.toml: expected one {PLAIN} requirement, found {len(opencv)}")
    rest = [d for d in deps if d not in opencv]
    return rest, CONTRIB + opencv[0][len(PLAIN):].split(";")[0]


def build(venv: Path) -> Path:
    """Create the environment (once) and return its python."""
    python = venv / ("Scripts" if os.name == "nt" else "bin") / "python"
    if python.is_file():
        return python
    run([sys.executable, "-m", "venv", str(venv)])
    pip = [str(python), "-m", "pip", "install", "-q"]
    rest, contrib = requirements()
    # the CPU build of torch first where the README's install line gives one, so the range is met
    torch_pin = os.environ.get("EASE_TORCH", "torch==2.13.0")
    try:
        run(pip + [torch_pin])
    except subprocess.CalledProcessError:
        print(f"{torch_pin} not installable here: the project's own torch requirement decides", file=sys.stderr)
    run(pip + rest + [contrib])
    run(pip + ["--no-deps", "-e", str(ROOT)])
    return python


def check(python: Path) -> str:
    """The contrib wheel is there, the plain one is not, and cv2 has the contrib trackers."""
    listed = subprocess.run([str(python), "-m", "pip", "list", "--format=json"], check=True, capture_output=True, text=True)
    names = {p["name"].lower(): p["version"] for p in json.loads(listed.stdout)}
    if PLAIN in names:
        raise SystemExit(f"{python}: {PLAIN} is installed beside {CONTRIB}; rebuild with --fresh")
    if CONTRIB not in names:
        raise SystemExit(f"{python}: {CONTRIB} is missing; rebuild with --fresh")
    probe = "import cv2; [getattr(cv2, n) for n in ('TrackerKCF_create', 'TrackerCSRT_create')]; print(cv2.__version__)"
    version = subprocess.run([str(python), "-c", probe], check=True, capture_output=True, text=True).stdout.strip()
    return f"{CONTRIB} {names[CONTRIB]} (cv2 {version})"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trackers", default="kcf,csrt,mosse,tld")
    ap.add_argument("--envs", default="Room,City,UrbanCity")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=10000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--venv", type=Path, default=OUT / "contrib-venv")
    ap.add_argument("--fresh", action="store_true", help="rebuild the virtual environment")
    args = ap.parse_args()
    if args.fresh and args.venv.exists():
        shutil.rmtree(args.venv)
    python = build(args.venv)
    opencv = check(python)
    print(f"{platform.processor() or platform.machine()}; {opencv}", file=sys.stderr)
    cmd = [str(python), "-m", "ease_cli", "track", "eval", "--policy", args.trackers, "--envs", args.envs,
           "--episodes", str(args.episodes), "--seed", str(args.seed), "--no-events", "--json", "--quiet",
           "--threads", str(args.threads)]
    out = run(cmd, capture_output=True, text=True, cwd=ROOT).stdout
    rows = [json.loads(line) for line in out.splitlines() if line.strip()]
    print(f"{'policy':8s} {'env':13s} {'AR':>14s} {'AL':>12s} {'success':>8s}")
    for r in rows:
        print(f"{r['policy']:8s} {r['env'].removeprefix('ease/').removesuffix('-v0'):13s} {r['reward_mean']:7.1f} ± {r['reward_std']:5.1f} "
              f"{r['length_mean']:5.0f} ± {r['length_std']:4.0f} {r['success_rate']:8.0%}")
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "contrib_trackers.json").write_text(json.dumps({"opencv": opencv, "args": vars(args) | {"venv": str(args.venv)},
                                                          "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
