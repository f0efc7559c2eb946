"""MOTChallenge-layout sequences: seqinfo.ini, gt/gt.txt, det/<name>.txt; and the protocols.

A folder is either one sequence (it holds seqinfo.ini) or a folder of sequences. Protocols:
``split`` picks frames (all; val-half = frames > seqLength // 2; train-half = the rest) and
``gap`` n keeps frames with (f - first) mod n == 0, renumbered 1..M, frame rate divided by n,
as the shared data README describes. ``speedup`` K plays the split K times faster first: every
K-th frame, renumbered consecutively, at the original frame rate (the tracker sees K times the
motion per frame); the gap then applies to that faster sequence.
"""

from __future__ import annotations

import configparser
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from fleetsight.common.errors import FleetSightError

SPLITS = ("all", "val-half", "train-half")
GT_COLUMNS = 9
DET_COLUMNS = 7  # frame, id, left, top, width, height, score (the rest is ignored)


class DatasetError(FleetSightError):
    """A benchmark folder is missing files or holds rows that cannot be read."""


@dataclass(frozen=True)
class MotSequence:
    """gt (K, 9): frame, id, left, top, width, height, flag, class, visibility (pixels).
    detections (D, 7): frame, id, left, top, width, height, score. Frames run 1..length."""

    name: str
    frame_rate: float
    length: int
    width: int
    height: int
    gt: np.ndarray
    detections: np.ndarray

    def detections_in(self, frame: int) -> np.ndarray:
        """Rows (d, 7) of one frame."""
        rows: np.ndarray = self.detections[self.detections[:, 0] == frame]
        return rows

    @property
    def has_class_labels(self) -> bool:
        """True for MOT16/17/20-style gt: integer classes 1..13 and visibilities in [0, 1].

        MOT15 gt has -1 there, or (ETH, PETS, TUD-Stadtmitte) world coordinates instead.
        """
        if not len(self.gt):
            return False
        classes, visibility = self.gt[:, 7], self.gt[:, 8]
        return bool(
            np.all(classes == np.round(classes))
            and np.all((classes >= 1) & (classes <= 13))
            and np.all((visibility >= 0) & (visibility <= 1))
        )


def read_sequences(data: Path, det_name: str) -> list[MotSequence]:
    """Every sequence under ``data`` (sorted by name) with detections det/<det_name>.txt."""
    if not data.is_dir():
        raise DatasetError(f"--data {data} is not a folder")
    folders = (
        [data]
        if (data / "seqinfo.ini").is_file()
        else sorted(p for p in data.iterdir() if (p / "seqinfo.ini").is_file())
    )
    if not folders:
        raise DatasetError(
            f"no sequence under {data}: expected <seq>/seqinfo.ini (MOTChallenge layout)"
        )
    return [read_sequence(folder, det_name) for folder in folders]


def read_sequence(folder: Path, det_name: str) -> MotSequence:
    info = _read_seqinfo(folder / "seqinfo.ini")
    gt = _read_rows(folder / "gt" / "gt.txt", GT_COLUMNS)
    detections = _read_rows(folder / "det" / f"{det_name}.txt", DET_COLUMNS)
    return MotSequence(
        name=info["name"],
        frame_rate=float(info["frameRate"]),
        length=int(info["seqLength"]),
        width=int(info["imWidth"]),
        height=int(info["imHeight"]),
        gt=gt,
        detections=detections,
    )


def apply_protocol(sequence: MotSequence, split: str, gap: int, speedup: int = 1) -> MotSequence:
    """The frames of ``split`` kept every ``speedup``-th (frame rate unchanged), then every
    ``gap``-th of those (frame rate / gap), renumbered 1..M."""
    if split not in SPLITS:
        raise DatasetError(f"unknown split {split!r}: expected one of {', '.join(SPLITS)}")
    if gap < 1:
        raise DatasetError(f"gap must be a positive integer, got {gap}")
    if speedup < 1:
        raise DatasetError(f"speedup must be a positive integer, got {speedup}")
    half = sequence.length // 2
    first, last = {
        "all": (1, sequence.length),
        "val-half": (half + 1, sequence.length),
        "train-half": (1, half),
    }[split]
    step = speedup * gap  # every K-th frame, then every n-th of those
    kept = np.arange(first, last + 1, step)

    def renumber(rows: np.ndarray) -> np.ndarray:
        frames = rows[:, 0].astype(int)
        keep = (frames >= first) & (frames <= last) & ((frames - first) % step == 0)
        selected: np.ndarray = rows[keep].copy()
        selected[:, 0] = (frames[keep] - first) // step + 1
        return selected

    return replace(
        sequence,
        frame_rate=sequence.frame_rate / gap,
        length=len(kept),
        gt=renumber(sequence.gt),
        detections=renumber(sequence.detections),
    )


def _read_seqinfo(path: Path) -> dict[str, str]:
    parser = configparser.ConfigParser()
    parser.optionxform = str  # type: ignore[assignment,method-assign]  # keys are camelCase
    try:
        if not parser.read(path, encoding="utf-8"):
            raise DatasetError(f"missing {path}")
        section = parser["Sequence"]
        info = {
            key: section[key] for key in ("name", "frameRate", "seqLength", "imWidth", "imHeight")
        }
        if float(info["frameRate"]) <= 0 or int(info["seqLength"]) <= 0:
            raise DatasetError(f"{path}: frameRate and seqLength must be positive")
        return info
    except (configparser.Error, KeyError, ValueError) as error:
        raise DatasetError(f"{path} is not a valid seqinfo.ini: {error!r}") from error


def _read_rows(path: Path, columns: int) -> np.ndarray:
    if not path.is_file():
        raise DatasetError(f"missing {path}")
    try:
        rows = np.loadtxt(path, delimiter=",", ndmin=2, usecols=range(columns))
    except ValueError as error:
        raise DatasetError(
            f"{path} has rows that are not {columns} comma-separated numbers: {error}"
        ) from error
    if rows.size == 0:
        return np.zeros((0, columns))
    if not np.all(np.isfinite(rows)):
        raise DatasetError(f"{path} holds non-finite numbers")
    return rows
