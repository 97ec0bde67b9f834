"""Which imaging knob costs what: Study 2 frames that fail under ``realistic``, re-rendered with
each knob of ``glintmarkers.sim.realism`` switched off in turn.

For one simulated participant the scored frames of the first ``--trials`` trials are rendered
under the ``realistic`` condition and run through the detector (each trial's frames as one
stream, as the evaluation does). Frames whose target is not identified (``ID`` failures) and
open-eye frames whose pupil is missed or more than 5 px off (``pupil`` failures) are collected;
each is then rendered again, with the ``--context`` frames before it as a short stream, once
per knob switched off, and the benchmark prints how many of the failures each knob's removal
repairs. Run::

    python benchmarks/bench_realism.py --participant 3 [--trials 6] [--context 3] [--max-frames 8]
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import replace

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2
import numpy as np

from glintmarkers.bundled import open_library
from glintmarkers.evaluation.loop import Recording, run_recording
from glintmarkers.evaluation.scoring import PUPIL_FAIL_PX, is_open, trial_frames
from glintmarkers.pipeline.detector import Detector
from glintmarkers.sim import render_frame

cv2.setNumThreads(1)


def knobs(scene, appearance, settings) -> dict:
    """``realistic`` and, per knob, the same with that knob off: (scene, appearance, settings)."""
    return {
        "realistic (all on)": (scene, appearance, settings),
        "no MJPEG": (scene, appearance, replace(settings, jpeg_quality=0)),
        "no pupil refraction": (scene, appearance, replace(settings, pupil_refraction=False)),
        "no lashes over the cornea": (scene, replace(appearance, cornea_lashes=0), settings),
        "no room lights, no LED glint": (replace(scene, spurious=()), appearance, settings),
        "defocus 0.8 px (clean)": (scene, appearance, replace(settings, defocus_radius_px=0.8)),
        "no head motion": (replace(scene, head_motion=None), appearance, settings),
        "no pupil dynamics": (replace(scene, pupil=None), appearance, settings),
    }


def pupil_failed(result, truth) -> bool:
    """The pupil missed, flagged as a blink or more than ``PUPIL_FAIL_PX`` off."""
    if result.blink or result.pupil.centre is None:
        return True
    return float(np.hypot(*np.subtract(result.pupil.centre, truth.pupil.ellipse.centre))) > PUPIL_FAIL_PX


def failed(result, truth, target: int, kind: str) -> bool:
    """An ``ID`` failure (the target not identified) or a ``pupil`` failure."""
    return pupil_failed(result, truth) if kind == "pupil" else not any(m.id == target for m in result.markers)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participant", type=int, default=3)
    parser.add_argument("--trials", type=int, default=6, help="trials of the first sweep to scan for failures")
    parser.add_argument("--context", type=int, default=3, help="frames streamed before each failed frame")
    parser.add_argument("--max-frames", type=int, default=8, help="failed frames per kind to re-render")
    args = parser.parse_args(argv)
    recording = Recording("study2", args.participant, "realistic")
    scene, rig, appearance, settings = built = recording.build()
    library = open_library("paper-3x3")
    segments = trial_frames(scene.trials, scene.fps, scene.duration_s, 3.0)[: args.trials]
    target_of = {i: t for frames, t in segments for i in frames}
    run = run_recording(recording, Detector(library, rig.camera), [f for f, _ in segments], built=built)
    failures = {"ID": [], "pupil": []}
    for result, truth in zip(run.results, run.truths):
        if not is_open(truth):
            continue
        if pupil_failed(result, truth):
            failures["pupil"].append(truth.frame)
        elif failed(result, truth, target_of[truth.frame], "ID"):
            failures["ID"].append(truth.frame)
    print(f"participant {args.participant}, realistic: {len(run.results)} scored frames of {len(segments)} trials; "
          f"ID failures {len(failures['ID'])}, pupil failures {len(failures['pupil'])}")  # fmt: skip
    for kind, frames in failures.items():
        frames = frames[: args.max_frames]
        if not frames:
            continue
        print(f"{kind} failures re-rendered: {len(frames)} frames")
        for name, (sc, ap, se) in knobs(scene, appearance, settings).items():
            repaired = 0
            for i in frames:
                detector = Detector(library, rig.camera)
                for k in range(max(0, i - args.context), i + 1):
                    image, truth = render_frame(
                        sc, rig, sc.frame_time(k), recording.frame_rng(k), appearance=ap, settings=se, frame=k
                    )
                    result = detector.process(image, sc.frame_time(k))
                repaired += not failed(result, truth, target_of[i], kind)
            print(f"  {name:<30} {repaired}/{len(frames)} now correct", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
