"""``glint-markers simulate``: render NIR eye-camera sessions of the paper's studies with ground truth."""

from __future__ import annotations

import argparse
import sys

from glintmarkers.cli_support import length_arg

SCENARIOS = ("study1", "study2", "study3", "custom")
#: The most spurious glints a session adds (each is rendered in every frame).
MAX_SPURIOUS = 1000
#: The keys of ``glintmarkers.photometry.SHEETINGS`` (kept here so ``--help`` imports nothing heavy).
SHEETING_NAMES = ("engineer", "high-intensity", "diamond-grade", "long-distance")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "simulate",
        help="render eye-camera frames of marker scenes with ground truth",
        description=(
            "Render a simulated eye-camera session (physically based NIR image model: corneal mirror, "
            "retroreflective glints, pupil, iris, lids, blinks, noise) and write eye.mp4 (or numbered PNGs), "
            "truth.jsonl (per-frame ground truth: pupil ellipse, gaze, gazed marker, every glint's true pixel, "
            "R_HM, yaw/pitch/roll, distance) and rig.yaml (OpenCV FileStorage camera calibration plus rig)."
        ),
    )
    parser.add_argument(
        "--scenario",
        choices=SCENARIOS,
        required=True,
        help="study1: 4×4 board sweeping, gaze on it; study2: six 3×3 markers, 18 fixation trials; "
        "study3: the board with gaze held away; custom: --scene FILE",
    )
    parser.add_argument(
        "--participant",
        type=int,
        default=0,
        metavar="N",
        help="simulated participant (0 = nominal eye; N ≥ 1 drawn by seed; default 0)",
    )
    parser.add_argument(
        "--session",
        type=int,
        default=None,
        metavar="K",
        help="glasses session: K ≥ 1 adds that session's slip of the glasses (default 0; not with --rig)",
    )
    parser.add_argument(
        "--distance",
        type=length_arg("--distance"),
        metavar="LENGTH",
        help="board distance for study1/study3, e.g. 3m (default 3m)",
    )
    parser.add_argument(
        "--head-turn",
        type=float,
        default=None,
        metavar="DEG",
        help="study1: head turned this far to the right (negative: left), gaze still on the board (default 0)",
    )
    parser.add_argument(
        "--gaze-offset", type=float, default=None, metavar="DEG", help="study3: gaze held this far beside the board (default 10)"
    )
    parser.add_argument(
        "--seconds",
        type=float,
        metavar="S",
        help="session length (default: 60 for study1/3, 90 for study2, the scene file's for custom)",
    )
    parser.add_argument(
        "--fps", type=float, default=None, help="frame rate (default 15, the paper's camera; for custom, the scene file's)"
    )
    parser.add_argument(
        "--resolution",
        default=None,
        metavar="WxH",
        help="image size, e.g. 1920x1080 (intrinsics scaled; default the rig camera's, 3840x2160)",
    )
    parser.add_argument(
        "--rig", metavar="FILE", help="rig or OpenCV camera calibration YAML (replaces the participant's camera, fit and eye)"
    )
    parser.add_argument("--scene", metavar="FILE", help="custom scene JSON (with --scenario custom)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the scenario's randomness and the noise (≥ 0; default 0)")
    parser.add_argument(
        "--spurious",
        type=int,
        default=0,
        metavar="N",
        help="add N spurious glints (LED reflections in the glasses' lens, shiny objects; default 0)",
    )
    parser.add_argument(
        "--sheeting",
        choices=SHEETING_NAMES,
        default="diamond-grade",
        help="retroreflective sheeting of the patches (default diamond-grade)",
    )
    parser.add_argument("--bit-depth", type=int, choices=(8, 16), default=8, help="8 (default) or 16 (needs --frames)")
    parser.add_argument(
        "--condition",
        choices=("clean", "realistic", "hard"),
        default="clean",
        help="imaging condition (glintmarkers.sim.realism): realistic adds noise and MJPEG fitted to real eye images, "
        "pupil refraction, lashes over the cornea, room lights, the LED's glint, defocus, head and pupil motion",
    )
    parser.add_argument("--no-noise", action="store_true", help="render without shot and read noise")
    parser.add_argument("--frames", action="store_true", help="write numbered PNGs instead of eye.mp4")
    parser.add_argument("--preview", metavar="FILE.png", help="also write a contact sheet with the true glints marked")
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder (created if missing)")
    parser.add_argument("--force", action="store_true", help="overwrite existing outputs")
    parser.set_defaults(handler=run)


def parse_resolution(text: str) -> tuple[int, int]:
    from glintmarkers.errors import UsageError

    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--resolution: expected WIDTHxHEIGHT such as 1920x1080, got {text!r}") from None
    if not (64 <= w <= 16384 and 64 <= h <= 16384):
        raise UsageError(f"--resolution: width and height must be 64–16384 px, got {text}")
    return w, h


