"""``glint-markers params``: print or save the detector's settings, to edit and pass to ``run --params``."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "params",
        help="print or save the detector's settings (edit them, then run --params FILE)",
        description=(
            "Print the detector's settings as JSON (every stage's, with their defaults), or write them to a file. "
            "Edit any subset and pass the file to 'glint-markers run --params FILE'. What each setting does: "
            "docs/parameters.md."
        ),
    )
    parser.add_argument("-o", "--output", metavar="PARAMS.json", help="write the settings here instead of printing them")
    parser.add_argument("--params", metavar="PARAMS.json", help="start from these settings instead of the defaults")
    parser.add_argument("--force", action="store_true", help="overwrite an existing output file")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import json

    from glintmarkers.params import PARAMS_FORMAT, PARAMS_VERSION, load_params, save_params
    from glintmarkers.pipeline.detector import DetectorParams

    params = DetectorParams() if args.params is None else load_params(DetectorParams, args.params)
    if args.output is None:
        document = {"format": PARAMS_FORMAT, "version": PARAMS_VERSION, "type": "DetectorParams", **params.to_dict()}
        print(json.dumps(document, indent=2, ensure_ascii=False))
        return 0
    path = save_params(params, args.output, overwrite=args.force)
    print(f"Wrote {path}")
    return 0
