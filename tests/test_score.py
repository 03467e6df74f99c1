"""`ease score` end to end: inputs of every kind, aggregation, annotators, malformed files."""

import json

import pytest
from click.testing import CliRunner

from ease_cli.cli import cli


def score(tmp_path, pred_text, gt_text, *args, pred_name="pred.csv"):
    (tmp_path / pred_name).write_text(pred_text)
    (tmp_path / "gt.csv").write_text(gt_text)
    r = CliRunner().invoke(cli, ["score", str(tmp_path / pred_name), "--gt", str(tmp_path / "gt.csv"), "--json", *args])
    return r


def report(r):
    assert r.exit_code == 0, r.output
    return json.loads(r.stdout)


SEGMENT_CSV = """video,segment,start_frame,end_frame,start_time,end_time,keyframe,mean_error
/data/a.mp4,0,0,29,0.0,1.16,10,0.1
/data/a.mp4,1,30,59,1.2,2.36,40,0.1
/data/a.mp4,2,60,99,2.4,3.96,70,0.1
"""


def test_ease_segment_csv_against_frame_truth(tmp_path):
    rep = report(score(tmp_path, SEGMENT_CSV, "video,frame\na.mp4,30\na.mp4,61\n"))
    for block in ("strict", "relaxed"):
        assert rep[block]["micro"]["f1"] == 1.0 and rep[block]["macro"]["f1"] == 1.0
        assert set(rep[block]["micro"]) == {"precision", "recall", "f1"}
    assert rep["videos"][0]["video"] == "a.mp4"


def test_time_truth_and_tolerance_block(tmp_path):
    # fps implied by the segment table is 25: truth at 1.2 s and 3.0 s (frame 75, 15 frames from 60)
    rep = report(score(tmp_path, SEGMENT_CSV, "video,time\na.mp4,1.2\na.mp4,3.0\n", "--tolerance", "5f"))
    assert rep["tolerance"]["micro"]["precision"] == 0.5 and rep["tolerance"]["micro"]["recall"] == 0.5
    rep = report(score(tmp_path, SEGMENT_CSV, "video,time\na.mp4,1.2\na.mp4,3.0\n", "--tolerance", "0.6s"))
    assert rep["tolerance"]["micro"]["f1"] == 1.0


def test_json_predictions_and_no_video_column(tmp_path):
    obj = {"video": "clip.mp4", "fps": 30.0, "frames": 300, "boundaries": [100, 200], "segments": []}
    rep = report(score(tmp_path, json.dumps(obj), "frame\n100\n203\n", "--tolerance", "2f", pred_name="p.json"))
    assert rep["tolerance"]["micro"]["f1"] == 0.5
    assert rep["strict"]["micro"]["f1"] > 0.5  # 3 frames = 0.1 s: inside most strict windows


def test_micro_and_macro_differ(tmp_path):
    pred = "video,frame\na.mp4,10\na.mp4,20\na.mp4,30\na.mp4,40\nb.mp4,10\n"
    gt = "video,frame\na.mp4,10\na.mp4,20\na.mp4,30\na.mp4,40\nb.mp4,50\n"
    rep = report(score(tmp_path, pred, gt, "--tolerance", "1f", "--fps", "25"))
    t = rep["tolerance"]
    assert t["micro"]["f1"] == pytest.approx(0.8)  # 4 of 5 both ways
    assert t["macro"]["f1"] == pytest.approx(0.5)  # a: 1.0, b: 0.0


