"""Orientation and distance on the Study 1 and Study 3 replicas: the paper's planar pose with its
calibration against the model-based pose through the cornea, scored as the paper scores them.

Subcommands (one command each):

- ``study1``: 10 simulated participants (0–9), six 60 s sessions each (2, 3, 4 m × head aligned /
  turned 20°), the 4×4 board sweeping. The paper's protocol: orientation calibrated on the first
  10 s of the 2 m head-aligned session, distance on the first 5 s at each distance (head
  aligned); calibration frames, and for orientation the next 5 s, are not scored. ``planar``:
  the paper's calibration, shared parts (α, f) fitted leave-one-participant-out; ``cornea``: the
  model-based pose before and after its per-user model calibration. Orientation MAE per distance
  (head aligned and offset), distance MAE and R² (both head conditions), for the full board and
  the four-corner subsets (``--subsets``), each beside the paper's figures; the share of frames
  with |yaw| or |pitch| ≥ 10° in which the kept IPPE solution is the nearer one, for the
  sequential test, the detector's former continuity rule and the lower-error-per-frame rule;
  the sign of yaw at 3 m before calibration.
- ``study3``: participants 10–15, gaze held 10° and 20° beside the board (calibrated on the 10°
  sessions, the paper's protocol), cornea and planar, distance pooled over both offsets.
- ``turned-start``: sessions starting with the board at yaw ±30° (issue 18, mechanism 4): the
  share in which the kept solution is the nearer one on every frame from 1 s to 3 s with |yaw|
  or |pitch| ≥ 10°, and on the first frame.
- ``speed``: cost of the pose stage per marker per frame, ``cornea`` against ``planar``: the variants
  take turns on every frame and each frame keeps its quietest of five passes, so a shared
  machine's load hits them alike and the ratio is measured in one run.
- ``stream --against OTHER``: the detector on the ``bench_pipeline.py speed`` stream (Study 2, six
  3×3 markers at 2 m, 120 rendered 4K frames), with this tree's code and with the package under
  ``OTHER`` (a directory holding another version's ``glintmarkers``, e.g. main's from
  ``git archive main glintmarkers | tar -x -C OTHER``), run in a second process: the largest
  difference of every reported marker field (IDs, glints, the pose and its alternative,
  covariance, confidence, yaw/pitch/roll, distance) and the tracked frames' pose-stage median of
  each (CPU time, the two runs minutes apart; ``bench_pipeline.py speed`` times them in turns).
- ``default-model``: fit the bundled shared model (``templates/calibration/shared-model.json``)
  on simulated participants 100–109 (disjoint from the benchmark's).

By default the glints are simulated (``glintmarkers.sim.glintlevel``: exact optics, 0.02 px
noise, what the detector reaches on rendered frames); ``--rendered`` renders every ``--step``-th
4K frame and runs the whole detector instead (the ``cornea`` run; ``planar`` re-poses its glints).

Run::

    python benchmarks/bench_pose.py study1 --participants 10 [--rendered --step 3] [--subsets full,24]
    python benchmarks/bench_pose.py study3 [--rendered --step 3]
    python benchmarks/bench_pose.py turned-start --sessions 40 [--rendered]
    python benchmarks/bench_pose.py speed
    python benchmarks/bench_pose.py stream --against OTHER [--frames 120]
    python benchmarks/bench_pose.py default-model -o templates/calibration/shared-model.json
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import sys
import time
import zlib
from collections import defaultdict
from dataclasses import dataclass, replace

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2
import numpy as np

from glintmarkers.bundled import open_library
from glintmarkers.calibrate import PoseScore, Protocol, Recording, fit_shared, fit_user, repose, with_method
from glintmarkers.calibrate.recordings import pose_stage
from glintmarkers.calibrate.truth import truth_from_frames
from glintmarkers.evaluation.glintlevel import glint_level_recording
from glintmarkers.frames import angles_from_rotation, rotation_angle_deg, rotation_mean, so3_exp
from glintmarkers.optics import Rig
from glintmarkers.pipeline.calibration import save_shared_model
from glintmarkers.pipeline.cornea import EyeRig
from glintmarkers.pipeline.pose import MIRROR_TURN, PoseParams
from glintmarkers.sim import study1, study3
from glintmarkers.sim.scenarios import turned_start

cv2.setNumThreads(1)
BOARD = open_library("paper-board-4x4")
#: Four-corner subsets of the 4×4 board (patch indices by (row, col)), by span in cm.
SUBSET_CELLS = {
    "full": None,
    "36": ((0, 0), (0, 3), (3, 0), (3, 3)),
    "24": ((0, 1), (0, 3), (2, 1), (2, 3)),
    "12": ((0, 2), (0, 3), (1, 2), (1, 3)),
}
#: The paper's figures (Study 1: 24 cm layout, head aligned unless said; Table: four-corner subsets).
PAPER = {
    "aligned": {"roll": "≈ 3", "pitch": "9–10", "yaw": {2.0: "7.6", 3.0: "9.7", 4.0: "9.4"}},
    "offset": {"roll": "≈ 7", "pitch": "≈ 12", "yaw": {2.0: "12.8", 3.0: "–", 4.0: "13.3"}},
    "distance": {"mae": "0.120", "r2": "0.955"},
    "table": {"12": (3.64, 10.23, 10.33, 0.124), "24": (3.28, 9.16, 8.90, 0.120), "36": (3.01, 8.90, 8.25, 0.116)},
    "study3": {"20": "roll 5.6–7.2, pitch ≈ 12, yaw 11.7 (2 m) → 14.6 (4 m)", "distance": "MAE 0.143 m, R² 0.924"},
}
DISTANCES = (2.0, 3.0, 4.0)


def patch_indices(cells) -> tuple[int, ...] | None:
    if cells is None:
        return None
    layout = BOARD.layouts[0]
    index = {(p.row, p.col): i for i, p in enumerate(layout.patches())}
    return tuple(index[c] for c in cells)


# --------------------------------------------------------------------------------------------
# Sessions
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Session:
    participant: int
    distance_m: float
    condition: float  # head turn (Study 1) or gaze offset (Study 3), degrees
    recording: Recording
    rig: Rig


def nominal(rig: Rig) -> EyeRig:
    """What the detector assumes without a rig file: the paper prototype with this camera."""
    return EyeRig.from_rig(Rig.paper_prototype(camera=rig.camera))


def run_session(scene, rig, person, args, *, name: str, orientation: bool, distance: bool) -> Recording:
    """The ``cornea`` recording of one session (glint level or rendered)."""
    if not args.rendered:
        return glint_level_recording(
            scene,
            rig,
            method="cornea",
            step=args.frame_step,
            seed=zlib.crc32(name.encode()),
            glint_noise_px=args.noise,
            name=name,
            calibrates_orientation=orientation,
            calibrates_distance=distance,
        )
    from glintmarkers.pipeline.detector import Detector
    from glintmarkers.sim import render_frame

    detector = Detector(BOARD, rig.camera)
    results, truths = [], []
    for i in range(0, scene.frame_count, args.step):
        image, truth = render_frame(
            scene, rig, scene.frame_time(i), np.random.default_rng([7, i]), appearance=person.appearance, frame=i
        )
        results.append(replace(detector.process(image, scene.frame_time(i)), index=i))  # the scene's frame number
        truths.append(truth)
        MISREAD.setdefault(name, set()).update(_misread(results[-1], truth))
    return Recording(tuple(results), truth_from_frames(truths, name, scene.fps), name, orientation, distance, scene.fps)


#: Rendered sessions: (frame, marker) whose glints identification matched to the wrong patches (a
#: 4×4 board of 16 dots read a quarter-turn off when the anchor's glint does not stand out).
MISREAD: dict[str, set[tuple[int, int]]] = {}
#: ``--tracked K``: re-pose every session as the detector's tracked frames, detecting every K frames (0: every frame from scratch).
REDETECT = 0


def _misread(result, truth) -> set[tuple[int, int]]:
    out = set()
    for m in result.markers:
        known = next((k for k in truth.markers if k.id == m.id), None)
        if known is None:
            continue
        expected = np.array([known.glints[p].pixel for p in m.patch_indices])
        if np.max(np.linalg.norm(expected - np.array(m.glints), axis=1)) > 2.0:
            out.add((result.index, m.id))
    return out


def without_misreads(recordings: list[Recording]) -> list[Recording]:
    """The recordings without the readings identification got wrong (rendered sessions only)."""
    out = []
    for rec in recordings:
        bad = MISREAD.get(rec.name, set())
        results = [replace(r, markers=tuple(m for m in r.markers if (r.index, m.id) not in bad)) for r in rec.results]
        out.append(replace(rec, results=tuple(results)))
    return out


def study1_sessions(participant: int, args) -> list[Session]:
    out = []
    for distance in DISTANCES:
        for turn in (0.0, 20.0):
            scene, person = study1(participant=participant, distance_m=distance, head_turn_deg=turn, seconds=args.seconds)
            session = 2 * DISTANCES.index(distance) + (turn > 0) if args.reseat else 0
            rig = person.rig(session)
            name = f"p{participant}-{distance:g}m-turn{turn:g}"
            rec = run_session(
                scene, rig, person, args, name=name, orientation=distance == 2.0 and turn == 0.0, distance=turn == 0.0
            )
            out.append(Session(participant, distance, turn, rec, rig))
    return out


def study3_sessions(participant: int, args) -> list[Session]:
    out = []
    for distance in DISTANCES:
        for offset in (10.0, 20.0):
            scene, person = study3(participant=participant, distance_m=distance, gaze_offset_deg=offset, seconds=args.seconds)
            rig = person.rig(0)
            name = f"p{participant}-{distance:g}m-gaze{offset:g}"
            rec = run_session(
                scene, rig, person, args, name=name, orientation=distance == 2.0 and offset == 10.0, distance=offset == 10.0
            )
            out.append(Session(participant, distance, offset, rec, rig))
    return out


def restrict(recording: Recording, patches: tuple[int, ...] | None) -> Recording:
    """The recording with each marker's glints restricted to ``patches`` (markers left with fewer than 4 dropped)."""
    if patches is None:
        return recording
    keep = set(patches)
    results = []
    for result in recording.results:
        markers = []
        for m in result.markers:
            pairs = [(g, p) for g, p in zip(m.glints, m.patch_indices) if p in keep]
            if len(pairs) >= 4:
                markers.append(replace(m, glints=tuple(g for g, _ in pairs), patch_indices=tuple(p for _, p in pairs)))
        results.append(replace(result, markers=tuple(markers)))
    return replace(recording, results=tuple(results))


