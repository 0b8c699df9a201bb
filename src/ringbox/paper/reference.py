"""The paper's tables and figure facts (Daisaka & Ida 1999), shipped with the package.

``data/paper_values.json`` holds the paper's Tables 1-4 and the facts of its figures in
machine-readable form; it ships with the package, so an installed ringbox (and CI on a bare
clone) can compare with the paper.
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources


@cache
def paper_values() -> dict:
    return json.loads(resources.files(__package__).joinpath("data/paper_values.json").read_text())


def table(name: str) -> list[dict]:
    """Rows of a paper table as dicts keyed by its columns (e.g. ``table("table1_vs_tau")``)."""
    t = paper_values()[name]
    return [dict(zip(t["columns"], row, strict=True)) for row in t["rows"]]