def test_annotators_best_and_mean(tmp_path):
    pred = "video,frame\na.mp4,10\na.mp4,50\n"
    gt = "video,frame,annotator\na.mp4,10,ann1\na.mp4,50,ann1\na.mp4,30,ann2\n"
    rep = report(score(tmp_path, pred, gt, "--tolerance", "0f", "--fps", "25"))
    assert rep["tolerance"]["micro"]["f1"] == 1.0  # best annotator kept
    assert rep["tolerance"]["annotator_mean_f1"] == pytest.approx(0.5)  # (1.0 + 0.0) / 2
    assert rep["videos"][0]["tolerance_annotator"] == "ann1"
    (tmp_path / "pred.csv").write_text(pred)  # the terminal table shows the mean too
    r = CliRunner().invoke(cli, ["score", str(tmp_path / "pred.csv"), "--gt", str(tmp_path / "gt.csv"), "--tolerance", "0f",
                                 "--fps", "25"], env={"COLUMNS": "120"})
    assert r.exit_code == 0 and "annotator mean" in r.stdout, r.stdout
    line = next(ln for ln in r.stdout.splitlines() if "annotator mean" in ln and "│" in ln)
    assert line.split("│")[-2].strip() == "0.500"


def test_missing_videos_zero_or_skip(tmp_path):
    pred = "video,frame\na.mp4,10\nextra.mp4,5\n"
    gt = "video,frame\na.mp4,10\nonly_truth.mp4,7\n"
    r = score(tmp_path, pred, gt, "--tolerance", "0f", "--fps", "25")
    rep = report(r)
    assert "extra.mp4" in r.stderr and "only_truth.mp4" in r.stderr
    assert rep["tolerance"]["micro"]["precision"] == 0.5 and rep["tolerance"]["micro"]["recall"] == 0.5
    rep = report(score(tmp_path, pred, gt, "--tolerance", "0f", "--fps", "25", "--missing", "skip"))
    assert rep["tolerance"]["micro"]["f1"] == 1.0


def test_segments_mof_iou(tmp_path):
    gt = "video,start_frame,end_frame,label\na.mp4,0,29,walk\na.mp4,30,59,sit\na.mp4,60,99,wave\n"
    rep = report(score(tmp_path, SEGMENT_CSV, gt))
    assert rep["segments"]["mof"] == 1.0 and rep["segments"]["iou"] == 1.0


def test_segments_in_seconds_are_scored_in_frames(tmp_path):
    # the same perfect segments as above, given in seconds (the prediction table implies 25 fps)
    gt = "video,start_time,end_time,label\na.mp4,0.0,1.16,walk\na.mp4,1.2,2.36,sit\na.mp4,2.4,3.96,wave\n"
    rep = report(score(tmp_path, SEGMENT_CSV, gt))
    assert rep["segments"]["mof"] == 1.0 and rep["segments"]["iou"] == 1.0
    # unlabelled segments count too: matched to segments, a label is not needed
    rep = report(score(tmp_path, SEGMENT_CSV, "video,start_frame,end_frame\na.mp4,0,59\na.mp4,60,99\n"))
    assert rep["segments"]["mof"] == (30 + 40) / 100


def test_gebd_and_sweep(tmp_path):
    r = score(tmp_path, SEGMENT_CSV, "video,frame\na.mp4,30\na.mp4,61\n", "--gebd", "--sweep", "--sweep-plot", str(tmp_path / "s.png"))
    rep = report(r)
    assert rep["gebd"]["micro"]["f1"] == 1.0 and len(rep["gebd"]["tolerances"]) == 10
    # the two predictions match the two truths exactly: F1 1 at every tolerance swept
    assert len(rep["sweep"]) > 10 and all(row["f1"] == 1.0 for row in rep["sweep"])
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"


def test_table_output_and_csv(tmp_path):
    (tmp_path / "p.csv").write_text(SEGMENT_CSV)
    (tmp_path / "g.csv").write_text("video,frame\na.mp4,30\n")
    r = CliRunner().invoke(cli, ["score", str(tmp_path / "p.csv"), "--gt", str(tmp_path / "g.csv"), "--csv", str(tmp_path / "out.csv")])
    assert r.exit_code == 0, r.output
    assert "strict" in r.stdout and "relaxed" in r.stdout
    assert (tmp_path / "out.csv").read_text().startswith("video,")


