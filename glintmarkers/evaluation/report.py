"""The evaluation report: ``index.md`` (every table beside the paper's figure), ``summary.json``,
``frames.csv`` (one row per scored frame), PNG plots (with the ``plots`` extra: matplotlib) and
a gallery frame per condition with the detector's overlay.
"""

from __future__ import annotations

import csv
import io
import json
import math
import platform
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import glintmarkers
from glintmarkers.errors import GlintError
from glintmarkers.evaluation.scoring import STAGES, file_stage, is_open, pupil_error_px, trial_frames
from glintmarkers.fileio import atomic_write_bytes, atomic_write_text

#: The paper's published figures (real eyes), shown beside ours.
PAPER = {
    "study2_per_frame": "94–99 %",
    "study2_voted": "96–99 %",
    "study1_aligned": {  # 24 cm layout, head aligned: (roll, pitch, yaw) per distance
        "2": ("≈ 3", "9–10", "7.6"),
        "3": ("≈ 3", "9–10", "9.7"),
        "4": ("≈ 3", "9–10", "9.4"),
    },
    "study1_offset": {"2": ("≈ 7", "≈ 12", "12.8"), "3": ("≈ 7", "≈ 12", "—"), "4": ("≈ 7", "≈ 12", "13.3")},
    "study1_distance": ("0.120", "0.955"),
    "sizes": {12: (3.64, 10.23, 10.33, 0.124), 24: (3.28, 9.16, 8.90, 0.120), 36: (3.01, 8.90, 8.25, 0.116)},
    "study3_20": {"2": ("5.6–7.2", "≈ 12", "11.7"), "3": ("5.6–7.2", "≈ 12", "—"), "4": ("5.6–7.2", "≈ 12", "14.6")},
    "study3_distance": ("0.143", "0.924"),
}

STAGE_NOTES = {
    "blink": "the eye was closed (no answer is expected)",
    "pupil": "open eye, but the pupil was missed, flagged as a blink or misplaced by > 5 px",
    "hidden": "some of the target's glints were not visible over the pupil (lids, lashes, stray light, pupil edge)",
    "glints": "a visible glint was not detected",
    "cluster": "all glints found but not grouped as one marker",
    "ID": "one cluster held the marker but it was rejected or read as another ID",
    "gaze": "the marker was identified, but another (or none) was chosen as gazed",
    "vote": "most frames of the window were right, the vote was not",
}


def prepare_folder(output, overwrite: bool) -> Path:
    """``output`` as a folder to write into, created; a non-empty one needs ``overwrite``
    (the report and the demo both write a folder of outputs)."""
    folder = Path(output)
    if folder.exists() and not folder.is_dir():
        raise GlintError(f"{folder}: exists and is not a folder")
    if folder.is_dir() and any(folder.iterdir()) and not overwrite:
        raise GlintError(f"{folder}: folder is not empty; write into it with overwrite=True (--force)")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise GlintError(f"{folder}: cannot create the folder ({error.strerror})") from None
    return folder


def _pct(value) -> str:
    return "—" if value is None or (isinstance(value, float) and not math.isfinite(value)) else f"{100 * value:.1f} %"


def _num(value, digits: int = 2, unit: str = "") -> str:
    return "—" if value is None else f"{value:.{digits}f}{unit}"