def as_method(sessions: list[Session], method: str, patches, params: PoseParams) -> list[Recording]:
    """Each session's recording restricted to ``patches`` and posed by ``method`` (uncalibrated)."""
    out = []
    for s in sessions:
        rec = restrict(s.recording, patches)
        if patches is not None or method != "cornea" or REDETECT:
            rec = repose(rec, BOARD, pose_stage(method, nominal(s.rig), s.rig.camera, params), redetect_frames=REDETECT)
        out.append(rec)
    return out


# --------------------------------------------------------------------------------------------
# Solution choice
# --------------------------------------------------------------------------------------------


def choice_shares(recordings: list[Recording], method: str) -> dict:
    """Hits of (sequential test, former continuity rule, lower error per frame) against the nearer
    solution, and the frame count, over frames with |yaw| or |pitch| ≥ 10°, the angles taken in
    the head frame (``"head"``, the issue's criterion) or relative to the line of sight
    (``"sight"``: where IPPE's two solutions meet, also with the head turned 20°).

    "Nearer" is judged after the session's oracle alignment (the rotation best mapping the nearer
    solutions onto the truth, fitted on all frames, iterated), so that it means "the one an
    ideal calibration would make right"; planar rotations carry the mirror's half-turn.
    ``"frames"`` lists, for every head-frame frame counted, (sequential test right, the larger
    of |yaw| and |pitch| from the line of sight, the choice's confidence): where the misses are.
    """
    out = {"head": (np.zeros(3), 0), "sight": (np.zeros(3), 0), "frames": []}
    for rec in recordings:
        rows = []
        for result in rec.results:
            truth = rec.truth.at(result.index, result.t, 0.5 / rec.fps)
            if truth is None:
                continue
            for m in result.markers:
                if m.id in truth.markers and m.pose is not None and m.pose.alternative_rotation is not None:
                    rows.append((m.pose, truth.markers[m.id]))
        if not rows:
            continue
        turn = MIRROR_TURN if method == "planar" else np.eye(3)
        sols = [(np.asarray(p.rotation) @ turn, np.asarray(p.alternative_rotation) @ turn) for p, _ in rows]
        truths = [t.R_HM for _, t in rows]
        near = [0] * len(rows)
        align = rotation_mean(np.stack([t @ s[0].T for t, s in zip(truths, sols)]))
        for _ in range(4):
            near = [int(rotation_angle_deg(align @ s[1], t) < rotation_angle_deg(align @ s[0], t)) for s, t in zip(sols, truths)]
            align = rotation_mean(np.stack([t @ s[k].T for t, s, k in zip(truths, sols, near)]))
        legacy = _legacy_rule(rows)
        for (pose, truth), k, lg in zip(rows, near, legacy):
            lower = int(pose.alternative_error_px < pose.error_px)
            hit = np.array([k == 0, lg == k, lower == k], dtype=float)
            sight = sight_angles(truth)
            for key, angles in (("head", truth.yaw_pitch_roll_deg), ("sight", sight)):
                if max(abs(angles[0]), abs(angles[1])) >= 10.0:
                    hits, total = out[key]
                    out[key] = (hits + hit, total + 1)
            if max(abs(truth.yaw_pitch_roll_deg[0]), abs(truth.yaw_pitch_roll_deg[1])) >= 10.0:
                out["frames"].append((k == 0, max(abs(sight[0]), abs(sight[1])), pose.confidence))
    return out