@pytest.mark.parametrize("gt,needle", [
    ("video,frame\na.mp4,ten\n", "row 2, column 'frame': 'ten' is not a number"),
    ("video,frame\na.mp4,-3\n", "row 2, column 'frame': -3 is negative"),
    ("video,frame\na.mp4,2.5\n", "row 2, column 'frame': 2.5 is not a whole frame number"),
    ("video,start_frame,end_frame\na.mp4,10,5\n", "row 2, column 'end_frame': end 5 is before start 10"),
    ("video,when\na.mp4,3\n", "unknown column layout"),
    ("", "empty file"),
])
def test_malformed_truth_is_one_clear_line(tmp_path, gt, needle):
    r = score(tmp_path, SEGMENT_CSV, gt)
    assert r.exit_code == 2
    assert needle in r.stderr and "gt.csv" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_malformed_prediction_json(tmp_path):
    r = score(tmp_path, "{not json", "video,frame\na.mp4,3\n", pred_name="p.json")
    assert r.exit_code == 2 and "not valid JSON" in r.stderr
    r = score(tmp_path, json.dumps({"video": "a.mp4", "boundaries": ["x"]}), "video,frame\na.mp4,3\n", pred_name="p.json")
    assert r.exit_code == 2 and "boundaries[0]" in r.stderr


def test_bad_tolerance(tmp_path):
    r = score(tmp_path, SEGMENT_CSV, "video,frame\na.mp4,30\n", "--tolerance", "soon")
    assert r.exit_code == 2 and "bad tolerance" in r.stderr


def test_no_video_in_common_is_an_error_and_case_is_forgiven(tmp_path):
    r = score(tmp_path, "video,frame\nother.mp4,30\n", "video,frame\na.mp4,30\n")
    assert r.exit_code == 2 and "no video is in both files" in r.output and "other.mp4" in r.output and "a.mp4" in r.output
    r = score(tmp_path, "video,frame\nA.MP4,30\n", "video,frame\na.mp4,30\n")
    assert r.exit_code == 0, r.output
    assert report(r)["strict"]["micro"]["f1"] == 1.0
    for pred, truth in (("clip.mp4", "clip"), ("clip", "clip.mp4"), ("take.1.mp4", "take.1")):  # a name without its extension
        r = score(tmp_path, f"video,frame\n{pred},30\n", f"video,frame\n{truth},30\n")
        assert report(r)["strict"]["micro"]["f1"] == 1.0 and "the same name without its extension" in r.stderr
    r = score(tmp_path, "video,frame\nclip.mp4,30\nclip.avi,30\n", "video,frame\nclip,30\n")  # two candidates: no guess
    assert r.exit_code == 2 and "no video is in both files" in r.output


def test_floats_are_rounded_and_csv_columns_keep_a_stable_order(tmp_path):
    out = tmp_path / "s.csv"
    r = score(tmp_path, "video,frame\nv.mp4,10\nv.mp4,31\nv.mp4,52\n", "video,frame\nv.mp4,10\nv.mp4,30\nv.mp4,70\nv.mp4,90\n",
              "--fps", "25", "--csv", str(out))
    rep = report(r)
    assert rep["strict"]["micro"]["f1"] == round(4 / 7, 6) and rep["strict"]["tolerances"][0] == round(2 / 30, 6)
    header, row = out.read_text().splitlines()
    assert header == "video,true,predicted,strict_f1,strict_precision,strict_recall,relaxed_f1,relaxed_precision,relaxed_recall"
    assert row.split(",")[3] == str(round(4 / 7, 6))


def test_truth_from_a_spreadsheet_with_a_byte_order_mark_reads_and_other_encodings_say_so(tmp_path):
    from ease_cli.io.annotations import AnnotationError, _read_csv

    bom = tmp_path / "bom.csv"
    bom.write_bytes("\ufeffvideo,frame\na.mp4,10\n".encode())
    assert _read_csv(bom) == (["video", "frame"], [{"video": "a.mp4", "frame": "10"}])
    latin = tmp_path / "latin.csv"
    latin.write_bytes("video,frame\ncaf\xe9.mp4,10\n".encode("latin-1"))
    with pytest.raises(AnnotationError, match="not UTF-8 text"):
        _read_csv(latin)


