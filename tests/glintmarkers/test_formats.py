import json

import pytest

from glintmarkers.errors import FormatError
from glintmarkers.formats import (
    dumps,
    layout_document,
    layout_from_dict,
    layout_to_dict,
    parse_document,
    read_layout,
)
from glintmarkers.layout import Corner, MarkerLayout


def lamp():
    return MarkerLayout(
        grid=3,
        pitch=75.0,
        patch_diameter=12.0,
        anchor_diameter=20.0,
        code=10,
        name="lamp",
        anchor_corner=Corner.BOTTOM_LEFT,
        min_gap=2.5,
    )


def write(tmp_path, doc, name="m.json"):
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return path


def test_layout_round_trip(tmp_path):
    path = write(tmp_path, dumps(layout_document(lamp())))
    assert read_layout(path) == lamp()
    doc = json.loads(path.read_text())
    assert doc["format"] == "glintmarkers.layout" and doc["version"] == 1
    assert doc["layout"]["bits"] == "01010" and doc["layout"]["pitch_mm"] == 75.0


def test_bits_alone_define_the_code():
    obj = layout_to_dict(lamp())
    del obj["code"]
    assert layout_from_dict(obj).code == 10


def test_optional_fields_default():
    layout = layout_from_dict({"grid": 4, "pitch_mm": 120, "patch_diameter_mm": 16, "anchor_diameter_mm": 30})
    assert (layout.code, layout.anchor_corner, layout.name, layout.id) == (0, Corner.TOP_RIGHT, "", None)


def doc_with(**changes):
    obj = layout_to_dict(lamp())
    obj.update(changes)
    return {"format": "glintmarkers.layout", "version": 1, "layout": obj}


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        (
            {"format": "glintmarkers.layout", "version": 2, "layout": {}},
            "field 'version': glintmarkers.layout version 2 is newer",
        ),
        ({"format": "something.else", "version": 1}, "field 'format': must be"),
        ({"format": "glintmarkers.layout", "version": "1"}, "field 'version': must be a whole number"),
        ({"format": "glintmarkers.layout", "version": 1}, "field 'layout': missing"),
        (doc_with(pitch_mm="75"), "field 'layout.pitch_mm': must be a number of millimetres"),
        (doc_with(pitch_mm=-75), "field 'layout.pitch_mm': must be positive"),
        (doc_with(grid=3.5), "field 'layout.grid': must be a whole number"),
        (doc_with(bits="0101"), "field 'layout.bits': a 3×3 grid has 5 ID bits, got 4"),
        (doc_with(bits="01012"), "field 'layout.bits': bits must be a string of 0s and 1s"),
        (doc_with(code=11), "field 'layout.bits': '01010' is code 10, but code is 11"),
        (doc_with(anchor_corner="up"), "field 'layout.anchor_corner': must be one of"),
        (doc_with(anchor_corner=["top-right"]), "field 'layout.anchor_corner': must be one of"),
        (doc_with(pitch=75), "field 'layout.pitch': unknown field"),
        (doc_with(patch_diameter_mm=20), "field 'layout': orientation anchor"),
        ({"format": "glintmarkers.layout", "version": 1, "layout": [1]}, "field 'layout': must be an object, got an array"),
        ("{not json", "not valid JSON"),
        ("[1, 2]", "must hold a JSON object, got an array"),
    ],
)
def test_malformed_documents_name_file_and_field(tmp_path, doc, message):
    path = write(tmp_path, doc)
    with pytest.raises(FormatError) as caught:
        read_layout(path)
    text = str(caught.value)
    assert text.startswith(f"{path}: ") and message in text
    assert "\n" not in text


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(FormatError, match="no such file"):
        read_layout(tmp_path / "absent.json")
    with pytest.raises(FormatError, match="is a folder"):
        read_layout(tmp_path)


def test_library_document_is_not_a_layout(tmp_path):
    path = write(tmp_path, {"format": "glintmarkers.library", "version": 1, "layouts": []})
    with pytest.raises(FormatError, match="expected a layout"):
        read_layout(path)


def test_parse_document_without_a_file():
    with pytest.raises(FormatError, match="<document>: field 'format'"):
        parse_document("{}")


def test_unreadable_file(tmp_path, monkeypatch):
    path = write(tmp_path, dumps(layout_document(lamp())))

    def denied(file, *args, **kwargs):
        raise PermissionError(13, "Permission denied", str(file))

    monkeypatch.setattr("glintmarkers.formats.open", denied, raising=False)
    with pytest.raises(FormatError, match=r"m.json: cannot be read: Permission denied"):
        read_layout(path)
