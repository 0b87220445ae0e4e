"""--vary parsing, the case product, folder names, overrides and markers (no Dask)."""
import json
import math
import tomllib

import pytest

from granhydro.sweep import Task, case_status, execute_task
from granhydro.sweep.engine import make_tasks
from granhydro.sweep.spec import apply_overrides, combinations, parse_vary, resolve_key

BASE = """# base case
[material]
alpha = 0.9
phi = 0.1
closure = "carnahan_starling"

[box]
L = 60.0
n = 16
"""


def test_range_is_inclusive_linspace():
    s = parse_vary("alpha=0.5:0.95:10")
    assert s.name == "alpha"
    assert len(s.values) == 10
    assert s.values[0] == 0.5 and s.values[-1] == 0.95
    assert all(math.isclose(b - a, 0.05) for a, b in zip(s.values, s.values[1:]))
    assert s.values[3] == 0.65  # rounded, not 0.6499999999999999


def test_list_values_are_typed():
    assert parse_vary("phi=0.05,0.1,0.2").values == (0.05, 0.1, 0.2)
    assert parse_vary("box.n=16,32").values == (16, 32)
    assert parse_vary("material.closure=torquato,carnahan_starling").values == ("torquato", "carnahan_starling")
    assert parse_vary("flag=true,false").values == (True, False)
    assert parse_vary("alpha=0.7").values == (0.7,)


@pytest.mark.parametrize(
    "spec, why",
    [
        ("alpha", "expected NAME=VALUES"),
        ("=0.5", "expected NAME=VALUES"),
        ("alpha=", "expected NAME=VALUES"),
        ("alpha=0.5:0.9", "exactly three parts"),
        ("alpha=0.5:0.9:x", "must be an integer"),
        ("alpha=0.5:0.9:0", "must be an integer >= 1"),
        ("alpha=a:0.9:3", "must be numbers"),
        ("alpha=0.5:0.9:1", "N = 1 needs START == STOP"),
        ("alpha=0.5,,0.6", "empty item"),
        ("alpha=0.5,0.5", "repeats"),
        ("al pha=0.5", "not a (dotted) TOML key"),
        ("alpha=nan", "not finite"),
    ],
)
def test_bad_specs_name_the_spec_and_the_valid_forms(spec, why):
    with pytest.raises(ValueError) as e:
        parse_vary(spec)
    msg = str(e.value)
    assert repr(spec) in msg and why in msg
    assert "NAME=START:STOP:N" in msg and "NAME=V1,V2" in msg


def test_product_order_and_names():
    combos = combinations([parse_vary("alpha=0.5,0.7"), parse_vary("phi=0.05,0.1,0.2")])
    names = [n for n, _ in combos]
    assert names[:3] == ["alpha=0.5_phi=0.05", "alpha=0.5_phi=0.1", "alpha=0.5_phi=0.2"]
    assert len(names) == 6 == len(set(names))
    with pytest.raises(ValueError, match="more than once"):
        combinations([parse_vary("alpha=0.5"), parse_vary("alpha=0.7")])


def test_names_stay_unique_when_six_digits_collide():
    combos = combinations([parse_vary("alpha=0.5000001,0.5000002")])
    assert len({n for n, _ in combos}) == 2


def test_keys_resolve_and_overrides_apply():
    base = tomllib.loads(BASE)
    assert resolve_key(base, "alpha") == "material.alpha"
    assert resolve_key(base, "material.phi") == "material.phi"
    assert resolve_key(base, "box.nx") == "box.nx"  # new key: the scene's loader decides
    amb = {"a": {"x": 1}, "b": {"x": 2}}
    with pytest.raises(ValueError, match="ambiguous.*a.x, b.x"):
        resolve_key(amb, "x")
    out = apply_overrides(base, {"material.alpha": 0.6, "run.steps": 5})
    assert out["material"]["alpha"] == 0.6 and out["run"]["steps"] == 5
    assert base["material"]["alpha"] == 0.9  # the base is not modified
    with pytest.raises(ValueError, match="is a table"):
        apply_overrides(base, {"material": 1.0})
    with pytest.raises(ValueError, match="is a value, not a table"):
        apply_overrides(base, {"material.alpha.x": 1.0})


