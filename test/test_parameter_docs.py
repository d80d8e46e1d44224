# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The parameter tables of README.md and docs/NODE.md, and config/edgestereo.yaml, against
``PARAMETERS`` in edgestereo_ros/ros/node.py, the one place the names, defaults and descriptions are
declared.

Defaults are rendered in the tables as: a string in backticks (the empty string as ``''``), a
bool as ``true`` / ``false``, a number as Python's ``repr`` (``0.0``, ``0.01``, ``8294400``).
The descriptions are what ``ros2 param describe`` shows: one short clause each; measurements and
history belong in the docs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from edgestereo_ros.ros.node import PARAMETERS

REPO = Path(__file__).resolve().parent.parent
TABLES = {"README.md": REPO / "README.md", "docs/NODE.md": REPO / "docs" / "NODE.md"}
CONFIG = REPO / "config" / "edgestereo.yaml"
TYPES = {bool: "bool", int: "int", float: "double", str: "string"}
MAX_DESCRIPTION = 120
# words of a measurement or of history, which belong in the docs, not in a descriptor
NOT_IN_DESCRIPTIONS = ("EPE", "Motorcycle", "×", " ms", "measured", "stage ", "previous")


def render_default(value: Any) -> str:
    """A default as the tables write it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f"`{value}`" if value else "`''`"
    return repr(value)


def _cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.strip().strip("|").split("|")]


def parameter_table(path: Path) -> list[dict[str, str]]:
    """The rows of the first table after the heading "Parameters" in ``path``, as dicts keyed by
    the header's cells."""
    lines = path.read_text(encoding="utf-8").splitlines()
    heading = next(
        i
        for i, line in enumerate(lines)
        if line.startswith("#") and line.lstrip("#").strip().startswith("Parameters")
    )
    start = next(i for i in range(heading + 1, len(lines)) if lines[i].startswith("|"))
    header = _cells(lines[start])
    assert header[:1] == ["Name"] and "Default" in header, f"{path.name}: header {header}"
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        cells = _cells(line)
        assert len(cells) == len(header), f"{path.name}: {len(cells)} cells in {line!r}"
        rows.append(dict(zip(header, cells)))
    return rows


def _name(cell: str) -> str:
    assert cell.startswith("`") and cell.endswith("`"), f"name not in backticks: {cell!r}"
    return cell.strip("`")


@pytest.fixture(params=sorted(TABLES), scope="module")
def table(request) -> tuple[str, list[dict[str, str]]]:
    return request.param, parameter_table(TABLES[request.param])


def test_render_default():
    assert [render_default(v) for v in ("", "raw", True, False, 0, 0.0, 0.01, 8294400)] == [
        "`''`",
        "`raw`",
        "true",
        "false",
        "0",
        "0.0",
        "0.01",
        "8294400",
    ]


def test_each_table_lists_every_parameter_once_in_declaration_order(table):
    doc, rows = table
    names = [_name(row["Name"]) for row in rows]
    assert len(names) == len(set(names)), f"{doc}: a parameter listed twice: {names}"
    assert set(names) == set(PARAMETERS), (
        f"{doc}: missing {sorted(set(PARAMETERS) - set(names))}, "
        f"not declared {sorted(set(names) - set(PARAMETERS))}"
    )
    assert names == list(PARAMETERS), f"{doc}: not in the order of PARAMETERS"


def test_each_table_shows_the_declared_defaults(table):
    doc, rows = table
    shown = {_name(row["Name"]): row["Default"] for row in rows}
    expected = {name: render_default(spec.default) for name, spec in PARAMETERS.items()}
    wrong = {
        name: (shown.get(name), want) for name, want in expected.items() if shown.get(name) != want
    }
    assert not wrong, f"{doc}: default shown -> declared: {wrong}"


def test_node_table_shows_type_and_whether_settable_at_run_time():
    rows = {_name(row["Name"]): row for row in parameter_table(TABLES["docs/NODE.md"])}
    for name, spec in PARAMETERS.items():
        assert rows[name]["Type"] == TYPES[type(spec.default)], name
        assert rows[name]["Run time"] == ("read-only" if spec.read_only else "yes"), name


def test_config_file_sets_every_parameter_to_its_default():
    values = yaml.safe_load(CONFIG.read_text(encoding="utf-8"))["/**"]["ros__parameters"]
    assert list(values) == list(PARAMETERS), "config/edgestereo.yaml: not the declared names"
    for name, spec in PARAMETERS.items():
        # the type too: an int for a double parameter is refused at startup
        assert (type(values[name]), values[name]) == (type(spec.default), spec.default), (
            f"{name}: {values[name]!r} in the file, declared {spec.default!r}"
        )


@pytest.mark.parametrize("name", list(PARAMETERS))
def test_description_is_one_short_clause(name):
    description = PARAMETERS[name].description
    assert "\n" not in description and len(description) <= MAX_DESCRIPTION, (
        f"{name}: {len(description)} characters; the details belong in docs/NODE.md"
    )
    found = [word for word in NOT_IN_DESCRIPTIONS if word in description]
    assert not found, f"{name}: {found} in {description!r}; measurements belong in the docs"