def print_misses(frames: list[tuple[bool, float, float]], label: str) -> None:
    """Where the sequential test's misses are: by angle from the line of sight (where IPPE's two
    solutions meet) and by the confidence the choice reported."""
    rows = np.array(frames, dtype=float).reshape(-1, 3)
    missed = rows[rows[:, 0] == 0]
    if not len(missed):
        return

    def bins(column: int, edges: tuple[float, ...], fmt: str) -> str:
        parts = []
        for lo, hi in itertools.pairwise(edges):
            inside = (rows[:, column] >= lo) & (rows[:, column] < hi)
            n, m = int(inside.sum()), int((inside & (rows[:, 0] == 0)).sum())
            if n:
                parts.append(f"{fmt.format(lo, hi)} {m}/{n} ({100 * m / n:.1f}%)")
        return ", ".join(parts)

    print(f"  misses of the sequential test ({label}, {len(missed)} of {len(rows)} frames):")
    print(f"    by max(|yaw|, |pitch|) from the line of sight: {bins(1, (0, 5, 10, 15, 20, 30, 90), '{:g}–{:g}°')}")
    print(f"    by reported confidence: {bins(2, (0.5, 0.8, 0.95, 0.99, 1.01), '{:.2f}–{:.2f}')}")


def sight_angles(truth) -> tuple[float, float, float]:
    """Yaw, pitch and roll of a marker relative to the line of sight (the frame H turned so +z points
    at the marker): where IPPE's two solutions meet, whatever the head's turn."""
    z = truth.position_m / np.linalg.norm(truth.position_m)
    axis = np.cross([0.0, 0.0, 1.0], z)
    s, c = float(np.linalg.norm(axis)), float(z[2])
    turn = np.eye(3) if s < 1e-12 else so3_exp(axis / s * math.atan2(s, c))
    return angles_from_rotation(turn.T @ truth.R_HM)


