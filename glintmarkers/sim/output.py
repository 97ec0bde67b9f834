"""Writing rendered sessions to disk: video or numbered PNGs, ``truth.jsonl``, ``rig.yaml``, and a
contact sheet with the true glint positions marked.

:func:`write_session` is what ``glint-markers simulate`` runs; it checks every output path before
rendering (nothing is overwritten without ``overwrite=True``), renders into a hidden staging
folder and moves the whole session into place only after the last frame
(:class:`~glintmarkers.fileio.StagedFiles`): a new output folder appears complete or not at all,
even if the process is killed.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from glintmarkers.errors import GlintError, UsageError
from glintmarkers.fileio import StagedFiles, block_stop_signals, held_signals
from glintmarkers.optics import Rig
from glintmarkers.sim.participants import Appearance, Participant
from glintmarkers.sim.render import RenderSettings, render_session
from glintmarkers.sim.scene import Scene
from glintmarkers.sim.truth import FrameTruth, truth_header, truth_line

VIDEO_NAME = "eye.mp4"
TRUTH_NAME = "truth.jsonl"
RIG_NAME = "rig.yaml"
#: The longest session written: 4 hours at 15 fps.
MAX_SESSION_FRAMES = 216_000
#: Frames on a contact sheet, and the size of each tile.
PREVIEW_FRAMES = 12
PREVIEW_TILE = (480, 270)


@dataclass(frozen=True)
class SessionOutput:
    """What :func:`write_session` wrote."""

    folder: Path
    frames: int
    video: Path | None
    frame_files: tuple[Path, ...]
    truth: Path
    rig: Path
    preview: Path | None


def frame_name(index: int) -> str:
    return f"frame-{index:06d}.png"


def write_session(
    scene: Scene,
    rig: Rig,
    person: Participant,
    folder: str | os.PathLike[str],
    *,
    seed: int = 0,
    settings: RenderSettings = RenderSettings(),
    appearance: Appearance | None = None,
    as_frames: bool = False,
    preview: str | os.PathLike[str] | None = None,
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
    inputs: tuple[tuple[str, str | os.PathLike[str]], ...] = (),
) -> SessionOutput:
    """Render every frame of ``scene`` and write the session into ``folder`` (created if missing).

    ``appearance`` defaults to the participant's (``glintmarkers.sim.realism.apply_conditions``
    gives one with its lashes over the cornea). Every output is checked before the first frame
    is rendered (folders, the overwrite rule, no output that is one of ``inputs``, pairs of a label and a path such as ``("--rig", path)``).
    Everything is written into a hidden staging folder and moved into place as a set once the
    whole session has rendered; an error, Ctrl-C or SIGTERM leaves none of this run's files
    behind, and a new ``folder`` appears complete even when the process is killed.
    """
    folder = Path(folder)
    count = scene.frame_count
    if count < 1:
        raise UsageError(f"{scene.name}: the session has no frames (duration {scene.duration_s:g} s at {scene.fps:g} fps)")
    if count > MAX_SESSION_FRAMES:
        raise UsageError(
            f"{scene.name}: {count} frames ({scene.duration_s:g} s at {scene.fps:g} fps) is more than the "
            f"{MAX_SESSION_FRAMES} a session holds; shorten --seconds"
        )
    if settings.bit_depth == 16 and not as_frames:
        raise UsageError("16-bit frames need --frames (MP4 video is 8-bit)")
    preview = None if preview is None else Path(preview)
    _check_folders(folder, preview)
    media = [folder / frame_name(i) for i in range(count)] if as_frames else [folder / VIDEO_NAME]
    targets = [*media, folder / TRUTH_NAME, folder / RIG_NAME] + ([preview] if preview is not None else [])
    with StagedFiles(targets, overwrite=overwrite, inputs=inputs) as staged:
        video = None if as_frames else _open_video(staged.path(folder / VIDEO_NAME), folder / VIDEO_NAME, scene.fps, rig)
        appearance = person.appearance if appearance is None else appearance
        lines = [json.dumps(session_header(scene, person.number, rig, appearance, count))]
        sheet = []
        picks = set(np.linspace(0, count - 1, min(PREVIEW_FRAMES, count)).round().astype(int).tolist())

        def sink(image: np.ndarray, index: int) -> None:
            if as_frames:
                staged.write_bytes(folder / frame_name(index), _png(image, f"{folder / frame_name(index)}"))
            else:
                video.write(image)

        try:
            # Encoding runs in a worker thread (OpenCV releases the GIL), overlapping the next render.
            with _encoder() as pool:
                pending: deque = deque()
                for image, truth in render_session(scene, rig, seed, appearance=appearance, settings=settings):
                    with held_signals():  # a stop inside submit could leave the thread it starts unjoined
                        pending.append(pool.submit(sink, image, truth.frame))
                    while len(pending) > 2:
                        pending.popleft().result()
                    lines.append(truth_line(truth))
                    if truth.frame in picks and preview is not None:
                        sheet.append(_tile(image, truth))
                    if progress is not None:
                        progress(truth.frame + 1, count)
                while pending:
                    pending.popleft().result()
        finally:
            if video is not None:
                video.release()
        staged.write_bytes(folder / TRUTH_NAME, ("\n".join(lines) + "\n").encode("utf-8"))
        rig.to_yaml(staged.path(folder / RIG_NAME), overwrite=True)
        if preview is not None:
            staged.write_bytes(preview, _png(contact_sheet(sheet), str(preview)))
        staged.commit()
    return SessionOutput(
        folder,
        count,
        None if as_frames else folder / VIDEO_NAME,
        tuple(media) if as_frames else (),
        folder / TRUTH_NAME,
        folder / RIG_NAME,
        preview,
    )


@contextlib.contextmanager
def _encoder() -> Iterator[ThreadPoolExecutor]:
    """The one worker thread that encodes frames behind the render, joined before the block ends.

    A stop (SIGTERM, Ctrl-C) unwinds the main thread from wherever it is. Had it landed inside
    ``submit`` (after the worker thread started, before the pool registered it) the pool's own
    exit would not wait for that thread: the main thread released the video writer while the
    thread was still inside ``VideoWriter.write``, a segmentation fault, and in ``--frames`` mode
    the thread went on encoding and writing into the staging folder being removed. So the
    caller submits with stop signals held (:func:`~glintmarkers.fileio.held_signals`), and this
    exit cancels the frames still queued and joins the thread with stop signals held: a stop
    waits at most for the frame being encoded. The thread blocks stop signals itself, so the
    kernel never hands it one (Python acts on signals in the main thread only).
    """
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="glintmarkers-encode", initializer=block_stop_signals)
    try:
        yield pool
    finally:
        with held_signals():
            pool.shutdown(wait=True, cancel_futures=True)


def _check_folders(folder: Path, preview: Path | None) -> None:
    """Refuse, before any rendering, folders that could not hold the outputs."""
    if folder.exists() and not folder.is_dir():
        raise GlintError(f"{folder}: exists and is not a folder")
    if preview is not None:
        parent = preview.parent if str(preview.parent) else Path(".")
        if not parent.is_dir() and os.path.abspath(parent) != os.path.abspath(folder):
            raise GlintError(f"{preview}: folder {parent} does not exist")
        if preview.is_dir():
            raise GlintError(f"{preview}: is a folder, not a file")


def _png(image: np.ndarray, what: str) -> bytes:
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise GlintError(f"{what}: OpenCV could not encode this image as PNG")
    return data.tobytes()


def _open_video(staged: Path, target: Path, fps: float, rig: Rig) -> cv2.VideoWriter:
    """An MP4 writer on the staged file of ``target`` (messages name ``target``)."""
    writer = cv2.VideoWriter(
        str(staged), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (rig.camera.width, rig.camera.height), False
    )
    if not writer.isOpened():
        raise GlintError(f"{target}: OpenCV cannot write MP4 (mp4v) here; use --frames for PNGs")
    return writer


def session_header(scene: Scene, participant: int, rig: Rig, appearance: Appearance, count: int) -> dict:
    """The first line of a session's ``truth.jsonl``: scenario, participant, eye, appearance,
    image size, markers, blinks and (Study 2) the announced trials."""
    header = truth_header(scene.name, participant, scene.fps, count)
    header["eye"] = asdict(rig.eye)
    header["appearance"] = asdict(appearance)
    header["image_size"] = [rig.camera.width, rig.camera.height]
    header["markers"] = [
        {"id": t.layout.id, "code": t.layout.code, "grid": t.layout.grid, "name": t.layout.name, "pitch_mm": t.layout.pitch}
        for t in scene.markers
    ]
    header["blinks_s"] = list(scene.blinks_s)
    if scene.trials:
        header["trials"] = [{"onset_s": t, "marker_id": m} for t, m in scene.trials]
    return header


def _tile(image: np.ndarray, truth: FrameTruth) -> np.ndarray:
    """A crop around the pupil, scaled to the tile size, with the true glints circled
    (green visible, red hidden) and the frame number."""
    img8 = image if image.dtype == np.uint8 else (image >> 8).astype(np.uint8)
    h, w = img8.shape
    tw, th = PREVIEW_TILE
    crop_w = min(w, max(tw, w // 4))
    crop_h = min(h, crop_w * th // tw)
    cx, cy = truth.pupil.ellipse.centre
    x0 = int(np.clip(cx - crop_w / 2, 0, w - crop_w))
    y0 = int(np.clip(cy - crop_h / 2, 0, h - crop_h))
    tile = cv2.resize(img8[y0 : y0 + crop_h, x0 : x0 + crop_w], (tw, th), interpolation=cv2.INTER_AREA)
    tile = cv2.cvtColor(tile, cv2.COLOR_GRAY2BGR)
    k = tw / crop_w
    for marker in truth.markers:
        for g in marker.glints:
            if not np.all(np.isfinite(g.pixel)):
                continue
            p = (int(round((g.pixel[0] - x0) * k * 16)), int(round((g.pixel[1] - y0) * k * 16)))
            colour = (0, 200, 0) if g.visible else (0, 0, 230)
            cv2.circle(tile, p, 4 * 16, colour, 1, cv2.LINE_AA, 4)
    label = f"#{truth.frame}  t={truth.time_s:.2f}s" + ("  blink" if truth.blinking else "")
    cv2.putText(tile, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return tile


def contact_sheet(tiles: list[np.ndarray], columns: int = 4) -> np.ndarray:
    """Tiles in a grid, left to right, top to bottom."""
    if not tiles:
        raise GlintError("contact sheet: no frames")
    th, tw = tiles[0].shape[:2]
    rows = -(-len(tiles) // columns)
    sheet = np.zeros((rows * th, min(columns, len(tiles)) * tw, 3), np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, columns)
        sheet[r * th : (r + 1) * th, c * tw : (c + 1) * tw] = tile
    return sheet
