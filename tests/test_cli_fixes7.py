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
    gt.write_text("video,time,\na.mp4,1.0,\na.mp4,2,5\n")  # a header that ends in a comma holds the 5 in a nameless column
    code, _, err = run_main(monkeypatch, capsys, "score", str(pred), "--gt", str(gt))
    assert code == 2 and "gt.csv: line 3: a value under the header's last column, which has no name" in err, err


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


def test_cuts_between_flat_slides_that_share_a_logo_are_shot_changes(tmp_path, monkeypatch, capsys):
    """Flat colours carry few features, and a part that stays (a logo) is not surprised: the user trial's slides
    had their cuts labelled `rise` (or placed a frame early), so `--level coarse` gave one shot.  The colour
    thumbnails of the frames tell a new picture (core.boundaries.pixel_change), with the real encoder."""
    video = slides_with_a_logo(tmp_path, ((40, 60, 200), (60, 180, 70), (190, 120, 40)))
    code, out, err = run_main(monkeypatch, capsys, "segment", str(video), "--json", "--level", "coarse")
    assert code == 0, err
    record = json.loads(out)
    assert [(e["frame"], e["kind"]) for e in record["events"] if e["level"] == "coarse"] == [(40, "cut"), (80, "cut")], record["events"]
    assert record["boundaries"] == [40, 80]


def test_a_sampled_run_finds_the_cut_between_slides_of_one_brightness(tmp_path, monkeypatch, capsys):
    """At --fps the cuts between samples come from every frame's thumbnail change alone.  A grey thumbnail moved by
    14 levels at the cut into the grey slide (under the floor of 20), so the run lost it; the colour one by 54."""
    video = slides_with_a_logo(tmp_path, ((40, 60, 200), (60, 180, 70), (190, 120, 40), (90, 90, 90)))
    code, out, err = run_main(monkeypatch, capsys, "segment", str(video), "--json", "--level", "coarse", "--fps", "5")
    assert code == 0, err
    assert json.loads(out)["boundaries"] == [40, 80, 120]


def slides_with_a_logo(tmp_path, backgrounds):
    """40 frames per background colour, the same logo on each, a disc that moves and then stops."""
    import cv2
    import numpy as np

    video = tmp_path / "slides.mp4"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 25, (160, 120))
    for back in backgrounds:
        for i in range(40):
            f = np.zeros((120, 160, 3), np.uint8)
            f[:] = back
            cv2.rectangle(f, (10, 10), (70, 40), (240, 240, 240), -1)  # the logo, in every slide
            cv2.circle(f, (40 + min(i, 20) * 3, 85), 10, (20, 20, 20), -1)  # a disc that moves, then stops
            w.write(f)
    w.release()
    return video
