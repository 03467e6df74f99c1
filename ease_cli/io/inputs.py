"""Which videos a command runs over: files, folders (``--recursive``), globs and ``--from-list``.

Each video gets a *name*: its path relative to the folder (or the glob's fixed part, or the
list's folder) it was found under, without the extension -- ``day1/cam2`` for
``archive/day1/cam2.mp4`` found under ``archive/`` -- so outputs of an archive keep its layout
and never collide; a file named on the command line, or listed from outside the list's folder
(``../talk.mp4``), is named by its file name alone (``talk``), so no output leaves -o.  Files that are
not videos (by extension) are skipped and counted; a named file that does not exist, an
empty folder and two videos with the same name are errors.
"""

from __future__ import annotations

import glob
import os
from dataclasses import dataclass
from pathlib import Path

from ..errors import EaseError
from .features import is_feature_file

VIDEO_EXTENSIONS = frozenset({".mp4", ".m4v", ".mov", ".avi", ".mkv", ".webm", ".mpg", ".mpeg", ".wmv", ".flv", ".ts",
                              ".mts", ".m2ts", ".3gp", ".ogv", ".mjpeg", ".mjpg", ".y4m", ".dv", ".mxf"})


class InputsError(EaseError):
    """No videos, or inputs that cannot be told apart."""


@dataclass(frozen=True)
class VideoInput:
    path: Path  # as given or found (absolute)
    name: str  # relative name without extension, with / between folders


@dataclass
class Inputs:
    videos: list[VideoInput]
    skipped: int  # files that are not videos

    def __len__(self):
        return len(self.videos)


# stored features (.npy from `ease features`) are segmented in one run, which names and times them by their index
BATCH_READS_VIDEOS = "a batch reads videos (segment stored features in one run: ease segment a.npy b.npy)"


def _is_glob(text: str) -> bool:
    return any(c in text for c in "*?[")


def expand_inputs(items: list[str] | tuple[str, ...], *, recursive: bool = False, from_list: str | None = None) -> Inputs:
    found: list[VideoInput] = []
    skipped = 0
    entries = list(items)
    if from_list:
        try:
            lines = Path(from_list).read_text(encoding="utf-8-sig").splitlines()
        except OSError as e:
            raise InputsError(f"{from_list}: {e.strerror or e}") from None
        except UnicodeDecodeError:
            raise InputsError(f"{from_list}: not a text list of video paths (one per line, UTF-8)") from None
        listed = [ln.strip() for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
        base = Path(from_list).parent
        def where(p):
            return base / p if not Path(p).is_absolute() else Path(p)

        folders = [p for p in listed if where(p).is_dir()]
        if folders:  # a list names files; a folder goes on the command line (with -r for its subfolders)
            raise InputsError(f"{from_list}: lists {len(folders)} folder(s), the first {folders[0]!r}: a list names video files, "
                              "one per line; give a folder on the command line instead")
        features = [p for p in listed if is_feature_file(p)]
        if features:
            raise InputsError(f"{from_list}: lists {len(features)} feature file(s), the first {features[0]!r}: {BATCH_READS_VIDEOS}")
        missing = [p for p in listed if not where(p).is_file()]
        if missing:
            hint = " (a '#' starts a comment only at the start of a line)" if any("#" in p for p in missing) else ""
            raise InputsError(f"{from_list}: {len(missing)} listed file(s) do not exist, the first {missing[0]!r}{hint}")
        for p in listed:
            path = where(p)
            # named as a folder's or a glob's videos are: by the path below the list's folder, else (../talk.mp4, a path
            # elsewhere) by the file's own name, as a file on the command line -- never a name that leads out of -o
            found.append(VideoInput(path.resolve(), _relative(path, base)))
    for item in entries:
        path = Path(item)
        if path.is_dir():
            pattern = "**/*" if recursive else "*"
            files = sorted(p for p in path.glob(pattern) if p.is_file())
            videos = [p for p in files if p.suffix.lower() in VIDEO_EXTENSIONS]
            skipped += len(files) - len(videos)
            if not videos:
                if any(is_feature_file(p) for p in files):
                    raise InputsError(f"{item}: no videos in this folder, only feature files; {BATCH_READS_VIDEOS}")
                raise InputsError(f"{item}: no videos in this folder" + ("" if recursive else " (--recursive looks in its subfolders)"))
            found += [VideoInput(p.resolve(), p.relative_to(path).with_suffix("").as_posix()) for p in videos]
        elif path.is_file():
            if is_feature_file(path):  # stored features: one run reads them, a batch reads videos
                raise InputsError(f"{item}: a feature file; {BATCH_READS_VIDEOS}")
            found.append(VideoInput(path.resolve(), path.stem))  # named by hand: kept whatever its extension
        elif _is_glob(item):
            matches = sorted(Path(m) for m in glob.glob(item, recursive=True) if Path(m).is_file())
            videos = [p for p in matches if p.suffix.lower() in VIDEO_EXTENSIONS]
            skipped += len(matches) - len(videos)
            if not videos:
                only_features = matches and all(is_feature_file(p) for p in matches)
                raise InputsError(f"{item}: matches no video" + (f", only feature files; {BATCH_READS_VIDEOS}" if only_features else ""))
            root = Path(item.split("*")[0].split("?")[0].split("[")[0] or ".")
            root = root if root.is_dir() else root.parent
            found += [VideoInput(p.resolve(), _relative(p, root)) for p in videos]
        else:
            raise InputsError(f"{item}: no such file or folder")
    if not found:
        raise InputsError("no videos to process")
    seen: dict[str, Path] = {}
    for v in found:
        if v.name.lower() in seen and seen[v.name.lower()] != v.path:
            other = seen[v.name.lower()]
            if other.parent != v.path.parent:
                hint = "give their folder instead, so each is named by its path"
            else:
                how = "in the case of their letters" if other.suffix == v.path.suffix else "in their extension"
                hint = f"they differ only {how}: rename one, or run them into separate -o folders"
            raise InputsError(f"two videos would write the same outputs ({other} and {v.path}): {hint}")
        seen[v.name.lower()] = v.path
    unique = list({v.path: v for v in found}.values())  # the same file named twice runs once
    return Inputs(unique, skipped)


def _relative(p: Path, root: Path) -> str:
    """A video's name: its path below ``root`` without the extension, or -- when it does not lie
    below ``root`` (``../talk.mp4``, a path elsewhere) -- its file name without the extension, as a
    file named on the command line.  Never absolute and never with ``..``: outputs stay inside -o."""
    # compared as written (absolute, normalised), not resolved: a folder that is a symbolic link
    # to elsewhere still names its videos by the path below the list's or the glob's folder
    try:
        return Path(os.path.normpath(os.path.abspath(p))).relative_to(os.path.normpath(os.path.abspath(root))).with_suffix("").as_posix()
    except ValueError:
        return p.stem