def _legacy_rule(rows) -> list[int]:
    """The detector's former rule, replayed: keep the solution nearer the previous choice unless its
    error exceeds 2× the other's (0 = the kept one, 1 = the alternative, per frame)."""
    out, previous = [], None
    for pose, _ in rows:
        R = (np.asarray(pose.rotation), np.asarray(pose.alternative_rotation))
        errors = (pose.error_px, pose.alternative_error_px)
        best = int(np.argmin(errors))
        if previous is not None:
            nearest = int(np.argmin([rotation_angle_deg(previous, r) for r in R]))
            best = nearest if errors[nearest] <= 2.0 * errors[best] + 1e-3 else best
        out.append(best)
        previous = R[best]
    return out


def yaw_sign(recordings: list[Recording], at_m: float = 3.0, min_yaw: float = 15.0) -> tuple[int, int]:
    right = total = 0
    for rec in recordings:
        for result in rec.results:
            truth = rec.truth.at(result.index, result.t, 0.5 / rec.fps)
            if truth is None:
                continue
            for m in result.markers:
                known = truth.markers.get(m.id)
                if known is None or abs(known.distance_m - at_m) > 0.05 or m.yaw_pitch_roll_deg is None:
                    continue
                yaw = known.yaw_pitch_roll_deg[0]
                if abs(yaw) >= min_yaw:
                    total += 1
                    right += np.sign(m.yaw_pitch_roll_deg[0]) == np.sign(yaw)
    return right, total


# --------------------------------------------------------------------------------------------
# Calibrate and score
# --------------------------------------------------------------------------------------------


def evaluate(
    by_user: dict[int, list[Session]], patches, params: PoseParams, protocol: Protocol, conditions, methods=("planar", "cornea")
) -> dict:
    """Fit and score the methods on every participant (planar shared parts leave-one-out)."""
    posed = {m: {u: as_method(s, m, patches, params) for u, s in by_user.items()} for m in methods}
    models = {u: nominal(s[0].rig) for u, s in by_user.items()}
    names = [n for m in methods for n in ((m,) if m == "planar" else ("cornea-uncalibrated", "cornea"))]
    out = {name: defaultdict(PoseScore) for name in names}
    clean = {name: defaultdict(PoseScore) for name in names}
    for u, sessions in by_user.items():
        start = time.perf_counter()
        scored, note = {}, ""
        if "planar" in methods:
            planar = posed["planar"]
            others = {str(v): planar[v] for v in by_user if v != u}
            shared = fit_shared(
                others, library=BOARD, model={str(v): models[v] for v in by_user if v != u}, protocol=protocol, params=params
            )
            cal, _ = fit_user(
                planar[u],
                library=BOARD,
                model=models[u],
                shared=shared,
                protocol=protocol,
                parts=("planar", "gaze"),
                params=params,
            )
            scored["planar"] = with_method(planar[u], "planar", library=BOARD, model=models[u], params=params, calibration=cal)
        if "cornea" in methods:
            cornea = posed["cornea"]
            cal, report = fit_user(
                cornea[u], library=BOARD, model=models[u], protocol=protocol, parts=("cornea", "gaze"), params=params
            )
            scored["cornea"] = with_method(cornea[u], "cornea", library=BOARD, model=models[u], params=params, calibration=cal)
            scored["cornea-uncalibrated"] = cornea[u]
            note = f"; cornea fit {report['cornea']}"
        for name, recs in scored.items():
            for condition in conditions:
                chosen = [r for r, s in zip(recs, sessions) if s.condition == condition]
                out[name][condition].add(str(u), chosen, protocol)
            out[name]["all"].add(str(u), recs, protocol)
            if MISREAD:
                kept = without_misreads(recs)
                for condition in conditions:
                    clean[name][condition].add(str(u), [r for r, s in zip(kept, sessions) if s.condition == condition], protocol)
                clean[name]["all"].add(str(u), kept, protocol)
        print(f"  participant {u}: fitted in {time.perf_counter() - start:.0f} s{note}", flush=True)
    shares = {m: choice_shares([r for recs in posed[m].values() for r in recs], m) for m in methods}
    sign = yaw_sign([r for recs in posed["cornea"].values() for r in recs]) if "cornea" in methods else (0, 0)
    misread = sum(len(v) for v in MISREAD.values())
    return {"scores": out, "shares": shares, "sign": sign, "clean": clean if MISREAD else None, "misread": misread}


