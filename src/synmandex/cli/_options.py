"""Command-line options that several commands share (typer ``Annotated`` aliases)."""

from __future__ import annotations

from typing import Annotated

import typer

#: ``--objects``: what ``generate`` and ``bench paper`` run on (repeatable, comma-separated).
ObjectsOption = Annotated[
    list[str],
    typer.Option(
        "--objects",
        help="Library names (mug,box, mug/7), mesh files or a manifest .json; repeat or use commas.",
    ),
]