def test_overlapping_truth_segments_are_scored_with_a_warning(tmp_path):
    r = score(tmp_path, "video,frame\na.mp4,50\n", "video,start_frame,end_frame,label\na.mp4,0,60,x\na.mp4,40,139,y\n",
              "--fps", "25")
    rep = report(r)
    assert "row 3: segment 40-139 overlaps the one of row 2 (0-60)" in r.stderr
    assert rep["videos"][0]["predicted"] == 1 and rep["strict"]["micro"]["f1"] > 0  # scored as given: one true boundary, 40
    # a segment inside a long one overlaps it even when it does not overlap the one just before
    r = score(tmp_path, "video,frame\na.mp4,50\n", "video,start_frame,end_frame\na.mp4,0,100\na.mp4,10,20\na.mp4,30,40\n")
    assert "row 3: segment 10-20 overlaps the one of row 2" in r.stderr and "row 4: segment 30-40 overlaps the one of row 2" in r.stderr
    # times that only touch (end 2.0, next start 2.0) do not overlap; frames that only touch are 0-49, 50-99
    for truth in ("video,start_time,end_time\na.mp4,0,2.0\na.mp4,2.0,4.0\n", "video,start_frame,end_frame\na.mp4,0,49\na.mp4,50,99\n"):
        r = score(tmp_path, "video,frame\na.mp4,50\n", truth, "--fps", "25")
        assert r.exit_code == 0 and "overlaps" not in r.stderr, r.stderr


def test_a_prediction_json_whose_events_are_not_a_list_is_one_line(tmp_path):
    r = score(tmp_path, '{"video": "a.mp4", "boundaries": [50], "events": 5}', "video,frame\na.mp4,50\n", pred_name="p.json")
    assert r.exit_code == 2 and "'events' is not a list" in r.output and "Traceback" not in r.output


def test_truth_past_the_videos_end_is_warned_of_once_per_video(tmp_path):
    # SEGMENT_CSV: a.mp4 is frames 0-99, 25 fps: it ends at frame 99, at 4.0 s
    for truth, needle in (("video,start_frame,end_frame\na.mp4,0,1000\na.mp4,1001,2490\n", "its last frame is 2490"),
                          ("video,frame\na.mp4,30\na.mp4,100\n", "its last frame is 100"),
                          ("video,frame\na.mp4,30\na.mp4,99999\n", "its last frame is 99999"),
                          ("video,time\na.mp4,1.2\na.mp4,500\n", "its last time is 500 s")):
        r = score(tmp_path, SEGMENT_CSV, truth)
        report(r)
        lines = [ln for ln in r.stderr.splitlines() if "past the video's end" in ln]
        assert len(lines) == 1 and lines[0].startswith("warning: a.mp4: ") and needle in lines[0], r.stderr
        assert ("ends at frame 99" if "frame" in needle else "ends at 4.000 s") in lines[0]
    obj = {"video": "a.mp4", "fps": 25.0, "frames": 100, "boundaries": [30], "segments": []}  # `ease segment` JSON says it too
    r = score(tmp_path, json.dumps(obj), "video,frame\na.mp4,30\na.mp4,250\n", pred_name="p.json")
    assert report(r) and "its last frame is 250, the video ends at frame 99" in r.stderr
    # truth that ends with the video, in frames or seconds, is not warned of; nor where nothing tells the video's end
    for pred, truth in ((SEGMENT_CSV, "video,start_frame,end_frame\na.mp4,0,29\na.mp4,30,99\n"),
                        (SEGMENT_CSV, "video,start_time,end_time\na.mp4,0,1.2\na.mp4,1.2,4.0\n"),
                        (SEGMENT_CSV, "video,frame\na.mp4,30\na.mp4,99\n"),
                        ("video,frame\na.mp4,30\n", "video,frame\na.mp4,30\na.mp4,5000\n")):
        r = score(tmp_path, pred, truth, "--fps", "25")
        assert report(r) and "past the video's end" not in r.stderr, r.stderr


