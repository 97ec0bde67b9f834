"""Accuracy and speed of the pupil stage (``glintmarkers.pipeline.pupil``), one core, CPU time.

Four benchmarks, one command each:

- ``accuracy``: the real NIR fixture (``../shared/fixtures/nir-eyes/pure-open-eye.png``): the
  centre's distance to PuRe's published result (as published and with its pixel convention
  undone) and to an independent PuRe build (the fixture's README), and the axes; then rendered Study 2 streams under an imaging condition (default
  ``realistic``: defocus, motion blur, MJPEG, lashes, stray lights, pupil refraction) at
  640×480 and 3840×2160 (the same scene, the camera's intrinsics scaled), the detector run in
  stream mode as live, scored against the renderer's true pupil ellipse on the open-eye frames
  (pupil ≥ 99.9 % uncovered): median and 90th-percentile centre error, the share within
  0.5 px, the median relative error of the axes, open frames wrongly flagged as blinks, and
  blink frames (the pupil mostly hidden) rightly flagged.
  Errors are in the frame's own pixels and, for 4K, also in 640-wide pixels (÷ 6) so the two
  resolutions compare at one scale.
- ``reference``: real eye images and videos in a folder against a reference CSV (see below), e.g.
  PuRe's results on them: per image or frame and overall, the median and 90th-percentile
  distance of our centre to the reference's, raw and with the reference's pixel convention
  undone, the axes' relative error and the major axis's angle. ``--cross`` adds a second
  reference (another PuRe build, or the truth of rendered frames): ours against it, and the two
  references against each other; ``--agree`` leaves out rows where they are further apart.
  ``--pupil-from`` scores another ``pupil.py`` (e.g. a branch's, from ``git show``) on the same
  frames in the same run.
- ``export``: rendered open-eye Study 2 frames as PNG with their true ellipses as a reference
  CSV (``truth.csv``), so a reference detector can be scored against truth (``reference
  --reference PURE.csv --cross truth.csv``).
- ``speed``: a rendered 4K Study 2 stream; on each frame in turn, one full-frame Gaussian blur
  (σ = 2 px, the yardstick), the pupil stage in stream mode (the region tracked from the last
  frame) and from scratch (coarse search every frame); each one's median CPU time and ratio to
  the blur's median in the same run.

Run::

    python benchmarks/bench_pupil.py accuracy [--participants 3] [--frames 30] [--condition realistic]
    python benchmarks/bench_pupil.py reference --images DIR [--reference CSV] [--cross CSV] [--agree PX]
        [--min-confidence 0.6] [--stream] [--pupil-from PUPIL.py] [--quiet]
    python benchmarks/bench_pupil.py export --out DIR [--participants 2] [--frames 30] [--condition realistic]
        [--size 640x480]
    python benchmarks/bench_pupil.py speed [--frames 60]

The reference CSV (``--reference``, default ``DIR/reference.csv``) has a header row and one
row per image or video frame: ``name,cx,cy,width,height,angle[,confidence][,offset]``.

- ``name``: the image's file name in DIR, or ``VIDEO:INDEX`` for frame INDEX (0-based, decode
  order) of a video in DIR. Only the images and frames the CSV names are compared.
- ``cx … angle``: an OpenCV ``RotatedRect`` in the image's pixels (full axis lengths, ``width``
  along ``angle`` degrees), as ``glintmarkers.ellipse.Ellipse`` and PuRe's Python binding report
  it. Axes of 0 or less mean the reference found no pupil: the row is left out and counted.
- ``confidence``: the reference's own; rows below ``--min-confidence`` are left out and counted.
- ``offset``: what the reference's pixel convention takes off each axis of its centre (below);
  default PuRe-open's, 0 for a detector that works on the full frame, or the truth.

Images are detected from scratch, as PuRe does (it keeps no state between frames); with
``--stream`` a video's frames are all fed to one detector in order, as live.

PuRe's pixel convention, from its source (``pupil-labs/PuRe-open``, ``cpp/pure.cpp``,
``Detector::preprocess`` and ``postprocess``): a frame of more than 192² pixels is shrunk by
``f = sqrt(192² / (width × height))`` (``cv::resize``, ``INTER_AREA``, the same ``f`` on both
axes), the ellipse found there, and its centre multiplied by ``1/f``. With pixel centres
aligned the shrunk frame's ``x`` is the full frame's ``(x + 0.5) / f − 0.5``, so PuRe's centre
sits ``(1/f − 1) / 2`` px up and left of where it found the pupil (0.94 px per axis at 640×480,
0.54 at 400×400, nothing at 192² or fewer pixels). PuRe by its author (``tcsantini/eyerec``,
``PuRe::implDetect``) does the same with ``s = min(320 / width, 240 / height, 1)`` and
``INTER_LINEAR``: its offset is ``(1/s − 1) / 2`` (0.5 px at 640×480), to be given in the
``offset`` column. The *corrected* distance adds the offset back to the reference's centre on
both axes.

Making a CSV with PuRe (outside this repository: it is a measuring instrument, not a
dependency). PuRe-open's code was removed from its default branch; commit ``6e0c044`` (17 Feb
2020) is the one whose README publishes the result in ``../shared/fixtures/nir-eyes``. With
``libopencv-dev``, ``cmake`` and ``g++``::

    git clone https://github.com/pupil-labs/PuRe-open && git -C PuRe-open checkout 6e0c044

then compile ``PuRe-open/cpp/pure.cpp`` with a small driver that, for each image (read in
colour and turned grey with ``cv::cvtColor(..., COLOR_BGR2GRAY)``, as PuRe's example does) and
each decoded video frame, runs a fresh ``pure::Detector().detect(grey)`` and prints
``name, center.x, center.y, 2·axes.width, 2·axes.height, angle, confidence.value`` (PuRe's
``axes`` are semi-axes; its Python binding doubles them the same way). Its result on the
fixture must be the published centre (347.73, 259.92), axes 78.58 × 92.72, angle 137.46°,
confidence 0.949. A build with the shrink switched off (``if (false && input_area >
target_area)`` in ``preprocess``, as PuRe-open's own later commit ``a01fb78`` did) gives a
second reference with ``offset`` 0. ``tcsantini/eyerec``'s ``PuRe().detect(grey, params)``
(``params.roi`` the whole frame; its ``Pupil`` is a ``RotatedRect`` with full axes) gives a
third; on the fixture it gives (348.01, 260.44), axes 79.15 × 92.11: the fixture README's
"independent build".
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import math
import os
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2
import numpy as np

from glintmarkers.ellipse import Ellipse
from glintmarkers.fileio import atomic_write_bytes, atomic_write_text
from glintmarkers.pipeline.pupil import PupilDetector, to_grey
from glintmarkers.sim import render_frame, study2
from glintmarkers.sim.realism import CONDITIONS, apply_conditions

cv2.setNumThreads(1)

FIXTURE = Path(__file__).resolve().parents[1] / ".." / "shared" / "fixtures" / "nir-eyes" / "pure-open-eye.png"
#: PuRe's published centre for the fixture, and an independent PuRe build's (fixtures README; PuRe by
#: its author, ``tcsantini/eyerec``, gives it: see the module docstring).
PURE_PUBLISHED = (347.73, 259.92)
PURE_INDEPENDENT = (348.0, 260.5)
#: PuRe works on frames of at most this many pixels, shrinking larger ones (``cpp/pure.cpp``).
PURE_TARGET_AREA = 192 * 192


def pure_offset(width: int, height: int) -> float:
    """What PuRe's pixel convention takes off each axis of its centre on a ``width × height`` frame.

    PuRe shrinks a frame of more than ``PURE_TARGET_AREA`` pixels by ``f = sqrt(area_target /
    area)`` and multiplies the centre it finds by ``1 / f``; with pixel centres aligned it would be
    ``(x + 0.5) / f − 0.5``. So ``(1 / f − 1) / 2`` px is missing (0.94 px at 640×480)
    (``tests/glintmarkers/test_pupil.py::test_published_pure_centre_carries_the_shrunk_frames_pixel_convention``).
    """
    if width * height <= PURE_TARGET_AREA:
        return 0.0
    return (math.sqrt(width * height / PURE_TARGET_AREA) - 1.0) / 2.0


PURE_PUBLISHED_ALIGNED = tuple(c + pure_offset(640, 480) for c in PURE_PUBLISHED)
#: Stream start in the Study 2 scene (s): gaze settled on the first target.
START_S = 8.0


def bench_fixture() -> None:
    if not FIXTURE.exists():
        print(f"real fixture: {FIXTURE} not available, skipped")
        return
    pupil = PupilDetector().detect(cv2.imread(str(FIXTURE)))
    e = pupil.ellipse
    published, independent = math.dist(e.centre, PURE_PUBLISHED), math.dist(e.centre, PURE_INDEPENDENT)
    aligned = math.dist(e.centre, PURE_PUBLISHED_ALIGNED)
    print(
        f"real fixture: centre ({e.cx:.2f}, {e.cy:.2f}), axes {e.minor:.2f}×{e.major:.2f}, confidence "
        f"{pupil.confidence:.3f}; {published:.2f} px from PuRe's published centre ({aligned:.2f} px with its pixel "
        f"centres aligned), {independent:.2f} px from the independent PuRe build; the two PuRe runs are "
        f"{math.dist(PURE_PUBLISHED_ALIGNED, PURE_INDEPENDENT):.2f} px apart (aligned)",
        flush=True,
    )


def rendered_stream(participant: int, size: tuple[int, int], frames: int, condition: str):
    """``(image, truth)`` of ``frames`` consecutive frames of participant's Study 2 session at ``size``."""
    scene, person = study2(participant=participant, seed=1, sweeps=1)
    rig = person.rig(0)
    rig = rig.with_camera(rig.camera.scaled(*size))
    scene, appearance, settings = apply_conditions(scene, person, CONDITIONS[condition])
    for i in range(frames):
        t = START_S + i / scene.fps
        yield render_frame(
            scene, rig, t, np.random.default_rng([participant, i]), appearance=appearance, settings=settings, frame=i
        )