def _table(header: Sequence[str], rows: Sequence[Sequence]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return out + [""]


# --------------------------------------------------------------------------------------------
# Markdown
# --------------------------------------------------------------------------------------------


def _confusion_rows(tally: dict, targets: list[int]) -> tuple[list[str], list[list[str]]]:
    header = ["target"] + [str(t) for t in targets] + ["Others", "no answer"]
    rows = []
    for t in targets:
        row = tally["confusion"].get(str(t), {})
        answered = sum(n for k, n in row.items() if k != "none")
        total = answered + row.get("none", 0)
        cells = [f"{100 * row.get(str(p), 0) / answered:.1f}" if answered else "—" for p in targets]
        others = sum(n for k, n in row.items() if k != "none" and int(k) not in targets)
        cells.append(f"{100 * others / answered:.1f}" if answered else "—")
        cells.append(f"{row.get('none', 0)}/{total}")
        rows.append([str(t), *cells])
    return header, rows


def _stage_rows(stages: dict, total: int) -> list[list[str]]:
    return [[s, str(stages[s]), _pct(stages[s] / total) if total else "—", STAGE_NOTES[s]] for s in STAGES if stages.get(s)]


def _study2_md(entry: dict, label: str, plots: dict) -> list[str]:
    pooled = entry["pooled"]
    targets = entry["targets"]
    pf, voted = pooled["per_frame"], pooled["voted_5"]
    lines = [f"### Study 2 — {label}", ""]
    rows = [
        [str(t), _pct(pf["per_target"][str(t)]["accuracy"]), _pct(voted["per_target"][str(t)]["accuracy"]),
         _pct(pf["per_target"][str(t)]["strict_accuracy"]),
         f"{pf['per_target'][str(t)]['none']}/{pf['per_target'][str(t)]['correct'] + pf['per_target'][str(t)]['wrong'] + pf['per_target'][str(t)]['none']}"]
        for t in targets
    ]  # fmt: skip
    rows.append(["all", _pct(pf["accuracy"]), _pct(voted["accuracy"]), _pct(pf["strict_accuracy"]), f"{_pct(pf['no_id_rate'])}"])
    lines += _table(
        ["marker", f"per frame (paper {PAPER['study2_per_frame']})", f"5-frame vote (paper {PAPER['study2_voted']})",
         "per frame, no answer = wrong", "no answer"],
        rows,
    )  # fmt: skip
    lines += [
        f"Wrong valid IDs: {_pct(pf['wrong_valid_id_rate'])} of answered frames, {_pct(voted['wrong_valid_id_rate'])} of answered votes. "
        f"{pf['frames']} scored frames (≥ settle time after each onset), {voted['frames']} votes; "
        f"pupil centre within 1 px in {_pct(pooled['pupil']['within_1px'])} of {pooled['pupil']['open_frames']} open-eye frames.",
        "",
        "Per-frame confusion (% of answered frames; rows: the announced target):",
        "",
    ]
    header, crow = _confusion_rows(pf, targets)
    lines += _table(header, crow)
    lines += ["Voted confusion:", ""]
    header, crow = _confusion_rows(voted, targets)
    lines += _table(header, crow)
    if pf["failure_stages"]:
        lines += ["Why frames were not correct (per frame):", ""]
        lines += _table(["stage", "frames", "of scored", "meaning"], _stage_rows(pf["failure_stages"], pf["frames"]))
    if voted["failure_stages"]:
        lines += ["Why votes were not correct:", ""]
        lines += _table(["stage", "votes", "of votes", "meaning"], _stage_rows(voted["failure_stages"], voted["frames"]))
    for name in ("confusion",):
        if name in plots:
            lines += [f"![Study 2 confusion, {label}]({plots[name]})", ""]
    return lines


def _board_md(entry: dict, study: str, label: str, plots: dict) -> list[str]:
    lines = [f"### Study {study} — {label}", ""]
    rows = []
    stages_total: Counter = Counter()
    for name, d in entry["detection"].items():
        rows.append([name, f"{d['reported']}/{d['readable_frames']}", _pct(d["rate"])])
        stages_total.update(d["failure_stages"])
    lines += [
        "Board detection: frames where all 16 glints are visible over the pupil, and those in which the board was reported.",
        "",
    ]
    lines += _table(["recording", "reported / readable", "rate"], rows)
    if stages_total:
        total = sum(stages_total.values())
        lines += ["Open-eye frames without the board, by stage:", ""]
        lines += _table(["stage", "frames", "of those", "meaning"], _stage_rows(dict(stages_total), total))
    if "detection" in plots:
        lines += [f"![Board detection, Study {study}, {label}]({plots['detection']})", ""]
    if entry.get("orientation") is None:
        lines += [f"Orientation and distance: {entry['calibration']}. The paper's figures, for when they are:", ""]
        lines += _paper_pose_tables(study)
        return lines
    lines += _orientation_md(entry, study)
    if "orientation" in plots:
        lines += [f"![Orientation MAE, Study {study}, {label}]({plots['orientation']})", ""]
    if "distance" in plots:
        lines += [f"![Distance, Study {study}, {label}]({plots['distance']})", ""]
    return lines


def _paper_pose_tables(study: str) -> list[str]:
    if study == "1":
        rows = [[d, *PAPER["study1_aligned"][d], *PAPER["study1_offset"][d]] for d in ("2", "3", "4")]
        out = _table(
            [
                "distance (m)",
                "roll, aligned",
                "pitch, aligned",
                "yaw, aligned",
                "roll, 20° turn",
                "pitch, 20° turn",
                "yaw, 20° turn",
            ],
            rows,
        )
        out += [
            f"Distance (24 cm, both head conditions): MAE {PAPER['study1_distance'][0]} m, R² {PAPER['study1_distance'][1]}.",
            "",
        ]
        out += _table(
            ["span (cm)", "roll (°)", "pitch (°)", "yaw (°)", "distance (m)"], [[k, *v] for k, v in PAPER["sizes"].items()]
        )
        return out
    rows = [[d, *PAPER["study3_20"][d]] for d in ("2", "3", "4")]
    out = _table(["distance (m)", "roll, 20° offset", "pitch, 20° offset", "yaw, 20° offset"], rows)
    return out + [f"Distance (10° and 20° pooled): MAE {PAPER['study3_distance'][0]} m, R² {PAPER['study3_distance'][1]}.", ""]


def _orientation_md(entry: dict, study: str) -> list[str]:
    lines = ["Orientation MAE (°, 24 cm layout; mean ± SD across participants; paper in brackets):", ""]
    rows = []
    for variant, per in entry["orientation"].items():
        for d, s in sorted(per.items(), key=lambda kv: float(kv[0])):
            key = str(int(float(d)))
            paper = (
                (PAPER["study1_aligned"] if variant == "0" else PAPER["study1_offset"]).get(key)
                if study == "1"
                else PAPER["study3_20"].get(key)
                if variant == "20"
                else None
            )
            cells = [
                f"{_num(s[a]['mae_deg'], 1)} ± {_num(s[a]['sd_deg'], 1)}" + (f" ({paper[k]})" if paper else "")
                for k, a in enumerate(("roll", "pitch", "yaw"))
            ]
            rows.append([f"{variant}°", d, *cells, s["frames"]])
    lines += _table(["head turn" if study == "1" else "gaze offset", "distance (m)", "roll", "pitch", "yaw", "frames"], rows)  # fmt: skip
    dist = entry["distance"]
    paper = PAPER["study1_distance"] if study == "1" else PAPER["study3_distance"]
    lines += [
        f"Distance: MAE {_num(dist['mae_m'], 3)} m per frame (paper {paper[0]} m), R² {_num(dist['r2_binned'], 3)} on the 10 cm bins "
        f"(paper {paper[1]}), {_num(dist['r2_frames'], 3)} per frame; {dist['frames']} frames.",
        "",
    ]
    if study == "1" and entry.get("sizes"):
        rows = []
        for span, s in sorted(entry["sizes"].items(), key=lambda kv: int(kv[0])):
            o = s["orientation_aligned"]
            paper = PAPER["sizes"][int(span)]
            rows.append([span, f"{_num(o['roll']['mae_deg'])} ({paper[0]})", f"{_num(o['pitch']['mae_deg'])} ({paper[1]})",
                         f"{_num(o['yaw']['mae_deg'])} ({paper[2]})", f"{_num(s['distance']['mae_m'], 3)} ({paper[3]})"])  # fmt: skip
        lines += [
            "Marker size (four-corner subsets; orientation head-aligned, distance both head conditions; paper in brackets):",
            "",
        ]
        lines += _table(["span (cm)", "roll (°)", "pitch (°)", "yaw (°)", "distance (m)"], rows)
    return lines


def index_markdown(summary: dict, plots: dict, gallery: dict) -> str:
    """The report's front page."""
    lines = [
        "# GlintMarkers evaluation: the paper's three studies in simulation",
        "",
        f"Command: `{summary['command']}`  ",
        f"glintmarkers {glintmarkers.__version__}, Python {platform.python_version()}, NumPy {np.__version__}, "
        f"OpenCV {_cv2_version()}; {summary['recordings']} recordings ({summary['cached_recordings']} from the cache), "
        f"{summary['frames']} frames; render {summary['render_s']:.0f} s and detect {summary['detect_s']:.0f} s (summed over the workers), "
        f"{summary['wall_s']:.0f} s wall on {summary['jobs']} job(s).",
        "",
        "Protocol: " + ", ".join(f"{k} {v}" for k, v in summary["protocol"].items()) + ".",
        "",
        "Simulation is not evidence of the real world: these figures say what the method does on the renderer's eyes under "
        "each imaging condition (`glintmarkers.sim.realism`), beside what the paper measured on real ones.",
        "",
    ]
    for key, entry in summary["scores"].items():
        condition, method = key.split("/")
        label = f"{condition} imaging, pose method {method}"
        lines += [f"## {label}", ""]
        for study in summary["studies"]:
            if study == "2":
                lines += _study2_md(entry["2"], label, plots.get((key, "2"), {}))
            else:
                lines += _board_md(entry[study], study, label, plots.get((key, study), {}))
    if gallery:
        lines += [
            "## Gallery",
            "",
            "One Study 2 frame per condition with the detector's overlay (pupil, gaze, identified markers):",
            "",
        ]
        lines += [f"![{c}]({path})" for c, path in gallery.items()] + [""]
    lines += ["## Scoring rules", "", "See `glintmarkers.evaluation.scoring` (and docs/results.md): frames ≥ settle time after each "
              "Study 2 onset; votes over non-overlapping 5-frame windows, ties to the lowest mean reprojection error; "
              "MAE within then across participants; 10 cm distance bins.", ""]  # fmt: skip
    return "\n".join(lines)


def _cv2_version() -> str:
    import cv2

    return cv2.__version__


# --------------------------------------------------------------------------------------------
# Frames CSV
# --------------------------------------------------------------------------------------------

CSV_COLUMNS = (
    "condition", "method", "study", "participant", "recording", "frame", "t", "target", "gazed_id", "correct", "stage",
    "eye_open", "pupil_error_px", "board_reported", "true_distance_m", "true_yaw_deg", "true_pitch_deg", "true_roll_deg",
    "raw_norm_t_m",
)  # fmt: skip


def frames_csv(done) -> str:
    """One row per processed frame of every recording."""
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(CSV_COLUMNS)
    for item in done:
        unit, r = item.unit, item.unit.recording
        by_frame = {rec.frame: rec for rec in item.records}
        targets = {}
        if unit.study == "2":
            trials = [(float(t["onset_s"]), int(t["marker_id"])) for t in item.header["trials"]]
            fps = float(item.header["fps"])
            for frames, target in trial_frames(trials, fps, item.header["frames"] / fps, unit.protocol.settle_s):
                targets.update(dict.fromkeys(frames, target))
        for frame, truth in sorted(item.truths.items()):
            record = by_frame.get(frame)
            target = targets.get(frame)
            board = truth.markers[0] if unit.study != "2" else None
            reported = None if board is None or record is None else record.marker(board.id)
            stage = item.stages.get(frame)
            if stage is None and target is not None:
                stage = file_stage(record, truth, target)
            writer.writerow(
                [
                    r.condition, unit.method, unit.study, r.participant, r.label, frame, f"{truth.time_s:.4f}",
                    "" if target is None else target,
                    "" if record is None or record.gazed_id is None else record.gazed_id,
                    "" if target is None else int(record is not None and record.gazed_id == target),
                    stage or "", int(is_open(truth)),
                    f"{pupil_error_px(record, truth):.3f}" if is_open(truth) else "",
                    "" if board is None else int(reported is not None),
                    "" if board is None else f"{board.distance_m:.4f}",
                    *(["", "", ""] if board is None else [f"{board.yaw_deg:.3f}", f"{board.pitch_deg:.3f}", f"{board.roll_deg:.3f}"]),
                    "" if reported is None or reported.norm_t is None else f"{reported.norm_t:.5f}",
                ]
            )  # fmt: skip
    return buffer.getvalue()


# --------------------------------------------------------------------------------------------
# Plots (optional: matplotlib)
# --------------------------------------------------------------------------------------------


def _matplotlib():
    try:
        import matplotlib
    except ImportError:
        return None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, figure, folder: Path, name: str) -> str:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    plt.close(figure)
    atomic_write_bytes(folder / "plots" / name, buffer.getvalue())
    return f"plots/{name}"