def print_study1(result: dict, subset: str) -> None:
    scores = result["scores"]
    print(f"\n=== Study 1, {'full board (16 glints)' if subset == 'full' else f'{subset} cm four-corner subset'} ===")
    for condition, label in ((0.0, "head aligned"), (20.0, "head offset 20°")):
        key = "aligned" if condition == 0.0 else "offset"
        print(f"orientation MAE, {label} (yaw / pitch / roll, degrees; mean over participants):")
        for distance in DISTANCES:
            paper = PAPER[key]
            row = f"  {distance:g} m   paper: yaw {paper['yaw'][distance]}, pitch {paper['pitch']}, roll {paper['roll']}"
            for name in scores:
                mae, _ = scores[name][condition].orientation_mae(distance)
                row += f" | {name}: {mae[0]:.2f} / {mae[1]:.2f} / {mae[2]:.2f}"
            print(row)
    print("distance (both head conditions):")
    for name in scores:
        s = scores[name]["all"]
        per = "  ".join(f"{d:g} m {100 * s.distance_mae(d)[0]:.1f} cm" for d in DISTANCES)
        mae, sd = s.distance_mae()
        print(f"  {name:<20} MAE {mae:.3f} m (sd across users {sd:.3f}), R² {s.r2():.4f} (binned {s.binned_r2():.4f}); {per}")
    print(f"  paper: MAE {PAPER['distance']['mae']} m, R² {PAPER['distance']['r2']}")
    if subset in PAPER["table"]:
        roll, pitch, yaw, dist = PAPER["table"][subset]
        print(f"  paper's table ({subset} cm, 2–4 m, head aligned): roll {roll}, pitch {pitch}, yaw {yaw}, distance {dist} m")
    for name in scores:
        mae, _ = scores[name][0.0].orientation_mae()
        print(
            f"  {name:<20} 2–4 m head aligned: yaw {mae[0]:.2f}, pitch {mae[1]:.2f}, roll {mae[2]:.2f}; {scores[name]['all'].to_dict()['not_reported']}"
        )
    for method, shares in result["shares"].items():
        for key, label in (("head", "head frame"), ("sight", "line of sight")):
            hits, total = shares[key]
            if total:
                print(
                    f"kept solution = nearer one, frames with |yaw| or |pitch| ≥ 10° ({label}; {method}, {total} frames): "
                    f"sequential test {100 * hits[0] / total:.2f}%, former continuity rule {100 * hits[1] / total:.2f}%, "
                    f"lower error per frame {100 * hits[2] / total:.2f}%"
                )
        print_misses(shares["frames"], f"{method}, head frame")
    if result["clean"] is not None:
        print(f"without the {result['misread']} readings whose glints identification matched to the wrong patches:")
        for name, scores_by in result["clean"].items():
            first = next(iter(k for k in scores_by if k != "all"))
            mae, _ = scores_by[first].orientation_mae()
            d = scores_by["all"].to_dict()
            print(
                f"  {name:<20} 2–4 m, condition {first:g}°: yaw {mae[0]:.2f}, pitch {mae[1]:.2f}, roll {mae[2]:.2f}; "
                f"distance (all sessions) MAE {d['distance_mae_m']} m, R² {d['distance_r2']}; "
                + "  ".join(f"{x:g} m {100 * scores_by['all'].distance_mae(x)[0]:.1f} cm" for x in DISTANCES)
            )
    right, total = result["sign"]
    if total:
        print(f"sign of yaw at 3 m, |yaw| ≥ 15°, cornea before calibration: {100 * right / total:.2f}% of {total} frames")


# --------------------------------------------------------------------------------------------
# Commands
# --------------------------------------------------------------------------------------------


def methods(args) -> tuple[str, ...]:
    return ("planar", "cornea") if args.pose == "both" else (args.pose,)


def bench_study1(args) -> int:
    params = PoseParams(glint_noise_px=max(args.noise, 0.02))
    start = time.perf_counter()
    by_user = {}
    for p in range(args.first, args.first + args.participants):
        by_user[p] = study1_sessions(p, args)
        print(f"participant {p}: 6 sessions in {time.perf_counter() - start:.0f} s", flush=True)
    for subset in args.subsets.split(","):
        result = evaluate(by_user, patch_indices(SUBSET_CELLS[subset]), params, Protocol.paper(), (0.0, 20.0), methods(args))
        print_study1(result, subset)
    print(f"total {time.perf_counter() - start:.0f} s")
    return 0


def bench_study3(args) -> int:
    params = PoseParams(glint_noise_px=max(args.noise, 0.02))
    start = time.perf_counter()
    by_user = {}
    for p in range(args.first, args.first + args.participants):
        by_user[p] = study3_sessions(p, args)
        print(f"participant {p}: 6 sessions in {time.perf_counter() - start:.0f} s", flush=True)
    result = evaluate(by_user, None, params, Protocol.paper(), (10.0, 20.0), methods(args))
    print_study3(result, by_user)
    print(f"total {time.perf_counter() - start:.0f} s")
    return 0


def print_study3(result: dict, by_user: dict[int, list[Session]]) -> None:
    """Study 3 as Study 1 is printed: orientation MAE per gaze offset and distance, distance per
    offset, the frames each offset posed (a glint counts only over the pupil, so a board far
    enough from the gaze leaves none), the solution choice, each beside the paper's figures."""
    scores = result["scores"]
    print("\n=== Study 3 (gaze held beside the board), full board ===")
    for offset in (10.0, 20.0):
        posed = {name: scores[name][offset].frames()[0] for name in scores}
        sessions = [s for sessions in by_user.values() for s in sessions if s.condition == offset]
        seen = sum(1 for s in sessions for r in s.recording.results if r.markers)
        total = sum(len(s.recording.results) for s in sessions)
        print(
            f"gaze {offset:g}° beside the board: board posed in {seen}/{total} frames; scored orientation frames "
            + ", ".join(f"{name} {n}" for name, n in posed.items())
        )
        print("orientation MAE (yaw / pitch / roll, degrees; mean over participants):")
        for distance in DISTANCES:
            row = f"  {distance:g} m"
            if offset == 20.0:
                row += f"   paper: {PAPER['study3']['20']}"
            for name in scores:
                mae, _ = scores[name][offset].orientation_mae(distance)
                row += f" | {name}: {mae[0]:.2f} / {mae[1]:.2f} / {mae[2]:.2f}"
            print(row)
        for name in scores:
            s = scores[name][offset]
            per = "  ".join(f"{d:g} m {100 * s.distance_mae(d)[0]:.1f} cm" for d in DISTANCES)
            mae, sd = s.distance_mae()
            print(f"  distance {name:<20} MAE {mae:.3f} m (sd across users {sd:.3f}), R² {s.r2():.4f}; {per}")
    print("distance, both offsets:")
    for name in scores:
        s = scores[name]["all"]
        print(f"  {name:<20} MAE {s.distance_mae()[0]:.3f} m, R² {s.r2():.4f}")
    print(f"  paper (20°): {PAPER['study3']['20']}; distance {PAPER['study3']['distance']}")
    for method, shares in result["shares"].items():
        hits, total = shares["head"]
        if total:
            print(
                f"kept solution = nearer one, frames with |yaw| or |pitch| ≥ 10° ({method}, {total} frames): "
                f"sequential test {100 * hits[0] / total:.2f}%, lower error per frame {100 * hits[2] / total:.2f}%"
            )