def test_tasks_carry_resolved_case_text(tmp_path):
    tasks = make_tasks(BASE, [parse_vary("alpha=0.5,0.7"), parse_vary("box.L=30,60")], tmp_path, "linear")
    assert [t.name for t in tasks] == ["alpha=0.5_box.L=30", "alpha=0.5_box.L=60", "alpha=0.7_box.L=30", "alpha=0.7_box.L=60"]
    case = tomllib.loads(tasks[2].case_text)
    assert case["material"] == {"alpha": 0.7, "phi": 0.1, "closure": "carnahan_starling"}
    assert case["box"] == {"L": 30, "n": 16}
    assert len({t.hash for t in tasks}) == 4
    with pytest.raises(ValueError, match="not valid TOML"):
        make_tasks("[material\n", [parse_vary("alpha=0.5")], tmp_path, "linear")
    with pytest.raises(ValueError, match="case alpha=2: .*alpha"):
        def check(text):
            a = tomllib.loads(text)["material"]["alpha"]
            if a > 1:
                raise ValueError(f"alpha = {a} is outside 0 < alpha <= 1")
        make_tasks(BASE, [parse_vary("alpha=0.5,2")], tmp_path, "linear", validate=check)


def _writer(case_text, outdir):
    (outdir / "field.dat").write_text("x" * 100)
    return {"q": tomllib.loads(case_text)["material"]["alpha"] * 2}


def test_markers_complete_partial_stale_failed(tmp_path):
    t = Task("a", {"alpha": 0.5}, BASE, str(tmp_path / "a"), "test")
    assert case_status(t) == "new"
    o = execute_task(t, _writer)
    assert o.status == "done" and o.summary == {"q": 1.8}
    done = json.loads((tmp_path / "a" / "DONE.json").read_text())
    assert done["files"] == {"STARTED.json": (tmp_path / "a" / "STARTED.json").stat().st_size,
                             "case.toml": len(BASE.encode()), "field.dat": 100}
    assert (tmp_path / "a" / "case.toml").read_text() == BASE
    assert case_status(t) == "complete"
    assert execute_task(t, _writer).status == "skipped"
    # a changed output file -> partial (size); with verify also a same-size change
    (tmp_path / "a" / "field.dat").write_text("y" * 100)
    assert case_status(t) == "complete"
    assert case_status(t, verify=True) == "partial"
    (tmp_path / "a" / "field.dat").write_text("short")
    assert case_status(t) == "partial"
    # another case text or runner -> stale
    assert case_status(Task("a", {}, BASE + "\n", t.outdir, "test")) == "stale"
    assert case_status(Task("a", {}, BASE, t.outdir, "other")) == "stale"
    # a failing runner: FAILED.json with the traceback, no DONE.json
    def boom(case_text, outdir):
        raise RuntimeError("diverged at step 7")
    o = execute_task(t, boom)
    assert o.status == "failed" and "RuntimeError: diverged at step 7" in o.error
    failed = json.loads((tmp_path / "a" / "FAILED.json").read_text())
    assert "diverged at step 7" in failed["traceback"] and "boom" in failed["traceback"]
    assert not (tmp_path / "a" / "DONE.json").exists() and not (tmp_path / "a" / "field.dat").exists()
    assert case_status(t) == "failed"
    # a runner returning a non-dict or a non-number fails cleanly
    assert "expected a dict" in execute_task(t, lambda c, o: [1.0]).error
    assert execute_task(t, lambda c, o: {"q": "abc"}).status == "failed"


def test_foreign_folder_is_refused(tmp_path):
    d = tmp_path / "a"
    d.mkdir()
    (d / "thesis.tex").write_text("precious")
    t = Task("a", {}, BASE, str(d), "test")
    with pytest.raises(FileExistsError, match="none of the sweep markers"):
        execute_task(t, _writer)
    assert (d / "thesis.tex").read_text() == "precious"