def make_plots(folder: Path, summary: dict) -> dict:
    """PNG plots per condition and study; ``{}`` without matplotlib."""
    plt = _matplotlib()
    if plt is None:
        return {}
    (folder / "plots").mkdir(exist_ok=True)
    out: dict = {}
    for key, entry in summary["scores"].items():
        slug = key.replace("/", "-")
        for study, scores in entry.items():
            mine = out.setdefault((key, study), {})
            if study == "2":
                mine["confusion"] = _plot_confusion(plt, folder, scores, slug)
                continue
            mine["detection"] = _plot_detection(plt, folder, scores, study, slug)
            if scores.get("orientation"):
                mine["orientation"] = _plot_orientation(plt, folder, scores, study, slug)
                mine["distance"] = _plot_distance(plt, folder, scores, study, slug)
    return out


def _plot_confusion(plt, folder, scores, slug) -> str:
    targets = scores["targets"]
    figure, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for ax, (title, tally) in zip(
        axes, (("per frame", scores["pooled"]["per_frame"]), ("5-frame vote", scores["pooled"]["voted_5"]))
    ):
        matrix = np.zeros((len(targets), len(targets) + 1))
        for i, t in enumerate(targets):
            row = tally["confusion"].get(str(t), {})
            answered = sum(n for k, n in row.items() if k != "none") or 1
            for k, n in row.items():
                if k == "none":
                    continue
                j = targets.index(int(k)) if int(k) in targets else len(targets)
                matrix[i, j] += 100.0 * n / answered
        ax.imshow(matrix, cmap="Blues", vmin=0, vmax=100)
        for (i, j), v in np.ndenumerate(matrix):
            ax.text(j, i, f"{v:.1f}", ha="center", va="center", fontsize=8, color="white" if v > 50 else "black")
        ax.set_xticks(range(len(targets) + 1), [str(t) for t in targets] + ["Others"])
        ax.set_yticks(range(len(targets)), [str(t) for t in targets])
        ax.set_xlabel("predicted gazed ID")
        ax.set_ylabel("target")
        ax.set_title(f"Study 2, {title} (%)")
    return _save(plt, figure, folder, f"study2-confusion-{slug}.png")