def bench_accuracy(args) -> int:
    bench_fixture()
    for size in ((640, 480), (3840, 2160)):
        errors, axis_errors, flagged, open_frames, closed, caught = [], [], 0, 0, 0, 0
        for participant in range(args.participants):
            detector = PupilDetector()
            for image, truth in rendered_stream(participant, size, args.frames, args.condition):
                pupil = detector.detect(image)
                if truth.blinking:
                    closed += 1
                    caught += pupil.blink
                if truth.blinking or truth.pupil.visible_fraction < 0.999:
                    continue
                open_frames += 1
                if pupil.blink:
                    flagged += 1
                    continue
                true = truth.pupil.ellipse
                errors.append(math.dist(pupil.centre, true.centre))
                axis_errors.extend(abs(a / b - 1.0) for a, b in zip(sorted(pupil.ellipse.axes), sorted(true.axes)))
        scale = size[0] / 640
        median, p90 = statistics.median(errors), float(np.percentile(errors, 90))
        within = np.mean(np.asarray(errors) <= 0.5 * scale)
        print(
            f"{size[0]}×{size[1]} {args.condition}, {args.participants} participants × {args.frames} frames, "
            f"{open_frames} open: centre error median {median:.3f} px ({median / scale:.3f} px at 640 wide), 90th "
            f"percentile {p90:.3f} px, worst {max(errors):.3f} px; within 0.5 px at 640 wide: {100 * within:.1f}%; axes median "
            f"{100 * statistics.median(axis_errors):.2f}% off; open frames flagged as blinks {flagged}; blink frames "
            f"(pupil mostly hidden) flagged as blinks {caught}/{closed}",
            flush=True,
        )
    return 0


IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm"}
VIDEO_SUFFIXES = {".mp4", ".avi", ".mkv", ".mov", ".mjpeg"}
REFERENCE_FIELDS = ("name", "cx", "cy", "width", "height", "angle")


class BadReference(ValueError):
    """A reference CSV or the folder it describes cannot be used: the message names the file and the problem."""


@dataclass(frozen=True)
class Reference:
    """One row of a reference CSV: the reference's ellipse on one image or frame.

    ``ellipse`` is ``None`` where the reference found no pupil (axes of 0 or less, as PuRe reports
    none). ``confidence`` is the reference's own, if given; ``offset`` what its pixel convention takes
    off each axis of the centre, if given (else PuRe's, :func:`pure_offset`).
    """

    name: str
    ellipse: Ellipse | None
    confidence: float | None
    offset: float | None

    def usable(self, min_confidence: float) -> bool:
        """Whether the reference found a pupil, with at least ``min_confidence`` if it gives one."""
        return self.ellipse is not None and (self.confidence is None or self.confidence >= min_confidence)

    def corrected_centre(self, size: tuple[int, int]) -> tuple[float, float]:
        """The centre with the reference's pixel convention undone, on a frame of ``size``."""
        offset = pure_offset(*size) if self.offset is None else self.offset
        return (self.ellipse.cx + offset, self.ellipse.cy + offset)


