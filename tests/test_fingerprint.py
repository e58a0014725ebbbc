"""Code fingerprints: what a module's closure holds, and which edits change its fingerprint."""

from __future__ import annotations

from pathlib import Path

from rawmpc_lit.fingerprint import closure, code_fingerprint

PACKAGE_FILES = {
    "pkg/__init__.py": "",
    "pkg/sub/__init__.py": '"""A subpackage."""\n',
    "pkg/stage.py": (
        '"""The stage."""\n'
        "import os\n"
        "from pkg.sub import model\n"
        "\n"
        "def run():\n"
        "    from pkg import lazy\n"
        '    return model.f() + lazy.g(), "pkg.entry:Scenario", os.sep\n'
    ),
    "pkg/sub/model.py": "from . import units\n\ndef f():\n    return 1\n",
    "pkg/sub/units.py": "METRE = 1.0\n",
    "pkg/lazy.py": "def g():\n    return 2\n",
    "pkg/entry.py": 'class Scenario:\n    speed = 30\n    """[m/s]"""\n',
    "pkg/report.py": "from pkg.sub import model\n",
}


def write_package(root: Path, **edits: str) -> Path:
    """``PACKAGE_FILES`` under ``root``, with the files of ``edits`` (``sub__model``:
    ``pkg/sub/model.py``) replaced."""
    files = {**PACKAGE_FILES, **{f"pkg/{k.replace('__', '/')}.py": v for k, v in edits.items()}}
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root


def fingerprint(root: Path) -> str:
    return code_fingerprint(("pkg.stage",), root, "pkg")


def test_the_closure_follows_imports_lazy_imports_and_named_objects(tmp_path) -> None:
    root = write_package(tmp_path)
    assert closure(["pkg.stage"], root, "pkg") == [
        "pkg",
        "pkg.entry",  # named in a string ("pkg.entry:Scenario"), as gymnasium entry points are
        "pkg.lazy",  # imported inside a function
        "pkg.stage",
        "pkg.sub",  # the package above an imported module
        "pkg.sub.model",
        "pkg.sub.units",  # imported relatively
    ]  # not pkg.report, which nothing imports; not os, outside the package


def test_only_a_code_change_in_the_closure_changes_the_fingerprint(tmp_path) -> None:
    base = fingerprint(write_package(tmp_path / "base"))
    reworded = write_package(
        tmp_path / "reworded",
        stage=PACKAGE_FILES["pkg/stage.py"].replace("The stage.", "Runs the stage.") + "# note\n",
        sub__model=(
            '"""Now documented."""\nfrom . import units\n\n\ndef f():  # one\n'
            '    """One."""\n    return (1)\n'
        ),
        entry='class Scenario:\n    speed = 30\n    """The initial speed [m/s]."""\n',
        report="import pkg.lazy\nx = 1\n",
    )
    assert fingerprint(reworded) == base  # docstrings, comments, layout, a module outside
    for name, text in {
        "sub__model": "from . import units\n\ndef f():\n    return 2\n",  # imported by the stage
        "sub__units": "METRE = 100.0\n",  # imported relatively
        "lazy": "def g():\n    return 3\n",  # one it imports inside a function
        "entry": "class Scenario:\n    speed = 25\n",  # one it names in a string
    }.items():
        assert fingerprint(write_package(tmp_path / name, **{name: text})) != base, name


def test_training_and_results_code_hold_what_they_compute_with_but_not_the_reports() -> None:
    training = closure(["rawmpc_lit.train"])
    assert {"rawmpc_lit.models.world_model", "rawmpc_lit.env.scenarios"} <= set(training)
    assert not {"rawmpc_lit.report", "rawmpc_lit.eval.table"} & set(training)
    results = set(closure(["rawmpc_lit.eval.runner"]))  # what computes an evaluation's results
    assert {"rawmpc_lit.eval.routes", "rawmpc_lit.eval.pdms", "rawmpc_lit.eval.events"} <= results
    assert not {"rawmpc_lit.eval.table", "rawmpc_lit.wandb_log", "rawmpc_lit.report"} & results
