"""Scores from the TrackEval package (not re-implemented): HOTA, DetA, AssA, IDF1, MOTA, IDSW.

TrackEval reads files, so the protocol's ground truth and the tracker's output are written to a
temporary MOTChallenge tree outside the repository, scored, and the tree removed.
trackeval 1.3.0 runs on numpy 2 as installed (it no longer uses np.float / np.int), so no alias
shim is needed; should an older TrackEval be installed, ``_import_trackeval`` is the one place
to add it.
"""

from __future__ import annotations

import contextlib
import io
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from fleetsight.common.errors import FleetSightError

from .mot import MotSequence

METRICS = ("HOTA", "DetA", "AssA", "IDF1", "MOTA", "IDSW")
_TRACKER_NAME = "tracker"


class ScoringError(FleetSightError):
    """TrackEval could not score the output (reason in the message)."""


def score(sequences: list[MotSequence], outputs: dict[str, np.ndarray]) -> dict[str, float]:
    """Combined-sequence metrics in percent (IDSW a count).

    outputs maps a sequence name to rows (K, 6): frame, id, left, top, width, height.
    """
    with tempfile.TemporaryDirectory(prefix="fleetsight-trackeval-") as folder:
        root = Path(folder)
        for sequence in sequences:
            _write_sequence(root, sequence, outputs.get(sequence.name, np.zeros((0, 6))))
        results = _evaluate(root, sequences)
    combined = results["MotChallenge2DBox"][_TRACKER_NAME]["COMBINED_SEQ"]["pedestrian"]
    return {
        "HOTA": 100 * float(np.mean(combined["HOTA"]["HOTA"])),
        "DetA": 100 * float(np.mean(combined["HOTA"]["DetA"])),
        "AssA": 100 * float(np.mean(combined["HOTA"]["AssA"])),
        "IDF1": 100 * float(combined["Identity"]["IDF1"]),
        "MOTA": 100 * float(combined["CLEAR"]["MOTA"]),
        "IDSW": int(combined["CLEAR"]["IDSW"]),
    }


def _write_sequence(root: Path, sequence: MotSequence, output: np.ndarray) -> None:
    folder = root / "gt" / sequence.name
    (folder / "gt").mkdir(parents=True)
    (folder / "seqinfo.ini").write_text(
        "[Sequence]\n"
        f"name={sequence.name}\nimDir=img1\nframeRate={sequence.frame_rate:g}\n"
        f"seqLength={sequence.length}\nimWidth={sequence.width}\nimHeight={sequence.height}\nimExt=.jpg\n"
    )
    np.savetxt(folder / "gt" / "gt.txt", sequence.gt, fmt="%d,%d,%.3f,%.3f,%.3f,%.3f,%d,%d,%.5f")
    data = root / "trackers" / _TRACKER_NAME / "data"
    data.mkdir(parents=True, exist_ok=True)
    rows = np.hstack([output, np.ones((len(output), 1)), -np.ones((len(output), 3))])
    np.savetxt(data / f"{sequence.name}.txt", rows, fmt="%d,%d,%.3f,%.3f,%.3f,%.3f,%g,%d,%d,%d")


def _evaluate(root: Path, sequences: list[MotSequence]) -> dict[str, Any]:
    trackeval = _import_trackeval()
    labelled = [s.has_class_labels for s in sequences]
    if any(labelled) and not all(labelled):
        raise ScoringError(
            "sequences mix MOT15-style gt (class -1) with class-labelled gt; score them apart"
        )
    dataset_config = {
        "GT_FOLDER": str(root / "gt"),
        "TRACKERS_FOLDER": str(root / "trackers"),
        "OUTPUT_FOLDER": str(root / "out"),
        "TRACKERS_TO_EVAL": [_TRACKER_NAME],
        # MOT15 mode scores every gt row (no classes); MOT17 mode drops distractors (2, 7, 8, 12).
        "BENCHMARK": "MOT17" if all(labelled) else "MOT15",
        "SKIP_SPLIT_FOL": True,
        "PRINT_CONFIG": False,
        "SEQ_INFO": {s.name: s.length for s in sequences},
    }
    evaluator_config = {
        "USE_PARALLEL": False,
        "PRINT_RESULTS": False,
        "PRINT_ONLY_COMBINED": True,
        "PRINT_CONFIG": False,
        "TIME_PROGRESS": False,
        "DISPLAY_LESS_PROGRESS": True,
        "OUTPUT_SUMMARY": False,
        "OUTPUT_DETAILED": False,
        "PLOT_CURVES": False,
        "BREAK_ON_ERROR": True,
        "RETURN_ON_ERROR": False,
    }
    metric_config = {
        "METRICS": ["HOTA", "CLEAR", "Identity"],
        "THRESHOLD": 0.5,
        "PRINT_CONFIG": False,
    }
    try:
        # TrackEval prints progress to stdout unconditionally; the harness prints its own table.
        with contextlib.redirect_stdout(io.StringIO()):
            evaluator = trackeval.Evaluator(evaluator_config)
            dataset = trackeval.datasets.MotChallenge2DBox(dataset_config)
            metrics = [
                trackeval.metrics.HOTA(metric_config),
                trackeval.metrics.CLEAR(metric_config),
                trackeval.metrics.Identity(metric_config),
            ]
            results, _ = evaluator.evaluate([dataset], metrics)
    except trackeval.utils.TrackEvalException as error:
        raise ScoringError(f"TrackEval refused the data: {error}") from error
    if _TRACKER_NAME not in results.get("MotChallenge2DBox", {}):
        raise ScoringError("TrackEval returned no result for the tracker output")
    scored: dict[str, Any] = results
    return scored


def _import_trackeval() -> Any:
    try:
        import trackeval
    except ImportError as error:
        raise ScoringError(
            "the tracking benchmark needs TrackEval: pip install trackeval==1.3.0 --no-deps"
        ) from error
    return trackeval