def bench_turned_start(args) -> int:
    params = PoseParams(glint_noise_px=max(args.noise, 0.02))
    tallies = {m: [0, 0, 0] for m in methods(args)}
    for k in range(args.sessions):
        participant, distance, yaw = k % 10, DISTANCES[k % 3], (30.0 if k % 2 else -30.0)
        scene, person = turned_start(participant, distance_m=distance, yaw_deg=yaw, seconds=3.0, seed=k)
        rig = person.rig(0)
        rec = run_session(scene, rig, person, args, name=f"start-{k}", orientation=False, distance=False)
        for method in tallies:
            stage = pose_stage(method, nominal(rig), rig.camera, params)
            posed = repose(rec, BOARD, stage, redetect_frames=REDETECT) if method != "cornea" or REDETECT else rec
            ok, first = _start_right(posed, method)
            tallies[method][0] += ok
            tallies[method][1] += first
            tallies[method][2] += 1
    for method, (ok, first, n) in tallies.items():
        window = "(never the clearly wrong one, 5° or more farther than the other, from 1 s to 3 s)"
        print(
            f"{method}: kept solution right {window} in {ok}/{n} sessions ({100 * ok / n:.1f}%); on the first frame in {first}/{n}"
        )
    return 0


def _start_right(rec: Recording, method: str) -> tuple[bool, bool]:
    """Whether the kept solution is never clearly the wrong one from 1 s to 3 s, and whether it is
    right on the first posed frame. "Clearly wrong": the alternative is nearer the truth by 5° or
    more after the session's oracle alignment (as in :func:`choice_shares`), so the frames where
    the two solutions are equally good (near face-on) decide nothing either way."""
    turn = MIRROR_TURN if method == "planar" else np.eye(3)
    rows = []
    for result in rec.results:
        truth = rec.truth.at(result.index, result.t, 0.5 / rec.fps)
        for m in result.markers:
            if truth is not None and m.id in truth.markers and m.pose.alternative_rotation is not None:
                rows.append((result.t, m.pose, truth.markers[m.id]))
    if not rows:
        return False, False
    sols = [(np.asarray(p.rotation) @ turn, np.asarray(p.alternative_rotation) @ turn) for _, p, _ in rows]
    truths = [t.R_HM for _, _, t in rows]
    align = rotation_mean(np.stack([t @ s[0].T for t, s in zip(truths, sols)]))
    for _ in range(4):
        near = [int(rotation_angle_deg(align @ s[1], t) < rotation_angle_deg(align @ s[0], t)) for s, t in zip(sols, truths)]
        align = rotation_mean(np.stack([t @ s[k].T for t, s, k in zip(truths, sols, near)]))
    margin = [rotation_angle_deg(align @ s[0], t) - rotation_angle_deg(align @ s[1], t) for s, t in zip(sols, truths)]
    settled = all(m < 5.0 for (t, _, _), m in zip(rows, margin) if 1.0 <= t <= 3.0)
    return settled, margin[0] < 5.0