def _optional(row: dict, field: str) -> float | None:
    return None if row.get(field) in (None, "") else float(row[field])


def read_reference(path: Path) -> dict[str, Reference]:
    """The rows of a reference CSV (format in the module docstring) by name, in file order."""
    try:
        text = path.read_text()
    except OSError as error:
        raise BadReference(f"{path}: cannot read the reference CSV ({error.strerror})") from None
    reader = csv.DictReader(text.splitlines())
    missing = [field for field in REFERENCE_FIELDS if field not in (reader.fieldnames or ())]
    if missing:
        raise BadReference(
            f"{path}: header lacks {', '.join(missing)} (needs {','.join(REFERENCE_FIELDS)}[,confidence][,offset])"
        )
    rows = {}
    for line, row in enumerate(reader, start=2):
        try:
            values = [float(row[field]) for field in REFERENCE_FIELDS[1:]]
            confidence, offset = _optional(row, "confidence"), _optional(row, "offset")
        except (TypeError, ValueError):
            raise BadReference(
                f"{path}: line {line}: cx, cy, width, height, angle, confidence and offset must be numbers"
            ) from None
        if not all(math.isfinite(v) for v in values):
            raise BadReference(f"{path}: line {line}: the ellipse is not finite")
        if row["name"] in rows:
            raise BadReference(f"{path}: line {line}: {row['name']} is named twice")
        ellipse = Ellipse(*values) if min(values[2:4]) > 0 else None
        rows[row["name"]] = Reference(row["name"], ellipse, confidence, offset)
    if not rows:
        raise BadReference(f"{path}: no rows")
    return rows


def detect_named(folder: Path, names: set[str], stream: bool, detector_class=PupilDetector):
    """``{name: (pupil, (width, height))}`` for each image and video frame of ``folder`` that ``names`` holds.

    Images are detected from scratch; a video's frames by one detector in decode order when
    ``stream``, else each from scratch (only the named frames are then detected).
    """
    found = {}
    for path in sorted(folder.iterdir()):
        suffix = path.suffix.lower()
        if suffix in IMAGE_SUFFIXES and path.name in names:
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if image is None:
                raise BadReference(f"{path}: not a readable image")
            found[path.name] = (detector_class().detect(image), (image.shape[1], image.shape[0]))
        elif suffix in VIDEO_SUFFIXES and any(name.startswith(path.name + ":") for name in names):
            found.update(detect_video(path, names, stream, detector_class))
    return found


def detect_video(path: Path, names: set[str], stream: bool, detector_class=PupilDetector):
    """:func:`detect_named` for one video."""
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise BadReference(f"{path}: not a readable video")
    detector, found, index = detector_class(), {}, 0
    try:
        while True:
            ok, frame = capture.read()
            if not ok:
                return found
            name = f"{path.name}:{index}"
            if stream or name in names:
                if not stream:
                    detector.reset()
                pupil = detector.detect(frame)
                if name in names:
                    found[name] = (pupil, (frame.shape[1], frame.shape[0]))
            index += 1
    finally:
        capture.release()


