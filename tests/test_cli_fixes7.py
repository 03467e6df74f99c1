"""Defects from a seventh user trial: a clip rendered with no boundary that `ease score` refused as its truth,
annotation rows with more fields than the header, Windows paths in annotations, and counts said in the plural."""

import json

from conftest import run_main

TINY = ["--encoder", "tiny"]


def test_a_rendered_clip_with_no_boundary_is_truth_ease_score_reads(tmp_path, monkeypatch, capsys):
    clip = tmp_path / "clip.mp4"
    code, _, err = run_main(monkeypatch, capsys, "sim", "render", "Room", "--seed", "5", "--steps", "60", "-o", str(clip),
                            "--size", "96", "-q")
    assert code == 0, err
    rows = (tmp_path / "clip.gt.csv").read_text().splitlines()
    assert rows == ["video,frame,kind", "clip.mp4,0,start"], rows  # the target does not change in these 60 frames
    pred = tmp_path / "p.csv"
    pred.write_text("video,frame\nclip.mp4,0\n")  # nothing found: a video named with frame 0
    code, out, err = run_main(monkeypatch, capsys, "score", str(pred), "--gt", str(tmp_path / "clip.gt.csv"), "--json")
    assert code == 0, err
    video = json.loads(out)["videos"][0]
    assert video["true"] == 0 and video["strict_f1"] == 1.0, video  # nothing to find, nothing found wrongly


def test_a_row_with_more_fields_than_the_header_is_refused_naming_its_line(tmp_path, monkeypatch, capsys):
    pred = tmp_path / "p.csv"
    pred.write_text("video,time\na.mp4,2.0\n")
    gt = tmp_path / "gt.csv"
    gt.write_text("video,time\na.mp4,1.0\na.mp4,2,500\n")  # a decimal comma: 2,5 s read as 2 s before
    code, _, err = run_main(monkeypatch, capsys, "score", str(pred), "--gt", str(gt))
    assert code == 2 and "gt.csv: line 3: 3 fields where the header names 2 (a decimal comma" in err, err
    assert len(err.strip().splitlines()) == 1
    gt.write_text("video,time\na.mp4,2.0,\n")  # an empty trailing field (a spreadsheet's export) is no value
    code, _, err = run_main(monkeypatch, capsys, "score", str(pred), "--gt", str(gt))
    assert code == 0, err


def test_windows_paths_in_an_annotation_match_by_file_name(tmp_path, monkeypatch, capsys):
    pred = tmp_path / "p.csv"
    pred.write_text("video,frame\na.mp4,25\na.mp4,50\n")
    gt = tmp_path / "gt.csv"
    gt.write_bytes(b"video,frame\r\nC:\\videos\\a.mp4,25\r\nC:\\videos\\a.mp4,50\r\n")
    code, out, err = run_main(monkeypatch, capsys, "score", str(pred), "--gt", str(gt), "--json")
    assert code == 0, err
    video = json.loads(out)["videos"][0]
    assert video["video"] == "a.mp4" and video["true"] == 2 and video["strict_f1"] == 1.0, video


def test_one_clip_is_said_in_the_singular(clip, tmp_path, monkeypatch, capsys):
    path, _ = clip
    code, out, err = run_main(monkeypatch, capsys, "split", str(path), "-o", str(tmp_path / "sp"), "--min-length", "100000", *TINY)
    assert code == 0, err
    assert f"1 clip in {tmp_path / 'sp'}/" in out.replace("\n", ""), out
