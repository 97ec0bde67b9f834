"""Settings records: documented fields, JSON round trips, one-line errors, generated docs, ``--params``."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from glintmarkers.cli import main
from glintmarkers.errors import FormatError
from glintmarkers.params import Params, generated_docs, load_params, save_params
from glintmarkers.pipeline.detector import DetectorParams

REPO = Path(__file__).resolve().parents[2]


def records(root: type[Params] = DetectorParams) -> list[type[Params]]:
    found = [root]
    for f in dataclasses.fields(root):
        value = getattr(root(), f.name)
        if isinstance(value, Params):
            found += records(type(value))
    return found


@pytest.mark.parametrize("record", records(), ids=lambda r: r.__name__)
def test_every_setting_is_documented(record):
    for f in dataclasses.fields(record):
        assert f.metadata.get("doc", "").strip().endswith((".", ")")), f"{record.__name__}.{f.name} has no doc"
        assert "unit" in f.metadata, f"{record.__name__}.{f.name} has no unit"


def test_round_trip_through_json():
    params = DetectorParams()
    changed = dataclasses.replace(params, glints=dataclasses.replace(params.glints, k_noise=7.0), range_m=(1.5, 4.0))
    again = DetectorParams.from_dict(json.loads(json.dumps(changed.to_dict())))
    assert again == changed and again != params
    assert DetectorParams.from_dict({}) == params  # a subset keeps the other defaults


@pytest.mark.parametrize(
    ("document", "message"),
    [
        ({"glints": {"k_noize": 1}}, "field 'glints.k_noize': unknown setting of GlintParams"),
        ({"max_pose_error_px": "2"}, "field 'max_pose_error_px': must be a number, got '2'"),
        ({"pose_memory_frames": 1.5}, "field 'pose_memory_frames': must be a whole number, got 1.5"),
        ({"identify": {"mirrored": 1}}, "field 'identify.mirrored': must be true or false, got 1"),
        ({"range_m": 2.0}, "field 'range_m': must be a list, got 2.0"),
        ({"range_m": [3.0, 2.0]}, "range_m must satisfy 0 < near ≤ far, got 3..2 m"),
        ({"glints": []}, "field 'glints': must be an object of settings"),
    ],
)
def test_bad_settings_name_the_field(document, message):
    with pytest.raises(FormatError) as caught:
        DetectorParams.from_dict(document, path="p.json")
    assert str(caught.value) == f"p.json: {message}"


def test_save_and_load(tmp_path):
    path = save_params(DetectorParams(), tmp_path / "p.json")
    assert load_params(DetectorParams, path) == DetectorParams()
    (tmp_path / "v.json").write_text(json.dumps({"format": "glintmarkers.params", "version": 9}))
    with pytest.raises(FormatError, match=r"v\.json: field 'version': must be 1, got 9"):
        load_params(DetectorParams, tmp_path / "v.json")
    (tmp_path / "deep.json").write_text("[" * 100000)
    with pytest.raises(FormatError, match=r"deep\.json"):
        load_params(DetectorParams, tmp_path / "deep.json")


def test_docs_are_generated_from_the_fields():
    """docs/parameters.md is regenerated with `python -m glintmarkers.params > docs/parameters.md`."""
    assert (REPO / "docs" / "parameters.md").read_text(encoding="utf-8") == generated_docs(DetectorParams)


def test_cli_params_then_run_with_them(tmp_path, capsys):
    assert main(["params", "-o", str(tmp_path / "p.json")]) == 0
    assert capsys.readouterr().out.startswith("Wrote ")
    document = json.loads((tmp_path / "p.json").read_text())
    document["identify"]["max_bit_errors"] = 0
    (tmp_path / "p.json").write_text(json.dumps(document))
    frames = tmp_path / "frames"
    frames.mkdir()
    import cv2

    cv2.imwrite(str(frames / "0.png"), np.full((480, 640), 120, np.uint8))
    code = main(["run", str(frames), "--library", "paper-3x3", "--params", str(tmp_path / "p.json"), "--no-progress"])
    assert code == 0
    assert json.loads(capsys.readouterr().out.splitlines()[0])["blink"] is True
    document["identify"]["max_droped"] = 1
    (tmp_path / "p.json").write_text(json.dumps(document))
    assert main(["run", str(frames), "--library", "paper-3x3", "--params", str(tmp_path / "p.json")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "p.json" in err[0] and "identify.max_droped" in err[0]
