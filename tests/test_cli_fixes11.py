"""Defects found in the round of 2026-12-25 (an analyst's trial on long footage): each test builds the case."""

import numpy as np

from conftest import run_main

TINY = ("--encoder", "tiny")


def test_features_never_replace_an_index_unasked(clip, tmp_path, monkeypatch, capsys):
    # `ease features other.mp4 -o long.npy` replaced the features of a video since deleted, exit 0
    path, _ = clip
    out = tmp_path / "f.npy"
    assert run_main(monkeypatch, capsys, "features", str(path), "-o", str(out), *TINY, "-q")[0] == 0
    before, rows = out.read_bytes(), len(np.load(out))
    code, _out, err = run_main(monkeypatch, capsys, "features", str(path), "-o", str(out), *TINY, "--fps", "5")
    assert code == 2 and err.strip().splitlines() == [
        f"ease: error: {out} and {tmp_path / 'f.frames.csv'} exist: --overwrite to replace them, or choose another -o"]
    assert out.read_bytes() == before
    assert run_main(monkeypatch, capsys, "features", str(path), "-o", str(out), *TINY, "--fps", "5", "--overwrite", "-q")[0] == 0
    assert 0 < len(np.load(out)) < rows  # replaced, by the features at 5 fps
    code, _out, err = run_main(monkeypatch, capsys, "features", str(path), str(path), "-o", str(tmp_path / "b"), *TINY, "--overwrite")
    assert code == 2 and "--force redoes them" in err


def test_an_interrupted_run_leaves_a_whole_runs_exports_alone(clip, tmp_path, monkeypatch, capsys):
    # a Ctrl-C part-way wrote its partial EDL over the whole run's EDL of the same video
    from ease_cli.cli import perceive

    path, _ = clip
    args = ("segment", str(path), *TINY, "--export", "edl,otio", "--export-dir", str(tmp_path))
    assert run_main(monkeypatch, capsys, *args, "-q")[0] == 0
    whole = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert sorted(whole) == ["clip.edl", "clip.otio"]
    real = perceive.run_video

    def stopped_after_two(*a, on_segment=None, **kw):
        seen = []

        def count(seg):
            on_segment(seg)
            seen.append(seg)
            if len(seen) == 2:
                raise KeyboardInterrupt

        return real(*a, on_segment=count, **kw)

    monkeypatch.setattr(perceive, "run_video", stopped_after_two)
    code, _out, err = run_main(monkeypatch, capsys, *args)
    assert code == 130
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if not p.name.startswith("clip.partial")} == whole
    partial = tmp_path / "clip.partial.edl"
    assert partial.is_file() and str(partial) in err and str(tmp_path / "clip.partial.otio") in err
    def events(p):
        return [ln for ln in p.read_text().splitlines() if ln[:3].isdigit()]

    assert 0 < len(events(partial)) < len(events(tmp_path / "clip.edl"))