def major_axis_angle(ellipse: Ellipse) -> float:
    """The major axis's direction in degrees, in [0, 180)."""
    return (ellipse.angle + (0.0 if ellipse.width >= ellipse.height else 90.0)) % 180.0


def compare(ours: Ellipse, size: tuple[int, int], reference: Reference) -> dict[str, float]:
    """Raw and convention-corrected centre distance, the axes' larger relative error, the major axes' angle."""
    theirs = reference.ellipse
    turn = abs(major_axis_angle(ours) - major_axis_angle(theirs)) % 180.0
    return {
        "dx": ours.cx - theirs.cx,
        "dy": ours.cy - theirs.cy,
        "raw": math.dist(ours.centre, theirs.centre),
        "corrected": math.dist(ours.centre, reference.corrected_centre(size)),
        "axes": max(abs(a / b - 1.0) for a, b in zip(sorted(ours.axes), sorted(theirs.axes))),
        "angle": min(turn, 180.0 - turn) if theirs.minor < 0.9 * theirs.major else math.nan,
    }


def _signed(scores: list[dict[str, float]], x: str, y: str) -> str:
    return f"({statistics.median(s[x] for s in scores):+.3f}, {statistics.median(s[y] for s in scores):+.3f})"


def _stat(values: list[float]) -> str:
    values = [v for v in values if not math.isnan(v)]
    if not values:
        return "—"
    return f"median {statistics.median(values):.3f}, 90th percentile {np.percentile(values, 90):.3f}"


def summarise(label: str, scores: list[dict[str, float]]) -> None:
    """Medians and 90th percentiles over ``scores``: ours against the reference (and the cross reference)."""
    if not scores:
        print(f"{label}: nothing compared")
        return
    raw = np.asarray([s["raw"] for s in scores])
    corrected = np.asarray([s["corrected"] for s in scores])
    print(
        f"{label}, {len(scores)} compared: ours–reference centre raw {_stat(list(raw))} px, with the pixel convention "
        f"undone {_stat(list(corrected))} px (within 0.3 px: raw {100 * np.mean(raw <= 0.3):.1f}%, corrected "
        f"{100 * np.mean(corrected <= 0.3):.1f}%; beyond 2 px {int(np.sum(corrected > 2.0))}; median ours − reference "
        f"(dx, dy) raw {_signed(scores, 'dx', 'dy')} px); axes' larger relative "
        f"error {_stat([s['axes'] for s in scores])}; major-axis angle (reference minor/major < 0.9) "
        f"{_stat([s['angle'] for s in scores])} deg",
        flush=True,
    )
    if "cross" in scores[0]:
        print(
            f"{label}: ours–cross reference centre (corrected) {_stat([s['cross'] for s in scores])} px; "
            f"reference–cross reference {_stat([s['between_raw'] for s in scores])} px raw, "
            f"{_stat([s['between'] for s in scores])} px both corrected (median reference raw − cross corrected "
            f"(dx, dy) {_signed(scores, 'between_dx', 'between_dy')} px)",
            flush=True,
        )


