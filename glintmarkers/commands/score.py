"""``glint-markers score``: score a run's results against the simulator's ground truth."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "score",
        help="score results.jsonl against a simulated session's truth.jsonl",
        description=(
            "Score the detector's per-frame results (glint-markers run --jsonl) against the ground truth the simulator "
            "wrote (glint-markers simulate): gazed-ID accuracy per frame and with 5-frame votes, no-answer and "
            "wrong-ID rates, the confusion matrix, pupil centre error, and orientation and distance MAE/R² when the "
            "results carry them (a run with --calibration). Scored frames: with announced trials (Study 2), frames at "
            "least --settle seconds after each onset; otherwise frames at least --settle after the true gazed marker "
            "changed. Results pair with truth by frame number."
        ),
    )
    parser.add_argument("results", metavar="RESULTS.jsonl", help="the detector's results, one JSON object per frame")
    parser.add_argument("truth", metavar="TRUTH.jsonl", help="the simulator's truth.jsonl")
    parser.add_argument(
        "--settle", type=float, default=3.0, metavar="S", help="skip this long after each target change (default 3, the paper's)"
    )
    parser.add_argument("--vote", type=int, default=5, metavar="N", help="vote window, frames (default 5, the paper's)")
    parser.add_argument("--json", action="store_true", help="print the scores as JSON")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from glintmarkers.cli_support import print_json
    from glintmarkers.errors import UsageError
    from glintmarkers.evaluation.records import read_frame_records
    from glintmarkers.evaluation.scoring import score_recording
    from glintmarkers.sim.truth import read_truth

    if args.settle < 0:
        raise UsageError(f"--settle must be 0 or more, got {args.settle}")
    if args.vote < 1:
        raise UsageError(f"--vote must be 1 or more, got {args.vote}")
    records = read_frame_records(args.results)
    header, truths = read_truth(args.truth)
    scores = score_recording(records, header, truths, settle_s=args.settle, window=args.vote)
    if scores["frames"]["matched"] == 0:
        from glintmarkers.errors import GlintError

        raise GlintError(f"{args.results}: no result's frame number appears in {args.truth}")
    if args.json:
        print_json(scores)
    else:
        print(describe(scores))
    return 0


def describe(scores: dict) -> str:
    """A human summary of :func:`~glintmarkers.evaluation.scoring.score_recording`'s document."""
    f = scores["frames"]
    lines = [f"{f['matched']} frames matched ({f['results']} results, {f['truth']} truth); "
             f"{scores['scored_frames']} scored (≥ {scores['settle_s']:g} s after each target change)"]  # fmt: skip
    for key, label in (("per_frame", "per frame"), ("voted_5", f"{scores['vote_window']}-frame vote")):
        t = scores[key]
        per = "  ".join(f"{k}: {_pct(v['accuracy'])}" for k, v in t["per_target"].items())
        lines.append(f"gazed ID {label}: {_pct(t['accuracy'])} of answered ({per}); no answer {_pct(t['no_id_rate'])}, "
                     f"wrong valid ID {_pct(t['wrong_valid_id_rate'])} of answered")  # fmt: skip
        if t["failure_stages"]:
            lines.append("  not correct, by stage: " + ", ".join(f"{k} {v}" for k, v in t["failure_stages"].items()))
    confusion = scores["per_frame"]["confusion"]
    if confusion:
        lines.append("confusion per frame (target: predicted × frames): " + "; ".join(
            f"{t}: " + ", ".join(f"{p}×{n}" for p, n in row.items()) for t, row in confusion.items()))  # fmt: skip
    pupil = scores["pupil"]
    lines.append(f"pupil centre within 1 px in {_pct(pupil['within_1px'])} of {pupil['open_frames']} open-eye frames "
                 f"(median {pupil['median_error_px']} px); {pupil['hidden_frames_flagged_blink']}/{pupil['hidden_frames']} hidden-pupil frames flagged")  # fmt: skip
    if "orientation" in scores:
        o = scores["orientation"]
        lines.append(
            "orientation MAE: "
            + ", ".join(f"{a} {o[a]['mae_deg']}°" for a in ("roll", "pitch", "yaw"))
            + f" over {o['frames']} frames"
        )
    if "distance" in scores:
        d = scores["distance"]
        lines.append(f"distance MAE {d['mae_m']} m, R² {d['r2_frames']} over {d['frames']} frames")
    return "\n".join(lines)


def _pct(value) -> str:
    return "n/a" if value is None else f"{100 * value:.1f}%"
