"""``granhydro keys``: the key table comes from the definitions the loader enforces. Every key has a unit and a
meaning, and every range it prints is refused just outside by the loader, naming the key (so the table users read
is the one the code applies)."""
from __future__ import annotations

import dataclasses
import subprocess
import sys

import pytest

from granhydro.scene import SceneError, _section, key_table, scene_sections


def _outside(m, tp):
    """Values just outside the range of metadata ``m`` (type ``tp``): below ``lo`` and above ``hi``."""
    out = []
    for bound, is_open, sign in ((m.get("lo"), m.get("lo_open"), -1), (m.get("hi"), m.get("hi_open"), +1)):
        if bound is None:
            continue
        if is_open:
            out.append(tp(bound))
        elif tp is int:
            out.append(int(bound) + sign)
        else:
            out.append(float(bound) + sign * max(1e-9, 1e-6 * abs(float(bound))))
    return out


ROWS = key_table()


def test_every_key_has_a_unit_and_a_meaning():
    assert len(ROWS) > 60
    for r in ROWS:
        assert r["unit"] and r["doc"], r


@pytest.mark.parametrize("name,cls", list(scene_sections().items()))
def test_every_printed_range_is_enforced_by_the_loader(name, cls):
    import typing

    hints = typing.get_type_hints(cls)
    rows = {r["key"]: r for r in ROWS}
    checked = 0
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if tp not in (int, float) or (f.metadata.get("lo") is None and f.metadata.get("hi") is None):
            continue
        assert rows[f"{name}.{f.name}"]["valid"].startswith(
            ("-inf <", f"{f.metadata.get('lo')} <")), rows[f"{name}.{f.name}"]
        for bad in _outside(f.metadata, tp):
            with pytest.raises(SceneError, match=rf"{name}\.{f.name} = "):
                _section(name, cls, {f.name: bad})
            checked += 1
    if name not in ("model",):  # [model] has only a choice
        assert checked > 0, name


def test_the_command_lists_a_section_and_refuses_an_unknown_one():
    r = subprocess.run([sys.executable, "-m", "granhydro.cli", "keys", "dsmc", "--markdown"], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "| key | unit | default | valid | doc |"
    got = {ln.split(" | ")[0].lstrip("| ") for ln in lines[2:]}
    assert got == {r["key"] for r in ROWS if r["key"].startswith("dsmc.")}
    assert any(ln.startswith("| dsmc.step | mean free times | 0.1 | 0.0 < value <= 1.0 |") for ln in lines)
    r = subprocess.run([sys.executable, "-m", "granhydro.cli", "keys", "bogus"], capture_output=True, text=True)
    assert r.returncode == 2 and "valid: material, domain" in r.stderr
