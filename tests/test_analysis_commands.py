"""The analysis commands refuse, with a message and before any work, what is not a finished run,
an evaluation directory or a known scenario."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from rawmpc_lit.eval import crashes, probe, selection
from rawmpc_lit.paths import CONFIG_DIR


def finished_run(path, files=("world_model.ckpt", "proposer.ckpt", "buffer.npz")):
    """A directory that holds what a finished run holds, by name (the checks read no more)."""
    path.mkdir()
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(config_name="train")
    (path / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    for name in files:
        (path / name).write_bytes(b"")
    return path


@pytest.mark.parametrize(
    ("main", "argv", "says"),
    [
        (selection.main, ["--run", "{nope}"], "is not a finished RaWMPC run: it lacks config.yaml"),
        (
            crashes.main,
            ["--eval", "{nope}"],
            "is not an evaluation directory: it has no config.yaml",
        ),
        (probe.main, ["--run", "{nope}"], "is not a finished run: it lacks config.yaml"),
    ],
)
def test_a_missing_directory_is_named(main, argv, says, tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main([a.format(nope=tmp_path / "nope") for a in argv])
    assert stop.value.code == 2
    assert f"{tmp_path / 'nope'} {says}" in capsys.readouterr().err


def test_another_trainings_proposer_is_one_per_run_and_a_finished_run(tmp_path, capsys) -> None:
    run = finished_run(tmp_path / "run")
    with pytest.raises(SystemExit):
        selection.main(["--run", str(run), str(run), "--proposer-of", str(run)])
    assert "--proposer-of takes one run per --run: 1 for 2" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        selection.main(["--run", str(run), "--proposer-of", str(tmp_path / "gone")])
    assert f"{tmp_path / 'gone'} is not a finished RaWMPC run" in capsys.readouterr().err


def test_a_run_without_its_proposer_is_not_probed(tmp_path, capsys) -> None:
    run = finished_run(tmp_path / "run", files=("world_model.ckpt",))
    with pytest.raises(SystemExit):
        selection.main(["--run", str(run)])
    assert "it lacks proposer.ckpt" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("main", "argv"),
    [
        (selection.main, ["--run", "{run}", "--scenario", "hihgway"]),
        (probe.main, ["--run", "{run}", "--env", "hihgway"]),
    ],
)
def test_a_misspelt_scenario_is_refused_with_the_known_ones(main, argv, tmp_path, capsys) -> None:
    run = finished_run(tmp_path / "run")
    with pytest.raises(SystemExit) as stop:
        main([a.format(run=run) for a in argv])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "unknown scenario 'hihgway'" in err and "'highway'" in err