def _plot_detection(plt, folder, scores, study, slug) -> str:
    names = list(scores["detection"])
    rates = [100 * (scores["detection"][n]["rate"] or 0) for n in names]
    figure, ax = plt.subplots(figsize=(7, 3.2))
    ax.bar(range(len(names)), rates, color="tab:blue")
    ax.set_xticks(range(len(names)), names, rotation=30, ha="right", fontsize=8)
    ax.set_ylim(0, 105)
    ax.set_ylabel("board reported (%)")
    ax.set_title(f"Study {study}: board detection when all glints are over the pupil")
    return _save(plt, figure, folder, f"study{study}-detection-{slug}.png")


def _plot_orientation(plt, folder, scores, study, slug) -> str:
    figure, axes = plt.subplots(1, len(scores["orientation"]), figsize=(4.5 * len(scores["orientation"]), 3.4), squeeze=False)
    for ax, (variant, per) in zip(axes[0], scores["orientation"].items()):
        distances = sorted(per, key=float)
        for k, axis in enumerate(("roll", "pitch", "yaw")):
            means = [per[d][axis]["mae_deg"] or 0 for d in distances]
            sds = [per[d][axis]["sd_deg"] or 0 for d in distances]
            ax.bar(np.arange(len(distances)) + (k - 1) * 0.27, means, 0.27, yerr=sds, capsize=3, label=axis)
        ax.set_xticks(range(len(distances)), [f"{d} m" for d in distances])
        ax.set_ylabel("MAE (°)")
        ax.set_title(f"{'head turn' if study == '1' else 'gaze offset'} {variant}°")
        ax.legend(fontsize=8)
    return _save(plt, figure, folder, f"study{study}-orientation-{slug}.png")