@pytest.mark.parametrize("text", ["", "  \n\n", "[]"])
def test_an_empty_or_blank_prediction_json_is_one_line_and_exit_2(tmp_path, text):
    r = score(tmp_path, text, "video,frame\na.mp4,30\n", pred_name="p.json")
    assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1, r.output
    assert r.stderr.startswith("ease: error: ") and "p.json" in r.stderr
    assert ("empty file" if text.strip() == "" else "holds no video") in r.stderr


def test_a_boundary_listed_twice_counts_once_with_one_warning(tmp_path):
    dup = "video,frame\na.mp4,30\na.mp4,30\na.mp4,30\na.mp4,61\na.mp4,61\n"
    r = score(tmp_path, dup, "video,frame\na.mp4,30\na.mp4,61\n", "--fps", "25")
    rep = report(r)
    assert rep["videos"][0]["predicted"] == 2 and rep["strict"]["micro"]["precision"] == 1.0
    warned = [ln for ln in r.stderr.splitlines() if "listed more than once" in ln]
    assert len(warned) == 1 and "pred.csv: 2 boundaries listed more than once" in warned[0] and "a.mp4 frame 30 (3 times)" in warned[0]
    r = score(tmp_path, "video,frame\na.mp4,30\na.mp4,61\n", dup, "--fps", "25")  # as truth
    rep = report(r)
    assert rep["videos"][0]["true"] == 2 and rep["strict"]["micro"]["recall"] == 1.0 and "gt.csv: 2 boundaries" in r.stderr
    r = score(tmp_path, "video,time\na.mp4,1.2\na.mp4,1.2\n", "video,frame\na.mp4,30\n", "--fps", "25")  # times too
    assert report(r)["videos"][0]["predicted"] == 1 and "a.mp4 time 1.2 s (2 times)" in r.stderr
    obj = {"video": "a.mp4", "fps": 25.0, "frames": 100, "boundaries": [30, 30, 61], "segments": []}
    r = score(tmp_path, json.dumps(obj), "video,frame\na.mp4,30\na.mp4,61\n", pred_name="p.json")
    assert report(r)["videos"][0]["predicted"] == 2 and "p.json: 1 boundary listed more than once" in r.stderr
    rows = SEGMENT_CSV.splitlines()
    r = score(tmp_path, "\n".join(rows + rows[2:3]) + "\n", "video,frame\na.mp4,30\na.mp4,60\n")  # a segment row repeated
    assert report(r)["videos"][0]["predicted"] == 2 and "a.mp4 frame 30 (2 times)" in r.stderr


def test_a_summary_csv_with_several_keyframes_per_segment_counts_each_segment_once(tmp_path):
    # `ease summarize -n 3`: one row per keyframe, so each segment's row three times (its parts), by design: no warning
    from ease_cli.io.outputs import SummaryWriter

    columns = SummaryWriter(tmp_path / "s", "a.mp4").csv.columns  # the columns `ease summarize` writes
    assert columns == ["video", "segment", "start_frame", "end_frame", "start_time", "end_time", "keyframe", "part", "eq6", "level", "file"]
    head = ",".join(columns) + "\n"
    body = "".join(f"a.mp4,{k},{a},{b},{a / 25:.3f},{b / 25:.3f},{a + p},{p + 1},{int(p == 0)},{lvl},keyframes/s_{k}_{p}.jpg\n"
                   for k, (a, b, lvl) in enumerate(((0, 29, ""), (30, 59, "coarse"), (60, 99, "fine"))) for p in range(3))
    r = score(tmp_path, head + body, "video,frame\na.mp4,30\na.mp4,60\n", pred_name="summary.csv")
    rep = report(r)
    assert rep["videos"][0]["predicted"] == 2 and rep["strict"]["micro"]["f1"] == 1.0
    assert "more than once" not in r.stderr, r.stderr
    r = score(tmp_path, head + body, "video,frame\na.mp4,30\n", "--level", "coarse", pred_name="summary.csv")
    assert report(r)["videos"][0]["predicted"] == 1
    r = score(tmp_path, head + body, "video,frame\na.mp4,30\na.mp4,60\nb.mp4,40\n", pred_name="summary.csv")
    assert report(r)["videos"][0]["video"] == "a.mp4"  # its video named: a truth of several videos scores it


