"""``glint-markers evaluate``: run the paper's studies in simulation and write the report.

:func:`evaluate` plans the recordings (:func:`~glintmarkers.evaluation.studies.plan`), runs
them over ``jobs`` worker processes (each recording once, or from the cache), scores them by
the paper's protocol and writes the report (:mod:`~glintmarkers.evaluation.report`).
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import IO

from glintmarkers.errors import GlintError
from glintmarkers.evaluation.calibrate import PoseCalibrator
from glintmarkers.evaluation.studies import (
    POSE_METHODS,
    STUDIES,
    Protocol,
    UnitResult,
    plan,
    run_unit,
    score_board_study,
    score_study2,
)
from glintmarkers.pipeline.runner import print_progress
from glintmarkers.sim.realism import CONDITIONS

#: The report's files (besides ``plots/``, ``gallery/`` and, on request, ``recordings/``).
REPORT_FILES = ("index.md", "summary.json", "frames.csv")


def default_cache() -> Path:
    """``$GLINTMARKERS_CACHE`` or ``~/.cache/glintmarkers/evaluate``."""
    root = os.environ.get("GLINTMARKERS_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "glintmarkers" / "evaluate"


def evaluate(
    output: str | os.PathLike[str],
    *,
    studies: Sequence[str] = STUDIES,
    conditions: Sequence[str] = ("realistic",),
    protocol: Protocol = Protocol(),
    methods: Sequence[str] = tuple(POSE_METHODS),
    jobs: int = 1,
    cache: str | os.PathLike[str] | None = None,
    calibrator: PoseCalibrator | None = None,
    recordings: bool = False,
    overwrite: bool = False,
    command: str = "",
    progress: IO[str] | None = None,
) -> dict:
    """Run, score and report; returns the summary written to ``summary.json``.

    ``cache`` is the cache folder (``None``: no cache). ``recordings`` also writes every
    recording's ``results.jsonl`` and ``truth.jsonl`` under ``recordings/`` (what
    ``glint-markers score`` reads).
    """
    from glintmarkers.evaluation.report import prepare_folder, write_report

    studies = [str(s) for s in studies]
    for study in studies:
        if study not in STUDIES:
            raise GlintError(f"evaluate: study must be one of {', '.join(STUDIES)}, got {study!r}")
    for condition in conditions:
        if condition not in CONDITIONS:
            raise GlintError(f"evaluate: condition must be one of {', '.join(CONDITIONS)}, got {condition!r}")
    if jobs < 1:
        raise GlintError(f"evaluate: jobs must be ≥ 1, got {jobs}")
    if protocol.participants < 1 or protocol.study3_participants < 1:
        raise GlintError("evaluate: the protocol needs at least one participant per study")
    folder = prepare_folder(output, overwrite)
    units = plan(studies, conditions, protocol, methods)
    total = sum(u.frame_count() for u in units)
    start = time.perf_counter()
    done: list[UnitResult] = []
    frames_done = 0

    def finished(item: UnitResult) -> None:
        nonlocal frames_done
        done.append(item)
        frames_done += item.unit.frame_count()
        if progress is not None:
            print_progress(progress, frames_done, total, time.perf_counter() - start)

    cache_root = None if cache is None else str(cache)
    if jobs == 1:
        for unit in units:
            finished(run_unit(unit, cache_root))
    else:
        # Spawned, not forked: a fork copies OpenCV's thread pool mid-state and the worker's first
        # threaded OpenCV call can wait forever on a lock no thread will release (seen after a
        # camera calibration in the same process); spawned workers start clean on every platform.
        with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            pending = {pool.submit(run_unit, unit, cache_root) for unit in units}
            while pending:
                ready, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in ready:
                    finished(future.result())
    if progress is not None:
        progress.write("\n")
    order = {u: i for i, u in enumerate(units)}  # results come back from the workers as copies
    done.sort(key=lambda item: order[item.unit])
    scores = {}
    for condition in conditions:
        for method in methods:
            mine = [d for d in done if d.unit.recording.condition == condition and d.unit.method == method]
            entry = {}
            for study in studies:
                items = [d for d in mine if d.unit.study == study]
                entry[study] = (
                    score_study2(items, protocol) if study == "2" else score_board_study(items, protocol, study, calibrator)
                )
            scores[f"{condition}/{method}"] = entry
    wall = time.perf_counter() - start
    summary = {
        "command": command,
        "studies": studies,
        "conditions": list(conditions),
        "methods": list(methods),
        "protocol": protocol.to_dict(),
        "recordings": len(done),
        "frames": sum(int(d.extra.get("frames", 0)) for d in done),
        "cached_recordings": sum(d.cached for d in done),
        "render_s": round(sum(float(d.extra.get("render_s", 0.0)) for d in done), 1),
        "detect_s": round(sum(float(d.extra.get("detect_s", 0.0)) for d in done), 1),
        "wall_s": round(wall, 1),
        "jobs": jobs,
        "scores": scores,
    }
    write_report(folder, summary, done, recordings=recordings)
    return summary
