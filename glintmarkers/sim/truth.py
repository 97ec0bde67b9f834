"""Ground truth of rendered frames, and its JSON Lines form.

One :class:`FrameTruth` per frame, in the frames of ``glintmarkers.frames``: pixels in the eye
image (OpenCV convention, (0, 0) the centre of the top-left pixel), directions and positions in
the head frame, angles in degrees, distances in metres. ``truth.jsonl`` holds one
``FrameTruth.to_dict()`` per line; :func:`read_truth` reads it back.

The pupil ellipse is given as centre (x, y), *full* axis lengths (major, minor), as
``cv2.fitEllipse`` reports lengths, and the angle in degrees of the major axis from the image
+x axis toward +y, in [−90°, 90°).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

from glintmarkers.ellipse import Ellipse
from glintmarkers.errors import FormatError

TRUTH_FORMAT = "glintmarkers.sim.truth"
TRUTH_VERSION = 1


@dataclass(frozen=True)
class PupilTruth:
    """The entrance pupil's image (the toolkit's one :class:`~glintmarkers.ellipse.Ellipse`
    convention), and how much of it the lids leave uncovered."""

    ellipse: Ellipse
    visible_fraction: float


@dataclass(frozen=True)
class GlintTruth:
    """One patch's glint: the exact forward projection of the patch centre.

    ``visible`` is the optics model's visibility (on the corneal cap, facing camera and patch,
    inside the image) and not hidden by the eyelids. ``role`` is ``anchor``, ``corner`` or
    ``bit``; ``bit`` is the ID bit index or −1.
    """

    row: int
    col: int
    role: str
    bit: int
    pixel: tuple[float, float]
    visible: bool
    over_pupil: bool
    peak_dn: float


@dataclass(frozen=True)
class MarkerTruth:
    """One marker in one frame."""

    id: int
    code: int
    grid: int
    name: str
    R_HM: tuple[tuple[float, float, float], ...]
    yaw_deg: float
    pitch_deg: float
    roll_deg: float
    distance_m: float
    position_m: tuple[float, float, float]
    observation_angle_deg: float
    glints: tuple[GlintTruth, ...]

    @property
    def visible_count(self) -> int:
        return sum(g.visible for g in self.glints)


@dataclass(frozen=True)
class SpuriousTruth:
    """A bright spot that is not a marker patch (lens reflection or shiny object)."""

    kind: str
    pixel: tuple[float, float]
    visible: bool


@dataclass(frozen=True)
class FrameTruth:
    """Everything known about one rendered frame.

    ``gazed_marker_id`` is the id of the marker whose centre lies nearest the visual axis within
    the scene's tolerance, or ``None``. ``eyelid_closure`` is 0 (open) to 1 (shut);
    ``blinking`` is true while the closure exceeds 0.5 (the pupil is mostly hidden).
    """

    frame: int
    time_s: float
    gaze_dir_head: tuple[float, float, float]
    gazed_marker_id: int | None
    eyelid_closure: float
    blinking: bool
    pupil: PupilTruth
    cornea_centre_head_mm: tuple[float, float, float]
    markers: tuple[MarkerTruth, ...]
    spurious: tuple[SpuriousTruth, ...] = ()

    def marker(self, marker_id: int) -> MarkerTruth:
        for m in self.markers:
            if m.id == marker_id:
                return m
        raise KeyError(marker_id)

    def to_dict(self) -> dict:
        return {
            "frame": self.frame,
            "time_s": self.time_s,
            "gaze_dir_head": list(self.gaze_dir_head),
            "gazed_marker_id": self.gazed_marker_id,
            "eyelid_closure": self.eyelid_closure,
            "blinking": self.blinking,
            "pupil": {
                "centre_px": list(self.pupil.ellipse.centre),
                "axes_px": list(self.pupil.ellipse.axes),
                "angle_deg": self.pupil.ellipse.angle,
                "visible_fraction": self.pupil.visible_fraction,
            },
            "cornea_centre_head_mm": list(self.cornea_centre_head_mm),
            "markers": [
                {
                    "id": m.id,
                    "code": m.code,
                    "grid": m.grid,
                    "name": m.name,
                    "R_HM": [list(r) for r in m.R_HM],
                    "yaw_deg": m.yaw_deg,
                    "pitch_deg": m.pitch_deg,
                    "roll_deg": m.roll_deg,
                    "distance_m": m.distance_m,
                    "position_m": list(m.position_m),
                    "observation_angle_deg": m.observation_angle_deg,
                    "glints": [
                        {
                            "row": g.row,
                            "col": g.col,
                            "role": g.role,
                            "bit": g.bit,
                            "pixel": list(g.pixel),
                            "visible": g.visible,
                            "over_pupil": g.over_pupil,
                            "peak_dn": g.peak_dn,
                        }
                        for g in m.glints
                    ],
                }
                for m in self.markers
            ],
            "spurious": [{"kind": s.kind, "pixel": list(s.pixel), "visible": s.visible} for s in self.spurious],
        }

    @classmethod
    def from_dict(cls, d: dict) -> FrameTruth:
        p = d["pupil"]
        return cls(
            frame=int(d["frame"]),
            time_s=float(d["time_s"]),
            gaze_dir_head=tuple(d["gaze_dir_head"]),
            gazed_marker_id=d["gazed_marker_id"],
            eyelid_closure=float(d["eyelid_closure"]),
            blinking=bool(d["blinking"]),
            pupil=PupilTruth(
                Ellipse(*map(float, p["centre_px"]), *map(float, p["axes_px"]), float(p["angle_deg"])),
                float(p["visible_fraction"]),
            ),
            cornea_centre_head_mm=tuple(d["cornea_centre_head_mm"]),
            markers=tuple(
                MarkerTruth(
                    id=int(m["id"]),
                    code=int(m["code"]),
                    grid=int(m["grid"]),
                    name=m["name"],
                    R_HM=tuple(tuple(r) for r in m["R_HM"]),
                    yaw_deg=float(m["yaw_deg"]),
                    pitch_deg=float(m["pitch_deg"]),
                    roll_deg=float(m["roll_deg"]),
                    distance_m=float(m["distance_m"]),
                    position_m=tuple(m["position_m"]),
                    observation_angle_deg=float(m["observation_angle_deg"]),
                    glints=tuple(
                        GlintTruth(
                            int(g["row"]),
                            int(g["col"]),
                            g["role"],
                            int(g["bit"]),
                            tuple(g["pixel"]),
                            bool(g["visible"]),
                            bool(g["over_pupil"]),
                            float(g["peak_dn"]),
                        )
                        for g in m["glints"]
                    ),
                )
                for m in d["markers"]
            ),
            spurious=tuple(SpuriousTruth(s["kind"], tuple(s["pixel"]), bool(s["visible"])) for s in d.get("spurious", [])),
        )


def truth_header(scene_name: str, participant: int, fps: float, frames: int) -> dict:
    """The first line of ``truth.jsonl``: what the file is and what produced it."""
    return {
        "format": TRUTH_FORMAT,
        "version": TRUTH_VERSION,
        "scenario": scene_name,
        "participant": participant,
        "fps": fps,
        "frames": frames,
    }


def truth_line(truth: FrameTruth) -> str:
    return json.dumps(truth.to_dict(), separators=(",", ":"))


#: The largest truth file read (the longest session, 4 hours at 15 fps, writes about 700 MB).
MAX_TRUTH_BYTES = 1024**3


def read_truth(path: str | PathLike[str]) -> tuple[dict, list[FrameTruth]]:
    """Read ``truth.jsonl``: (header, frames)."""
    from glintmarkers.formats import parse_json, read_text_file

    path = Path(path)
    lines = read_text_file(path, max_bytes=MAX_TRUTH_BYTES).splitlines()
    if not lines:
        raise FormatError(path, None, "empty file")
    header = parse_json(lines[0], path=path, where="line 1")
    if not isinstance(header, dict) or header.get("format") != TRUTH_FORMAT:
        raise FormatError(path, "format", f"expected {TRUTH_FORMAT!r}")
    version = header.get("version", 0)
    if not isinstance(version, int) or isinstance(version, bool) or version > TRUTH_VERSION:
        raise FormatError(path, "version", f"must be a whole number up to {TRUTH_VERSION}, got {version!r}")
    frames = []
    for number, line in enumerate(lines[1:], start=2):
        try:
            frames.append(FrameTruth.from_dict(parse_json(line, path=path, where=f"line {number}")))
        except (KeyError, TypeError, ValueError, AttributeError) as error:
            raise FormatError(path, f"line {number}", f"bad frame record ({error.__class__.__name__})") from None
    return header, frames
