"""Drawing a frame's findings on the frame: pupil, gaze point, glints, marker IDs (for videos and viewers)."""

from __future__ import annotations

import cv2
import numpy as np

from glintmarkers.pipeline.results import FrameResult


def draw_overlay(frame: np.ndarray, result: FrameResult, max_width: int = 1920) -> np.ndarray:
    """A BGR copy of ``frame`` at most ``max_width`` wide with the frame's findings drawn on it.

    The pupil region is also shown enlarged in the top-right corner, where the glints of a
    marker 2–4 m away (a few tens of pixels in a 4K frame) can be told apart.
    """
    image = frame if frame.ndim == 3 else cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    scale = min(1.0, max_width / image.shape[1])
    out = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) if scale < 1 else image.copy()
    _draw_findings(out, result, scale, (0.0, 0.0), labels=False)
    e = result.pupil.ellipse
    if e is not None and not result.blink:
        half = 0.6 * e.major
        x0, y0 = max(0, int(e.cx - half)), max(0, int(e.cy - half))
        x1, y1 = min(image.shape[1], int(e.cx + half)), min(image.shape[0], int(e.cy + half))
        side = out.shape[0] // 2
        if x1 > x0 and y1 > y0:
            zoom = side / max(x1 - x0, y1 - y0)
            inset = cv2.resize(image[y0:y1, x0:x1], None, fx=zoom, fy=zoom, interpolation=cv2.INTER_LINEAR)
            _draw_findings(inset, result, zoom, (x0, y0), labels=True)
            h, w = inset.shape[:2]
            out[:h, out.shape[1] - w :] = inset
            cv2.rectangle(out, (out.shape[1] - w, 0), (out.shape[1] - 1, h - 1), (255, 255, 255), 1)
    status = f"t={result.t:.2f}s  gazed={result.gazed_id}  voted={result.gazed_id_voted}" + ("  BLINK" if result.blink else "")
    thick = max(1, round(out.shape[1] / 1280))
    cv2.putText(
        out, status, (10, out.shape[0] - 12 * thick), cv2.FONT_HERSHEY_SIMPLEX, 0.6 * thick, (255, 255, 255), thick, cv2.LINE_AA
    )
    return out


def _draw_findings(image: np.ndarray, result: FrameResult, scale: float, origin: tuple[float, float], *, labels: bool) -> None:
    """Draw the pupil, gaze point, glints and IDs of ``result`` on ``image`` (frame px → image px)."""
    thick = max(1, round(image.shape[1] / 640))

    def at(xy: tuple[float, float]) -> tuple[int, int]:
        return (round((xy[0] - origin[0] + 0.5) * scale - 0.5), round((xy[1] - origin[1] + 0.5) * scale - 0.5))

    e = result.pupil.ellipse
    if e is not None:
        colour = (0, 0, 255) if result.blink else (0, 255, 0)
        cv2.ellipse(image, (at(e.centre), (e.width * scale, e.height * scale), e.angle), colour, thick, cv2.LINE_AA)
    if result.gaze_point is not None:
        cv2.drawMarker(image, at(result.gaze_point), (255, 255, 0), cv2.MARKER_CROSS, 10 * thick, thick)
    for m in result.markers:
        colour = (0, 200, 255) if m.gazed else (255, 128, 0)
        for g in m.glints:
            cv2.circle(
                image, at(g), max(2, round(0.6 * scale)) if labels else thick, colour, -1 if not labels else thick, cv2.LINE_AA
            )
        if labels:
            x = max(at(g)[0] for g in m.glints)
            y = min(at(g)[1] for g in m.glints)
            cv2.putText(
                image,
                str(m.id),
                (x + 4 * thick, y + 4 * thick),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.45 * thick,
                colour,
                thick,
                cv2.LINE_AA,
            )
