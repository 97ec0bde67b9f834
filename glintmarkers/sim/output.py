"""Writing rendered sessions to disk: video or numbered PNGs, ``truth.jsonl``, ``rig.yaml``, and a
contact sheet with the true glint positions marked.

:func:`write_session` is what ``glint-markers simulate`` runs; it checks every output path before
rendering (nothing is overwritten without ``overwrite=True``), writes each file atomically, and
commits them all only after the last frame has rendered.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from glintmarkers.errors import GlintError, UsageError
from glintmarkers.fileio import AtomicOutput, atomic_write_bytes, atomic_write_text
from glintmarkers.optics import Rig
from glintmarkers.sim.participants import Participant
from glintmarkers.sim.render import RenderSettings, render_session
from glintmarkers.sim.scene import Scene
from glintmarkers.sim.truth import FrameTruth, truth_header, truth_line

VIDEO_NAME = "eye.mp4"
TRUTH_NAME = "truth.jsonl"
RIG_NAME = "rig.yaml"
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
    as_frames: bool = False,
    preview: str | os.PathLike[str] | None = None,
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> SessionOutput:
    """Render every frame of ``scene`` and write the session into ``folder`` (created if missing).

    Every output is checked before the first frame is rendered (folders, the overwrite rule).
    Frames and the video go to temporary files that are committed, with ``truth.jsonl``,
    ``rig.yaml`` and the preview, only once the whole session has rendered; an error or Ctrl-C
    leaves none of this run's files behind.
    """
    folder = Path(folder)
    count = scene.frame_count
    if count < 1:
        raise UsageError(f"{scene.name}: the session has no frames (duration {scene.duration_s} s at {scene.fps} fps)")
    if settings.bit_depth == 16 and not as_frames:
        raise UsageError("16-bit frames need --frames (MP4 video is 8-bit)")
    created = not folder.exists()
    _check_targets(folder, count, as_frames, None if preview is None else Path(preview), overwrite)
    video: tuple[cv2.VideoWriter, AtomicOutput] | None = None
    lines = [json.dumps(_header(scene, person, rig, count))]
    frames: list[AtomicOutput] = []
    sheet = []
    picks = set(np.linspace(0, count - 1, min(PREVIEW_FRAMES, count)).round().astype(int).tolist())

    def sink(image: np.ndarray, index: int) -> None:
        if as_frames:
            output = AtomicOutput(folder / frame_name(index), overwrite=overwrite)
            frames.append(output)
            output.temp.write_bytes(_png(image, f"{folder / frame_name(index)}"))
        else:
            video[0].write(image)

    try:
        if not as_frames:
            video = _open_video(folder, scene.fps, rig.camera.width, rig.camera.height, overwrite)
        # Encoding runs in a worker thread (OpenCV releases the GIL), overlapping the next render.
        with ThreadPoolExecutor(max_workers=1) as pool:
            pending: deque = deque()
            for image, truth in render_session(scene, rig, seed, appearance=person.appearance, settings=settings):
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
        sheet_png = None if preview is None else _png(contact_sheet(sheet), str(preview))
        if video is not None:
            video[0].release()
            video_path = video[1].commit()
        else:
            video_path = None
        frame_files = tuple(output.commit() for output in frames)
    except BaseException:
        if video is not None:
            video[0].release()
            video[1].discard()
        for output in frames:
            output.discard()
        if created:
            with contextlib.suppress(OSError):
                folder.rmdir()  # only if this run made it and it is still empty
        raise
    truth_path = atomic_write_text(folder / TRUTH_NAME, "\n".join(lines) + "\n", overwrite=True)
    rig_path = rig.to_yaml(folder / RIG_NAME, overwrite=True)
    preview_path = None if sheet_png is None else atomic_write_bytes(preview, sheet_png, overwrite=True)
    return SessionOutput(folder, count, video_path, frame_files, truth_path, rig_path, preview_path)


def _check_targets(folder: Path, count: int, as_frames: bool, preview: Path | None, overwrite: bool) -> None:
    """Refuse, before any rendering, outputs that could not be written."""
    if folder.exists() and not folder.is_dir():
        raise GlintError(f"{folder}: exists and is not a folder")
    if preview is not None:
        parent = preview.parent if str(preview.parent) else Path(".")
        if not parent.is_dir() and parent.resolve() != folder.resolve():
            raise GlintError(f"{preview}: folder {parent} does not exist")
        if preview.is_dir():
            raise GlintError(f"{preview}: is a folder, not a file")
    targets = [folder / TRUTH_NAME, folder / RIG_NAME]
    targets += [folder / frame_name(i) for i in range(count)] if as_frames else [folder / VIDEO_NAME]
    if preview is not None:
        targets.append(preview)
    if not overwrite:
        existing = [t for t in targets if t.exists()]
        if existing:
            raise GlintError(f"{existing[0]}: already exists; use --force to overwrite it")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise GlintError(f"{folder}: cannot create the folder ({error.strerror})") from None


def _png(image: np.ndarray, what: str) -> bytes:
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise GlintError(f"{what}: OpenCV could not encode this image as PNG")
    return data.tobytes()


def _open_video(folder: Path, fps: float, width: int, height: int, overwrite: bool) -> tuple[cv2.VideoWriter, AtomicOutput]:
    output = AtomicOutput(folder / VIDEO_NAME, overwrite=overwrite)
    writer = cv2.VideoWriter(str(output.temp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (width, height), False)
    if not writer.isOpened():
        output.discard()
        raise GlintError(f"{folder / VIDEO_NAME}: OpenCV cannot write MP4 (mp4v) here; use --frames for PNGs")
    return writer, output


def _header(scene: Scene, person: Participant, rig: Rig, count: int) -> dict:
    header = truth_header(scene.name, person.number, scene.fps, count)
    header["eye"] = asdict(rig.eye)
    header["appearance"] = asdict(person.appearance)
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