def _plot_distance(plt, folder, scores, study, slug) -> str:
    bins = scores["distance"]["bins"]
    figure, ax = plt.subplots(figsize=(4.2, 4.0))
    true = [b["true_m"] for b in bins]
    ax.errorbar(true, [b["est_m"] for b in bins], yerr=[b["sd_m"] or 0 for b in bins], fmt="o", capsize=3)
    lo, hi = (min(true) - 0.2, max(true) + 0.2) if true else (1.5, 4.5)
    ax.plot([lo, hi], [lo, hi], "k--", lw=1)
    ax.set_xlabel("true distance (m)")
    ax.set_ylabel("estimated distance (m)")
    ax.set_title(f"Study {study}: distance (10 cm bins)")
    return _save(plt, figure, folder, f"study{study}-distance-{slug}.png")


# --------------------------------------------------------------------------------------------
# Gallery
# --------------------------------------------------------------------------------------------


def gallery(folder: Path, conditions: Sequence[str], protocol) -> dict:
    """One Study 2 frame per condition (participant 1, 3.5 s into its first trial) with the overlay."""
    import cv2

    from glintmarkers.bundled import open_library
    from glintmarkers.evaluation.loop import Recording, run_recording
    from glintmarkers.pipeline.detector import Detector
    from glintmarkers.pipeline.overlay import draw_overlay

    out = {}
    (folder / "gallery").mkdir(exist_ok=True)
    for condition in conditions:
        recording = Recording("study2", 1, condition, protocol.seed, sweeps=1, fixation_s=protocol.fixation_s)
        built = recording.build()
        frame = int(round(3.5 * built[0].fps))
        shots: list = []

        def keep(image, result, truth, shots=shots):
            shots.append(draw_overlay(image, result, max_width=1600))

        detector = Detector(open_library("paper-3x3"), built[1].camera)
        run_recording(recording, detector, [range(frame - 4, frame + 1)], on_frame=keep, built=built)
        ok, data = cv2.imencode(".png", shots[-1])
        if ok:
            atomic_write_bytes(folder / "gallery" / f"{condition}.png", data.tobytes())
            out[condition] = f"gallery/{condition}.png"
    return out


def write_report(folder: Path, summary: dict, done, *, recordings: bool = False) -> None:
    """Write every report file into ``folder``."""
    from glintmarkers.evaluation.studies import Protocol

    protocol = Protocol(**{k: tuple(v) if isinstance(v, list) else v for k, v in summary["protocol"].items()})
    plots = make_plots(folder, summary)
    shots = gallery(folder, summary["conditions"], protocol)
    if recordings:
        for item in done:
            sub = folder / "recordings" / f"{item.unit.recording.condition}-{item.unit.method}" / item.unit.recording.label
            sub.mkdir(parents=True, exist_ok=True)
            atomic_write_text(sub / "results.jsonl", item.results_text)
            atomic_write_text(sub / "truth.jsonl", item.truth_text)
    atomic_write_text(folder / "frames.csv", frames_csv(done))
    atomic_write_text(
        folder / "summary.json",
        json.dumps({**summary, "plots": sorted({p for d in plots.values() for p in d.values()})}, indent=1),
    )
    text = index_markdown(summary, plots, shots)
    if not plots:
        text += '\nPlots need matplotlib: `pip install "glintmarkers[plots]"`.\n'
    atomic_write_text(folder / "index.md", text)
