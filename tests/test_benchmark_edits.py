"""The truth of the edited benchmark clips (benchmarks/dataset.py): in-shot events mapped through the edit."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def dataset():
    spec = importlib.util.spec_from_file_location("dataset_under_test", ROOT / "benchmarks" / "dataset.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


LENGTHS = {"bigbuckbunny.mp4": 132, "cup.mp4": 217, "box.mp4": 455, "carphone_pristine.mp4": 120, "vtest.avi": 795}


def test_the_plan_writes_the_truth_where_the_edit_cuts_and_freezes(dataset):
    edits, truth = dataset.plan(LENGTHS)
    assert sorted(edits) == [f"freeze_{k}.mp4" for k in range(5)] + [f"joined_{k}.mp4" for k in range(4)]
    for row in truth["cuts"]:
        frames = edits.get(row["video"])
        if frames is None:
            continue  # a real cut video, annotated by eye
        prev, here = frames[row["frame"] - 1], frames[row["frame"]]
        assert prev[0] != here[0], row  # another source clip starts at each cut
    for row in truth["within"]:
        frames = edits[row["video"]]
        prev, here = frames[row["frame"] - 1], frames[row["frame"]]
        if row["kind"] == "freeze":
            assert here == prev, row  # the first frozen frame repeats the one before it
        else:
            assert here[1] == prev[1] + 1, row  # the resume shows the next source frame
    # the plan depends on the lengths alone: the same lengths, the same edit
    assert dataset.plan(LENGTHS) == (edits, truth)


def test_in_shot_events_land_on_their_frame_and_never_twice(dataset, monkeypatch):
    events = {"a.mp4": [(3, "start"), (5, "stop"), (8, "change")], "b.mp4": [(0, "enter"), (2, "exit")],
              "real.mp4": [(4, "start"), (10, "stop")]}
    monkeypatch.setattr(dataset, "source_events", lambda: events)
    edits = {
        # a.mp4 frames 2..5, then b.mp4 frames 0..3: b's event at its frame 0 is on the cut
        "joined_0.mp4": [("a.mp4", j) for j in range(2, 6)] + [("b.mp4", j) for j in range(4)],
        # a.mp4 0..4, frame 4 frozen three more times, then 5..9: the stop at 5 is the resume
        "freeze_0.mp4": [("a.mp4", j) for j in range(5)] + [("a.mp4", 4)] * 3 + [("a.mp4", j) for j in range(5, 10)],
    }
    truth = {"cuts": [{"video": "real.mp4", "frame": 10, "kind": "cut"}, {"video": "joined_0.mp4", "frame": 4, "kind": "cut"}],
             "within": [{"video": "freeze_0.mp4", "frame": 5, "kind": "freeze"},
                        {"video": "freeze_0.mp4", "frame": 8, "kind": "resume"}]}
    out = dataset.all_events(edits, truth)
    got = {s: [(r["video"], r["frame"], r["kind"]) for r in rows] for s, rows in out.items()}
    assert got["cuts"] == [("joined_0.mp4", 1, "start"), ("joined_0.mp4", 3, "stop"), ("joined_0.mp4", 4, "cut"),
                           ("joined_0.mp4", 6, "exit"), ("real.mp4", 4, "start"), ("real.mp4", 10, "cut")]
    assert got["within"] == [("freeze_0.mp4", 3, "start"), ("freeze_0.mp4", 5, "freeze"), ("freeze_0.mp4", 8, "resume"),
                             ("freeze_0.mp4", 11, "change")]
    assert truth["cuts"][0] == {"video": "real.mp4", "frame": 10, "kind": "cut"}  # the input is not changed


def test_the_annotation_files_name_only_source_clips_and_frames_inside_them(dataset):
    events = dataset.source_events()
    for video in ("bikes.mp4", "Megamind.avi", "Megamind_bugy.avi", "bigbuckbunny.mp4"):
        assert events[video], video
    assert events["Megamind.avi"] == events["Megamind_bugy.avi"]  # the same frames, some corrupted
    for video, rows in events.items():
        frames = [f for f, _ in rows]
        assert frames == sorted(frames) and len(set(frames)) == len(frames), video
        assert all(k in {"start", "stop", "change", "enter", "exit"} for _, k in rows), video