def load_pupil_module(path: Path):
    """Another ``pupil.py`` (e.g. a branch's, saved with ``git show BRANCH:glintmarkers/pipeline/pupil.py``) as a module."""
    spec = importlib.util.spec_from_file_location("pupil_under_test", path)
    if spec is None or spec.loader is None or not path.is_file():
        raise BadReference(f"{path}: not a Python file (--pupil-from)")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def score_rows(rows, cross, found, args, show: bool):
    """Scores of one detector's ``found`` pupils against the rows, grouped by video (or ``images``), and counts."""
    groups: dict[str, list[dict[str, float]]] = {}
    counts = {"unsure": 0, "disagree": 0, "missed": 0}
    for name, row in rows.items():
        pupil, size = found[name]
        other = None if cross is None else cross.get(name)
        if not row.usable(args.min_confidence) or (cross is not None and not (other and other.usable(args.min_confidence))):
            counts["unsure"] += 1
            continue
        between = None if other is None else math.dist(row.corrected_centre(size), other.corrected_centre(size))
        if between is not None and args.agree is not None and between > args.agree:
            counts["disagree"] += 1
            continue
        if pupil.ellipse is None or pupil.blink:
            counts["missed"] += 1
            if show:
                print(f"{name} {size[0]}×{size[1]}: ours none (confidence {pupil.confidence:.3f})")
            continue
        score = compare(pupil.ellipse, size, row)
        if other is not None:
            centre = other.corrected_centre(size)
            score.update(
                cross=compare(pupil.ellipse, size, other)["corrected"],
                between=between,
                between_raw=math.dist(row.ellipse.centre, centre),
                between_dx=row.ellipse.cx - centre[0],
                between_dy=row.ellipse.cy - centre[1],
            )
        groups.setdefault(name.split(":")[0] if ":" in name else "images", []).append(score)
        if show:
            e, r = pupil.ellipse, row.ellipse
            print(
                f"{name} {size[0]}×{size[1]}: ours ({e.cx:.2f}, {e.cy:.2f}) {e.minor:.1f}×{e.major:.1f} confidence "
                f"{pupil.confidence:.3f}; reference ({r.cx:.2f}, {r.cy:.2f}) {r.minor:.1f}×{r.major:.1f}; raw "
                f"{score['raw']:.3f} px, corrected {score['corrected']:.3f} px"
                + ("" if other is None else f"; cross {score['cross']:.3f} px, reference–cross {between:.3f} px")
            )
    return groups, counts


def bench_reference(args) -> int:
    folder = Path(args.images)
    csv_path = Path(args.reference) if args.reference else folder / "reference.csv"
    detectors = {"this tree": PupilDetector}
    try:
        if not folder.is_dir():
            raise BadReference(f"{folder}: not a folder (--images)")
        rows = read_reference(csv_path)
        cross = read_reference(Path(args.cross)) if args.cross else None
        if args.pupil_from:
            detectors[args.pupil_from] = load_pupil_module(Path(args.pupil_from)).PupilDetector
        found = {label: detect_named(folder, set(rows), args.stream, cls) for label, cls in detectors.items()}
    except BadReference as error:
        print(f"error: {error}")
        return 2
    absent = [name for name in rows if name not in found["this tree"]]
    if absent:
        print(f"error: {csv_path}: {len(absent)} rows name no image or frame in {folder}, e.g. {absent[0]}")
        return 2
    for label in detectors:
        groups, counts = score_rows(rows, cross, found[label], args, show=label == "this tree" and not args.quiet)
        print(
            f"[{label}] {len(rows)} reference rows ({csv_path}): {counts['unsure']} left out (no reference pupil or "
            f"its confidence below {args.min_confidence}"
            + (", in either reference, or no cross reference row" if cross else "")
            + ")"
            + ("" if args.agree is None else f", {counts['disagree']} where the references are over {args.agree} px apart")
            + f", {counts['missed']} where ours found no pupil or flagged a blink"
        )
        for group, scores in sorted(groups.items()):
            summarise(f"[{label}] {group}", scores)
        summarise(f"[{label}] all", [score for scores in groups.values() for score in scores])
    return 0


