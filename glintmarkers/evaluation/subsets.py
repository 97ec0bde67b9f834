"""Four-corner subsets of the Study 1 board: the paper's marker-size table (12, 24 and 36 cm).

The paper solves planar PnP on only four glints of its 16-dot board (4×4, 12 cm pitch) to
simulate smaller markers. Here the detector's full-board result says which glint is which
patch: the board's patches projected with the reported raw pose land on the glints they made
(its reprojection error is a fraction of a pixel), so each glint goes to the nearest projected
patch. IPPE (:func:`~glintmarkers.pipeline.pose.solve_raw_pose`, the detector's own, with the
same sequential test between its two solutions over time) then runs on the subset's four corners.
Only ``planar`` records have poses in the camera frame to project with; others keep no board.

The subsets keep the orientation anchor (top-right) and grow from it: 36 cm uses rows/cols
0–3, 24 cm rows 0–2 × cols 1–3, 12 cm rows 0–1 × cols 2–3.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from glintmarkers.evaluation.records import FrameRecord, MarkerRecord
from glintmarkers.layout import MarkerLayout
from glintmarkers.optics import Camera
from glintmarkers.pipeline.pose import SolutionTracker, solve_raw_pose
from glintmarkers.pipeline.results import RawPose

#: Span (cm) → the subset's corner cells (row, col) on the 4×4 board.
SUBSETS_CM = {
    12: ((0, 2), (0, 3), (1, 2), (1, 3)),
    24: ((0, 1), (0, 3), (2, 1), (2, 3)),
    36: ((0, 0), (0, 3), (3, 0), (3, 3)),
}
#: A glint this far from every projected patch is not assigned, px.
ASSIGN_PX = 3.0


def assign_patches(marker: MarkerRecord, layout: MarkerLayout, camera: Camera) -> dict[tuple[int, int], tuple[float, float]]:
    """Cell (row, col) → glint pixel, by projecting the layout with the marker's raw pose."""
    if marker.rotation is None or marker.translation_m is None or not marker.glints:
        return {}
    patches = layout.patches()
    obj = np.array([[p.x / 1000.0, p.y / 1000.0, 0.0] for p in patches])
    projected = camera.project(obj @ np.asarray(marker.rotation).T + np.asarray(marker.translation_m))
    glints = np.asarray(marker.glints, float)
    distances = np.linalg.norm(projected[:, None, :] - glints[None, :, :], axis=2)
    out = {}
    for k, p in enumerate(patches):
        j = int(distances[k].argmin())
        if distances[k, j] <= ASSIGN_PX and int(distances[:, j].argmin()) == k:
            out[(p.row, p.col)] = tuple(glints[j])
    return out


def subset_marker(marker: MarkerRecord, pose: RawPose) -> MarkerRecord:
    """``marker`` with its raw pose replaced by a subset's (calibrated fields cleared)."""
    return MarkerRecord(
        marker.id, marker.gazed, marker.centroid, marker.glints, pose.error_px, pose.rotation, pose.translation_m, None, None
    )


def subset_records(records: list[FrameRecord], layout: MarkerLayout, camera: Camera, span_cm: int) -> list[FrameRecord]:
    """The recording's results with the board's raw pose re-solved on one four-corner subset.

    Frames where the board or one of the subset's corners is missing lose the board; the
    choice between IPPE's two solutions is the detector's sequential test over the subset's poses.
    """
    cells = SUBSETS_CM[span_cm]
    patches = {(p.row, p.col): p for p in layout.patches()}
    obj = np.array([[patches[c].x / 1000.0, patches[c].y / 1000.0, 0.0] for c in cells])
    tracker = SolutionTracker()
    out = []
    for record in records:
        markers = []
        for marker in record.markers:
            if marker.id != layout.id:
                markers.append(marker)
                continue
            found = assign_patches(marker, layout, camera)
            if not all(c in found for c in cells):
                continue
            pose = solve_raw_pose(obj, np.array([found[c] for c in cells]), camera, tracker, record.t)
            if pose is not None:
                markers.append(subset_marker(marker, pose))
        out.append(replace(record, markers=tuple(markers)))
    return out
