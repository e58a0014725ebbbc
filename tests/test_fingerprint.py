"""Code fingerprints: what a module's closure holds, and which edits change its fingerprint."""

from __future__ import annotations

import shutil
from pathlib import Path

from rawmpc_lit import fingerprint as fingerprints_module
from rawmpc_lit.fingerprint import SOURCE_ROOT, closure, code_fingerprint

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


def test_another_version_of_a_library_changes_the_fingerprint(tmp_path, monkeypatch) -> None:
    base = fingerprint(write_package(tmp_path / "base"))
    assert fingerprint(write_package(tmp_path / "same")) == base  # a fresh root: not the cache
    installed = fingerprints_module.library_versions()
    assert set(installed) == {"gymnasium", "highway-env", "lightning", "numpy", "torch"}
    assert "+" not in installed["torch"]  # the CPU and CUDA builds share their keys
    for name in installed:
        other = {**installed, name: installed[name] + ".1"}
        monkeypatch.setattr(fingerprints_module, "library_versions", lambda other=other: other)
        assert fingerprint(write_package(tmp_path / name)) != base, name


def test_training_and_results_code_hold_what_they_compute_with_but_not_the_reports() -> None:
    training = closure(["rawmpc_lit.stages.world_model"])
    assert {"rawmpc_lit.models.world_model", "rawmpc_lit.env.scenarios"} <= set(training)
    assert not {"rawmpc_lit.report", "rawmpc_lit.eval.table"} & set(training)
    results = set(closure(["rawmpc_lit.eval.runner"]))  # what computes an evaluation's results
    assert {"rawmpc_lit.eval.routes", "rawmpc_lit.eval.pdms", "rawmpc_lit.eval.events"} <= results
    assert not {"rawmpc_lit.eval.table", "rawmpc_lit.wandb_log", "rawmpc_lit.report"} & results


PROPOSER_CODE = {
    "rawmpc_lit.models.proposer",
    "rawmpc_lit.lit.proposer_module",
    "rawmpc_lit.lit.proposer_data",
}
WORLD_MODEL_STAGE = "rawmpc_lit.stages.world_model"
LABELS_STAGE = "rawmpc_lit.stages.labels"
PROPOSER_STAGE = "rawmpc_lit.stages.proposer"
STAGES = (WORLD_MODEL_STAGE, LABELS_STAGE, PROPOSER_STAGE)


def test_each_training_stage_holds_its_own_code_and_not_the_other_stages() -> None:
    world_model = set(closure([WORLD_MODEL_STAGE]))
    assert "rawmpc_lit.lit.world_model_module" in world_model
    assert not (PROPOSER_CODE | {LABELS_STAGE, PROPOSER_STAGE, "rawmpc_lit.lit.labelling"}) & (
        world_model
    )
    labels = set(closure([LABELS_STAGE]))  # the fit's code is not the labels'
    assert {"rawmpc_lit.lit.labelling", "rawmpc_lit.planning.cost"} <= labels
    assert not (PROPOSER_CODE | {PROPOSER_STAGE}) & labels
    assert {"rawmpc_lit.lit.world_model_module", *PROPOSER_CODE} <= set(closure([PROPOSER_STAGE]))
    for baseline in ("rawmpc_lit.agents.bc", "rawmpc_lit.agents.ppo"):
        held = set(closure([baseline]))
        assert not {*STAGES, "rawmpc_lit.train", *PROPOSER_CODE} & held


def test_an_edit_of_the_fit_keeps_the_world_models_and_the_labels_fingerprints(tmp_path) -> None:
    def fingerprints(name: str, **edits: str) -> dict[str, str]:
        """Each stage's fingerprint in a copy of the package (fingerprints are cached per root)
        whose modules ``edits`` (``models__proposer``: ``models/proposer.py``) gain one line."""
        root = tmp_path / name
        shutil.copytree(SOURCE_ROOT / "rawmpc_lit", root / "rawmpc_lit")
        for module, line in edits.items():
            path = root / "rawmpc_lit" / f"{module.replace('__', '/')}.py"
            path.write_text(f"{path.read_text()}\n{line}\n")
        return {m: code_fingerprint((m,), root) for m in STAGES}

    base = fingerprints("base")
    for module in ("models__proposer", "lit__proposer_data"):  # the fit's code: relabel nothing
        proposer = fingerprints(f"{module}_edit", **{module: "LATENT_SCALE = 2.0"})
        assert proposer[WORLD_MODEL_STAGE] == base[WORLD_MODEL_STAGE], module
        assert proposer[LABELS_STAGE] == base[LABELS_STAGE], module
        assert proposer[PROPOSER_STAGE] != base[PROPOSER_STAGE], module
    cost = fingerprints("cost_edit", planning__cost="COST_SCALE = 2.0")
    assert cost[LABELS_STAGE] != base[LABELS_STAGE]
    world_model = fingerprints("world_model_edit", models__world_model="STEP_SCALE = 2.0")
    assert all(world_model[m] != base[m] for m in STAGES)