def bench_speed(args) -> int:
    from glintmarkers.pipeline.pose import PoseStage

    scene, person = study1(participant=3, distance_m=3.0, seconds=10.0)
    rig = person.rig(0)
    from glintmarkers.sim.glintlevel import glint_frames

    frames = [f for f in glint_frames(scene, rig, range(scene.frame_count), np.random.default_rng(0)) if f.pupil is not None]
    model = nominal(rig)
    variants = {
        "planar (paper: IPPE on pixels)": PoseParams(method="planar", through_cornea=False),
        "planar, scored through the cornea": PoseParams(method="planar"),
        "cornea": PoseParams(method="cornea"),
        TRACKED: PoseParams(method="cornea"),
    }
    stages = {name: PoseStage(params, model, rig.camera) for name, params in variants.items()}
    frames = [f for f in frames if f.markers[0].seen.sum() >= 4]
    passes = 5
    per = {name: np.full((passes, len(frames)), np.inf) for name in variants}
    kept: dict[str, list] = {name: [None] * len(frames) for name in variants}
    for k in range(passes + 1):  # one warm-up pass; in each frame the variants take turns, so load hits them alike
        for stage in stages.values():
            stage.reset()
            stage.follow_outcomes.clear()
        for i, f in enumerate(frames):
            m = f.markers[0]
            patches = tuple(np.flatnonzero(m.seen).tolist())
            for name, stage in stages.items():
                start = time.perf_counter()
                stage.begin_frame(f.pupil)
                if name == TRACKED:  # every frame a tracked one: warm-started from the last frame's poses
                    measurement = stage.measure(m.patches_mm[m.seen], m.pixels[m.seen], (m.id, patches), tracked=True)
                else:
                    measurement = stage.measure(m.patches_mm[m.seen], m.pixels[m.seen])
                kept[name][i] = stage.choose(m.id, measurement, f.time_s, f.index)
                if k:
                    per[name][k - 1, i] = 1000.0 * (time.perf_counter() - start)
    times = {}
    for name in variants:
        quietest = per[name].min(axis=0)  # each frame's least disturbed pass (the machine is shared)
        times[name] = float(np.median(quietest))
        print(
            f"{name:<36} median {times[name]:.3f} ms per marker per frame (p10 {np.percentile(quietest, 10):.3f}, "
            f"p90 {np.percentile(quietest, 90):.3f}; median of one pass {np.median(per[name], axis=1).min():.3f}; "
            f"cornea placed from the pupil included; {len(frames)} frames, quietest of {passes} passes per frame)"
        )
    base = times["planar (paper: IPPE on pixels)"]
    print(f"ratio cornea / planar: {times['cornea'] / base:.2f}×; tracked (warm start) / planar: {times[TRACKED] / base:.2f}×")
    _print_warm_start(kept["cornea"], kept[TRACKED], stages[TRACKED].follow_outcomes)
    return 0