def build_scene(args: argparse.Namespace):
    """The scene and participant the arguments describe."""
    import math

    from glintmarkers.errors import UsageError
    from glintmarkers.sim import read_scene, study1, study2, study3

    if args.participant < 0:
        raise UsageError(f"--participant must be ≥ 0, got {args.participant}")
    if args.seconds is not None and not 0 < args.seconds < float("inf"):
        raise UsageError(f"--seconds must be a positive number, got {args.seconds:g}")
    if args.fps is not None and not 0 < args.fps <= 1000:
        raise UsageError(f"--fps must be a positive number of at most 1000, got {args.fps:g}")
    for flag, value in (("--head-turn", args.head_turn), ("--gaze-offset", args.gaze_offset)):
        if value is not None and not (math.isfinite(value) and abs(value) <= 90):
            raise UsageError(f"{flag} must be an angle from -90 to 90 degrees, got {value:g}")
    if args.seed < 0:
        raise UsageError(f"--seed must be ≥ 0, got {args.seed}")
    if args.session is not None and args.session < 0:
        raise UsageError(f"--session must be ≥ 0, got {args.session}")
    if args.session is not None and args.rig is not None:
        raise UsageError("--session does not apply with --rig (the rig file fixes the fit)")
    if (args.scene is None) != (args.scenario != "custom"):
        raise UsageError("--scene FILE goes with --scenario custom, and only with it")
    if not 0 <= args.spurious <= MAX_SPURIOUS:
        raise UsageError(f"--spurious must be from 0 to {MAX_SPURIOUS}, got {args.spurious}")
    if args.distance is not None and args.scenario not in ("study1", "study3"):
        raise UsageError("--distance applies to study1 and study3 only")
    if args.head_turn is not None and args.scenario != "study1":
        raise UsageError("--head-turn applies to study1 only")
    if args.gaze_offset is not None and args.scenario != "study3":
        raise UsageError("--gaze-offset applies to study3 only")
    distance_m = 3.0 if args.distance is None else args.distance / 1000.0
    fps = 15.0 if args.fps is None else args.fps
    if args.scenario == "study1":
        return study1(
            args.participant,
            distance_m=distance_m,
            head_turn_deg=args.head_turn or 0.0,
            seconds=args.seconds or 60.0,
            fps=fps,
            seed=args.seed,
            spurious=args.spurious,
        )
    if args.scenario == "study3":
        return study3(
            args.participant,
            distance_m=distance_m,
            gaze_offset_deg=10.0 if args.gaze_offset is None else args.gaze_offset,
            seconds=args.seconds or 60.0,
            fps=fps,
            seed=args.seed,
            spurious=args.spurious,
        )
    if args.scenario == "study2":
        scene, person = study2(args.participant, fps=fps, seed=args.seed, spurious=args.spurious)
    else:
        from dataclasses import replace

        from glintmarkers.sim.scenarios import random_spurious

        scene, person = read_scene(args.scene, args.participant)
        scene = replace(
            scene,
            fps=scene.fps if args.fps is None else args.fps,
            spurious=scene.spurious + random_spurious(args.spurious, args.seed),
        )
    if args.seconds is not None:
        from dataclasses import replace

        scene = replace(scene, duration_s=args.seconds)
    return scene, person


def _progress_printer():
    interactive = sys.stderr.isatty()
    state = {"last": -1}

    def report(done: int, total: int) -> None:
        percent = 100 * done // total
        if interactive:
            bar = "#" * (percent // 4)
            print(
                f"\rrendering {done}/{total} [{bar:<25}] {percent:3d}%",
                end="" if done < total else "\n",
                file=sys.stderr,
                flush=True,
            )
        elif percent // 10 != state["last"] // 10 or done == total:
            print(f"rendering {done}/{total} ({percent}%)", file=sys.stderr, flush=True)
        state["last"] = percent

    return report


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from glintmarkers.optics import Rig
    from glintmarkers.sim.output import write_session
    from glintmarkers.sim.render import RenderSettings

    scene, person = build_scene(args)
    rig = Rig.from_yaml(args.rig) if args.rig else person.rig(args.session or 0)
    inputs = tuple((flag, path) for flag, path in (("--rig", args.rig), ("--scene", args.scene)) if path)
    if args.resolution:
        rig = rig.with_camera(rig.camera.scaled(*parse_resolution(args.resolution)))
    settings = RenderSettings(bit_depth=args.bit_depth, noise=not args.no_noise, sheeting=args.sheeting)
    appearance = person.appearance
    if args.condition != "clean":
        from glintmarkers.errors import UsageError
        from glintmarkers.sim.realism import CONDITIONS, apply_conditions

        if args.bit_depth == 16:
            raise UsageError(f"--condition {args.condition} compresses frames as MJPEG, which is 8-bit: drop --bit-depth 16")
        scene, appearance, realistic = apply_conditions(scene, person, CONDITIONS[args.condition], session=args.session or 0)
        settings = realistic if not args.no_noise else replace(realistic, noise=False)
    out = write_session(
        scene,
        rig,
        person,
        args.output,
        seed=args.seed,
        settings=settings,
        appearance=appearance,
        as_frames=args.frames,
        preview=args.preview,
        overwrite=args.force,
        progress=_progress_printer(),
        inputs=inputs,
    )
    written = f"{len(out.frame_files)} PNG frames" if args.frames else str(out.video)
    print(
        f"Wrote {out.frames} frames of {scene.name} (participant {person.number}) to {out.folder}: "
        f"{written}, {out.truth.name}, {out.rig.name}" + (f"; preview {out.preview}" if out.preview else "")
    )
    return 0