def test_ease_segment_json_is_read_as_truth_and_every_message_says_what_gt_takes(tmp_path):
    obj = {"video": "a.mp4", "fps": 25.0, "frames": 100, "boundaries": [30, 60],
           "segments": [{"start_frame": a, "end_frame": b, "start_time": a / 25, "end_time": b / 25} for a, b in ((0, 29), (30, 59), (60, 99))]}
    (tmp_path / "truth.json").write_text(json.dumps(obj))
    (tmp_path / "p.csv").write_text(SEGMENT_CSV)
    r = CliRunner().invoke(cli, ["score", str(tmp_path / "p.csv"), "--gt", str(tmp_path / "truth.json"), "--json"])
    rep = report(r)
    assert rep["strict"]["micro"]["f1"] == 1.0 and rep["segments"]["mof"] == 1.0 and rep["videos"][0]["true"] == 2
    (tmp_path / "truth.jsonl").write_text(json.dumps(obj) + "\n")  # `--json` stdout, saved
    assert report(CliRunner().invoke(cli, ["score", str(tmp_path / "p.csv"), "--gt", str(tmp_path / "truth.jsonl"), "--json"]))
    (tmp_path / "folder").mkdir()
    (tmp_path / "truth_json.csv").write_text(json.dumps(obj))
    for gt, needle in (("folder", "is a folder; give a CSV or JSON file"), ("truth_json.csv", "looks like JSON, not CSV: give it a .json name")):
        r = CliRunner().invoke(cli, ["score", str(tmp_path / "p.csv"), "--gt", str(tmp_path / gt)])
        assert r.exit_code == 2 and needle in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.output
    r = CliRunner().invoke(cli, ["score", "--help"])
    assert "`ease segment` JSON" in " ".join(r.output.split())  # help text is wrapped


@pytest.mark.parametrize("header", ["video,frame\n", "video,time\n", "video,start_frame,end_frame,label\n",
                                    "\ufeffvideo,frame\n\n\n", "frame\n"])
def test_a_csv_with_only_a_header_is_an_empty_file_as_truth_and_as_predictions(tmp_path, header):
    for r in (score(tmp_path, "video,frame\na.mp4,30\n", header),  # truth that names no video
              score(tmp_path, header, "video,frame\na.mp4,30\n"),  # predictions that name none
              score(tmp_path, SEGMENT_CSV.splitlines(keepends=True)[0], "video,frame\na.mp4,30\n")):  # `ease segment` CSV
        assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1, r.output
        assert "empty file (a header and no rows: it names no video)" in r.stderr and "past the video" not in r.stderr


def test_a_named_video_with_no_boundaries_is_still_a_prediction(tmp_path):
    # no boundaries found is a legitimate answer for a video that is named: scored, not refused
    for pred, name in (('{"video": "a.mp4", "boundaries": []}', "p.json"), ("video,frame\na.mp4,0\n", "pred.csv")):
        out = report(score(tmp_path, pred, "video,frame\na.mp4,30\n", "--fps", "25", pred_name=name))
        assert out["videos"][0]["predicted"] == 0 and out["videos"][0]["true"] == 1


def test_an_empty_tolerance_is_refused_rather_than_taken_as_none(tmp_path):
    r = score(tmp_path, SEGMENT_CSV, "video,frame\na.mp4,30\n", "--tolerance", "")
    assert r.exit_code == 2 and "bad tolerance ''" in r.output, r.output


def test_a_quote_never_closed_in_the_truth_is_named_with_its_line(tmp_path):
    r = score(tmp_path, SEGMENT_CSV, 'video,frame\na.mp4,30\n"a.mp4,60\na.mp4,90\n')
    assert r.exit_code == 2 and "gt.csv: malformed CSV in the row from line 3: a quote" in r.output, r.output