def bench_export(args) -> int:
    """Rendered open-eye frames as PNG and their true ellipses as a reference CSV (``truth.csv``, offset 0)."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    width, height = args.size
    lines = ["name,cx,cy,width,height,angle,offset"]
    for participant in range(args.participants):
        for index, (image, truth) in enumerate(rendered_stream(participant, (width, height), args.frames, args.condition)):
            if truth.blinking or truth.pupil.visible_fraction < 0.999:
                continue
            name = f"p{participant}-f{index:03d}.png"
            atomic_write_bytes(out / name, cv2.imencode(".png", image)[1].tobytes())
            e = truth.pupil.ellipse
            lines.append(f"{name},{e.cx:.4f},{e.cy:.4f},{e.width:.4f},{e.height:.4f},{e.angle:.4f},0")
    atomic_write_text(out / "truth.csv", "\n".join(lines) + "\n")
    print(f"{len(lines) - 1} open-eye frames ({width}×{height}, {args.condition}) and truth.csv written to {out}")
    return 0


def cpu_ms(run, *args) -> float:
    start = time.thread_time()
    run(*args)
    return 1000.0 * (time.thread_time() - start)


def bench_speed(args) -> int:
    frames = [to_grey(image) for image, _ in rendered_stream(0, (3840, 2160), args.frames, "clean")]
    stream, scratch = PupilDetector(), PupilDetector()

    def from_scratch(grey):
        scratch.reset()
        return scratch.detect(grey)

    times = {"blur": [], "pupil (stream)": [], "pupil (from scratch)": []}
    for grey in frames:
        times["blur"].append(cpu_ms(cv2.GaussianBlur, grey, (0, 0), 2.0))
        times["pupil (stream)"].append(cpu_ms(stream.detect, grey))
        times["pupil (from scratch)"].append(cpu_ms(from_scratch, grey))
    yardstick = statistics.median(times["blur"])
    for name, values in times.items():
        median = statistics.median(values)
        print(
            f"{name}: median {median:.2f} ms, 90th percentile {np.percentile(values, 90):.2f} ms, worst "
            f"{max(values):.2f} ms; {median / yardstick:.3f}× the blur ({len(values)} 4K frames, CPU time, one core)"
        )
    return 0


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not WIDTHxHEIGHT, e.g. 640x480") from None
    return width, height


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="bench", required=True)
    accuracy = sub.add_parser("accuracy", help="real fixture against PuRe; rendered frames against the true ellipse")
    accuracy.add_argument("--participants", type=int, default=3)
    accuracy.add_argument("--frames", type=int, default=30, help="consecutive frames per participant and resolution")
    accuracy.add_argument("--condition", default="realistic", choices=sorted(CONDITIONS), help="imaging condition")
    reference = sub.add_parser("reference", help="real images and video frames in a folder against a reference CSV")
    reference.add_argument("--images", required=True, help="folder of images and videos")
    reference.add_argument("--reference", help="reference CSV (default IMAGES/reference.csv; format in the docstring)")
    reference.add_argument(
        "--min-confidence", type=float, default=0.6, help="leave out rows whose reference confidence is below this"
    )
    reference.add_argument("--stream", action="store_true", help="feed each video's frames to one detector in order")
    reference.add_argument("--cross", help="a second reference CSV (e.g. another PuRe build, or the truth) to compare with")
    reference.add_argument(
        "--agree", type=float, help="leave out rows whose reference and cross reference centres are more than this apart (px)"
    )
    reference.add_argument("--pupil-from", help="also score another pupil.py (e.g. a branch's) on the same frames")
    reference.add_argument("--quiet", action="store_true", help="summaries only, no line per image or frame")
    export = sub.add_parser("export", help="rendered open-eye frames and their true ellipses as a reference CSV")
    export.add_argument("--out", required=True, help="folder to write the PNGs and truth.csv into")
    export.add_argument("--participants", type=int, default=2)
    export.add_argument("--frames", type=int, default=30)
    export.add_argument("--condition", default="realistic", choices=sorted(CONDITIONS), help="imaging condition")
    export.add_argument("--size", type=_size, default=(640, 480), help="WIDTHxHEIGHT (default 640x480)")
    speed = sub.add_parser("speed", help="the pupil stage on a 4K stream beside a full-frame blur")
    speed.add_argument("--frames", type=int, default=60)
    args = parser.parse_args(argv)
    benches = {"accuracy": bench_accuracy, "reference": bench_reference, "export": bench_export, "speed": bench_speed}
    return benches[args.bench](args)


if __name__ == "__main__":
    raise SystemExit(main())