def bench_stream(args) -> int:
    """This code's detector against ``--against``'s on the same rendered stream (see the module docstring)."""
    import pickle
    import subprocess
    import tempfile

    mine = _stream_results(args.frames)
    if args.dump:
        with open(args.dump, "wb") as f:
            pickle.dump(mine, f)
        return 0
    if not args.against:
        print("stream: --against OTHER is needed (a directory holding another glintmarkers)", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        dump = os.path.join(tmp, "other.pkl")
        env = dict(os.environ, PYTHONPATH=os.path.abspath(args.against))
        command = [sys.executable, os.path.abspath(__file__), "stream", "--frames", str(args.frames), "--dump", dump]
        subprocess.run(command, env=env, check=True)
        with open(dump, "rb") as f:
            theirs = pickle.load(f)
    print(f"this code: {mine['package']}; other: {theirs['package']}")
    same_ids = all([m["id"] for m in a] == [m["id"] for m in b] for a, b in zip(mine["markers"], theirs["markers"]))
    print(f"frames: {len(mine['markers'])}; the same markers reported on every frame: {same_ids}")
    if not same_ids:
        return 1
    worst: dict[str, float] = {}
    for a, b in zip(mine["markers"], theirs["markers"]):
        for x, y in zip(a, b):
            _largest_difference(x, y, "", worst)
    print("largest difference per reported marker field (this code − other):")
    for name, value in sorted(worst.items()):
        print(f"  {name:<40} {value:.3g}")
    print(f"  all fields: {max(worst.values()):.3g}")
    for label, result in (("this code", mine), ("other", theirs)):
        tracked = [ms for ms, outcome in zip(result["pose_ms"], result["outcomes"]) if outcome == "tracked" and ms is not None]
        print(f"{label}: tracked frames' pose stage median {np.median(tracked):.2f} ms (CPU, {len(tracked)} frames)")
    return 0


def _stream_results(frames: int) -> dict:
    """The reported markers of every frame of the speed stream as plain data (fields by name), and
    each frame's pose-stage CPU time and tracking outcome."""
    from dataclasses import asdict

    import glintmarkers
    from glintmarkers.pipeline.detector import Detector

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_pipeline import render_stream

    images, camera = render_stream(frames, 8.0)
    Detector.clock = staticmethod(time.thread_time)
    detector = Detector(open_library("paper-3x3"), camera)
    markers, pose_ms, outcomes = [], [], []
    for i, image in enumerate(images):
        result = detector.process(image, i / 15.0)
        markers.append([asdict(m) for m in result.markers])
        pose_ms.append(result.timings_ms.get("pose"))
        outcomes.append(detector.tracker.outcome)
    return {"package": os.path.dirname(glintmarkers.__file__), "markers": markers, "pose_ms": pose_ms, "outcomes": outcomes}


def _largest_difference(a, b, name: str, worst: dict[str, float]) -> None:
    """Record in ``worst`` the largest absolute difference of field ``name`` (nested dicts and tuples by path)."""
    if isinstance(a, dict):
        for key in a:
            _largest_difference(a[key], b[key], f"{name}.{key}" if name else key, worst)
        return
    if a is None or b is None or isinstance(a, (str, bool)):
        worst[name] = max(worst.get(name, 0.0), 0.0 if a == b else math.inf)
        return
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape:
        worst[name] = math.inf
        return
    equal = (x == y) | (np.isnan(x) & np.isnan(y))
    worst[name] = max(worst.get(name, 0.0), float(np.where(equal, 0.0, np.abs(x - y)).max(initial=0.0)))


#: The speed benchmark's warm-started variant: every frame a tracked one.
TRACKED = "cornea, tracked frames (warm start)"


def _print_warm_start(scratch, warm, outcomes) -> None:
    """How far the warm-started poses are from the same frames posed from scratch, and whether the same solution is kept."""
    angles, gaps, errors, same, order = [], [], [], 0, 0
    for a, b in zip(scratch, warm):
        order += (a.error_px < a.alternative_error_px) == (b.error_px < b.alternative_error_px)
        angles.append(rotation_angle_deg(np.asarray(a.rotation), np.asarray(b.rotation)))
        gaps.append(abs(a.norm_t - b.norm_t))
        errors.append(b.error_px - a.error_px)
        other = (
            np.inf
            if a.alternative_rotation is None
            else rotation_angle_deg(np.asarray(a.alternative_rotation), np.asarray(b.rotation))
        )
        same += angles[-1] <= other
    n = len(angles)
    print(
        f"warm start against from scratch, same frames: same solution kept in {same}/{n} ({100 * same / n:.2f}%), "
        f"the same one of the two has the lower error in {order}/{n}; "
        f"kept pose apart by median {np.median(angles):.4f}° (max {max(angles):.4f}°), distance {1000 * np.median(gaps):.3f} mm "
        f"(max {1000 * max(gaps):.3f}); error px warm − scratch median {np.median(errors):+.5f} (max {max(errors):+.5f}); "
        f"last pass's markers: {dict(outcomes)}"
    )


def bench_default_model(args) -> int:
    """Fit the bundled shared model on simulated participants 100–109 (glint level)."""
    params = PoseParams()
    sessions = {}
    for p in range(100, 100 + args.participants):
        recs = study1_sessions(p, args)
        sessions[str(p)] = (as_method(recs, "planar", None, params), nominal(recs[0].rig))
        print(f"participant {p} simulated", flush=True)
    shared = fit_shared(
        {u: r for u, (r, _) in sessions.items()},
        library=BOARD,
        model={u: m for u, (_, m) in sessions.items()},
        name="bundled-simulated-v1",
        params=params,
    )
    shared = replace(
        shared,
        fit={
            **shared.fit,
            "source": "benchmarks/bench_pose.py default-model (glint-level Study 1 replica, participants 100–109)",
        },
    )
    save_shared_model(shared, args.output, overwrite=True)
    print(f"wrote {args.output}: α = {shared.pitch_scale:.4f}, linear weight {shared.distance_curve.weight}, fit {shared.fit}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--rendered", action="store_true", help="render 4K frames and run the whole detector (slow)")
    common.add_argument("--step", type=int, default=3, help="with --rendered: process every N-th frame (default 3)")
    common.add_argument("--frame-step", type=int, default=1, help="glint level: process every N-th frame (default 1)")
    common.add_argument("--noise", type=float, default=0.02, help="glint level: glint noise, px (default 0.02)")
    common.add_argument("--seconds", type=float, default=60.0, help="seconds per session (default 60, the paper's)")
    common.add_argument("--reseat", action="store_true", help="each session with its own glasses slip (default: one sitting)")
    common.add_argument(
        "--pose", choices=("planar", "cornea", "both"), default="both", help="pose methods to fit and score (default both)"
    )
    common.add_argument(
        "--tracked",
        type=int,
        default=0,
        metavar="K",
        help="pose the sessions as the detector's tracked frames (warm starts), detecting every K frames (default 0: off)",
    )
    sub = parser.add_subparsers(dest="bench", required=True)
    s1 = sub.add_parser("study1", parents=[common], help="Study 1 replica: both methods, the paper's protocol")
    s1.add_argument("--participants", type=int, default=10)
    s1.add_argument("--first", type=int, default=0, help="first participant number (default 0)")
    s1.add_argument("--subsets", default="full,24", help="comma list of full, 36, 24, 12 (default full,24)")
    s3 = sub.add_parser("study3", parents=[common], help="Study 3 replica: peripheral 10° / 20°")
    s3.add_argument("--participants", type=int, default=6)
    s3.add_argument("--first", type=int, default=10)
    ts = sub.add_parser("turned-start", parents=[common], help="sessions starting at yaw ±30° (issue 18, mechanism 4)")
    ts.add_argument("--sessions", type=int, default=40)
    sub.add_parser("speed", parents=[common], help="pose cost per marker per frame")
    st = sub.add_parser("stream", help="the detector's poses on the speed stream against another glintmarkers")
    st.add_argument("--against", metavar="OTHER", help="directory holding the other version's glintmarkers package")
    st.add_argument("--frames", type=int, default=120, help="frames of the bench_pipeline.py speed stream (default 120)")
    st.add_argument("--dump", help=argparse.SUPPRESS)
    dm = sub.add_parser("default-model", parents=[common], help="fit the bundled shared model")
    dm.add_argument("--participants", type=int, default=10)
    dm.add_argument("-o", "--output", default="templates/calibration/shared-model.json")
    args = parser.parse_args(argv)
    global REDETECT
    REDETECT = getattr(args, "tracked", 0)
    handlers = {
        "study1": bench_study1,
        "study3": bench_study3,
        "turned-start": bench_turned_start,
        "speed": bench_speed,
        "stream": bench_stream,
        "default-model": bench_default_model,
    }
    return handlers[args.bench](args)


if __name__ == "__main__":
    sys.exit(main())
