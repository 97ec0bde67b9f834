"""Fitting per-user calibrations from recordings with known marker poses.

The runtime applies a calibration (:mod:`glintmarkers.pipeline.calibration`); this package fits
one. It reads the detector's results and the truth they are fitted against (the renderer's
``truth.jsonl`` or a CSV of marker poses, :mod:`~glintmarkers.calibrate.truth`), selects frames
with the paper's prefix protocol (:class:`Protocol`), and fits

- the paper's calibration of ``planar`` poses (:mod:`~glintmarkers.calibrate.paper`): shared
  parts across users with :func:`fit_shared`, a user's parts with :func:`fit_user`;
- the model-based calibration of ``cornea`` poses and the gaze offset
  (:mod:`~glintmarkers.calibrate.model`), in :func:`fit_user` too.

A typical use (``glint-markers calibrate`` does this)::

    from glintmarkers.calibrate import Recording, fit_user, read_truth_file
    recording = Recording(results, read_truth_file("truth.jsonl"), calibrates_orientation=True)
    calibration, report = fit_user([recording], library=library, model=EyeRig.from_rig(rig), user="alice")
    save_calibration(calibration, "user.json")
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace

from glintmarkers.calibrate.model import fit_eye_model, fit_gaze_offset
from glintmarkers.calibrate.paper import fit_shared_model, fit_user_planar
from glintmarkers.calibrate.recordings import (
    Protocol,
    Recording,
    Sample,
    calibration_samples,
    pose_stage,
    report_with,
    repose,
    samples,
    scored_samples,
)
from glintmarkers.calibrate.score import PoseScore, score_recordings
from glintmarkers.calibrate.truth import MarkerPoseTruth, Truth, TruthFrame, read_truth_file
from glintmarkers.errors import GlintError
from glintmarkers.library import LayoutLibrary
from glintmarkers.pipeline.calibration import SharedModel, UserCalibration, default_shared_model
from glintmarkers.pipeline.cornea import EyeRig
from glintmarkers.pipeline.pose import PoseParams

#: The parts :func:`fit_user` can fit.
PARTS = ("gaze", "planar", "cornea")


def with_method(
    recordings: Sequence[Recording],
    method: str,
    *,
    library: LayoutLibrary,
    model: EyeRig,
    params: PoseParams | None = None,
    calibration: UserCalibration | None = None,
) -> list[Recording]:
    """The recordings with their poses measured by ``method`` and reported with ``calibration``.

    Only the pose stage runs again, on the glints and patches every result keeps; a recording
    already holding ``method``'s poses is returned as it is when no calibration is given. With a
    calibration that has an eye fit, the ``cornea`` pose uses the fitted eye instead of ``model``.
    """
    rig = model if calibration is None or calibration.eye is None else calibration.eye.rig(model.camera)
    out = []
    for recording in recordings:
        methods = {m.pose.method for r in recording.results for m in r.markers if m.pose is not None}
        if methods <= {method} and (calibration is None or method == "planar"):
            # The planar poses do not depend on a calibration: only what they report changes.
            out.append(recording if calibration is None else report_with(recording, calibration))
        else:
            out.append(repose(recording, library, pose_stage(method, rig, rig.camera, params), calibration))
    return out


def fit_shared(
    users: Mapping[str, Sequence[Recording]],
    *,
    library: LayoutLibrary,
    model: EyeRig | Mapping[str, EyeRig] | None,
    protocol: Protocol = Protocol(),
    name: str = "shared",
    params: PoseParams | None = None,
    mirrored: bool = True,
) -> SharedModel:
    """The paper's shared parts (α, f) from several users' recordings (planar poses are
    measured from the kept glints when the results hold ``cornea`` poses). ``model`` is the
    eye/rig model the planar choice scores through (one for all users, or one per user)."""
    planar = {
        user: with_method(recs, "planar", library=library, model=_model_of(model, user), params=params)
        for user, recs in users.items()
    }
    return fit_shared_model(planar, protocol, name=name, mirrored=mirrored)


def fit_user(
    recordings: Sequence[Recording],
    *,
    library: LayoutLibrary,
    model: EyeRig | None,
    shared: SharedModel | None = None,
    protocol: Protocol = Protocol(),
    user: str | None = None,
    params: PoseParams | None = None,
    parts: Sequence[str] = PARTS,
    mirrored: bool = True,
    model_frames: int = 60,
) -> tuple[UserCalibration, dict]:
    """One user's calibration from their recordings with known truth, and the fit's report.

    Parameters
    ----------
    recordings : sequence of Recording
        The user's sessions; the paper's protocol takes orientation from the prefix of the one
        with ``calibrates_orientation`` and distance from the prefix of each with
        ``calibrates_distance``.
    library : LayoutLibrary
        The markers (patch coordinates for re-posing and the model fit).
    model : EyeRig or None
        The nominal eye/rig model (``EyeRig.from_rig``); needed by the ``cornea`` part and by
        the gaze offset's projection.
    shared : SharedModel or None
        The shared parts for the ``planar`` part (default: the bundled model).
    parts : sequence of str
        Which of ``"gaze"``, ``"planar"``, ``"cornea"`` to fit; a part without usable frames is
        left ``None`` (and so reports ``null``), never an identity.
    model_frames : int
        At most this many calibration frames (evenly spread) enter the eye model's least squares.

    Returns
    -------
    (UserCalibration, dict)
        The calibration and a report of each part's frames and residuals.
    """
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        raise GlintError(f"calibration: unknown part {unknown[0]!r}; parts are {', '.join(PARTS)}")
    params = params or PoseParams()
    report: dict = {"protocol": {"orientation_s": list(protocol.orientation), "distance_s": list(protocol.distance)}}
    calibration = UserCalibration(user=user, mirrored=mirrored)
    if "planar" in parts:
        shared = shared or default_shared_model()
        planar = with_method(recordings, "planar", library=library, model=model, params=params)
        calibration, report["planar"] = fit_user_planar(planar, shared, protocol, mirrored=mirrored)
        calibration = replace(calibration, user=user)
    if "cornea" in parts:
        if model is None:
            raise GlintError("calibration: the cornea part needs an eye/rig model")
        items = _unique(
            calibration_samples(recordings, protocol, "orientation") + calibration_samples(recordings, protocol, "distance")
        )
        layouts = {layout.id: layout for layout in library.layouts}
        fitted, report["cornea"] = fit_eye_model(
            items, layouts, model, params=params.cornea, noise_px=max(params.glint_noise_px, 0.05), max_frames=model_frames
        )
        from glintmarkers.pipeline.calibration import EyeFit

        calibration = replace(calibration, eye=EyeFit.of(fitted))
    if "gaze" in parts:
        gaze_items = calibration_samples(recordings, protocol, "orientation") or calibration_samples(
            recordings, protocol, "distance"
        )
        gaze_model = model if calibration.eye is None or model is None else calibration.eye.rig(model.camera)
        offset, report["gaze"] = fit_gaze_offset(gaze_items, gaze_model, params.cornea)
        calibration = replace(calibration, gaze_offset_px=offset)
    return replace(calibration, fit=report), report


def _unique(items: list[Sample]) -> list[Sample]:
    seen, out = set(), []
    for s in items:
        key = (s.recording, s.index, s.marker.id)
        if key not in seen:
            seen.add(key)
            out.append(s)
    return out


def _model_of(model, user: str) -> EyeRig | None:
    if model is None or isinstance(model, EyeRig):
        return model
    return model.get(user)


__all__ = [
    "PARTS",
    "MarkerPoseTruth",
    "PoseScore",
    "Protocol",
    "Recording",
    "Sample",
    "Truth",
    "TruthFrame",
    "calibration_samples",
    "fit_eye_model",
    "fit_gaze_offset",
    "fit_shared",
    "fit_user",
    "read_truth_file",
    "report_with",
    "repose",
    "samples",
    "score_recordings",
    "scored_samples",
    "with_method",
]
