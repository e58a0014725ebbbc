"""The stage cache's housekeeping: what ``list`` sees, what ``prune`` picks and removes."""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from rawmpc_lit import stage_cache
from rawmpc_lit.evaluate import trained_run
from rawmpc_lit.paths import CONFIG_DIR
from rawmpc_lit.stages import exclusive


def make_stage(
    cache: Path, stage: str, key: str, size: int, used: float, links: tuple[Path, ...] = ()
) -> Path:
    """A finished stage directory with one ``size``-byte artifact and links to ``links``."""
    d = cache / stage / key
    d.mkdir(parents=True)
    (d / "artifact.bin").write_bytes(b"x" * size)
    for i, target in enumerate(links):
        (d / f"linked{i}.bin").symlink_to(target)
    (d / "done.json").write_text("{}")
    (d / ".lock").touch()
    os.utime(d / ".lock", (used, used))
    return d


@pytest.fixture
def cache(tmp_path) -> Path:
    """World model ``a`` (used at t=100), the proposer ``b`` that links it (t=200), and world
    model ``c`` (t=300)."""
    a = make_stage(tmp_path, "world_model_stage", "a", 1000, 100.0)
    make_stage(tmp_path, "proposer_stage", "b", 10, 200.0, (a / "artifact.bin",))
    make_stage(tmp_path, "world_model_stage", "c", 500, 300.0)
    return tmp_path


def keys(stages) -> list[str]:
    return [s.key for s in stages]


def test_scan_sees_sizes_uses_and_links(cache) -> None:
    stages = stage_cache.scan(cache)
    assert keys(stages) == ["a", "b", "c"]  # least recently used first
    a, b, c = stages
    assert b.size == 10 + len("{}")  # its own files; the linked artifact is a's
    assert a.size == 1000 + len("{}")
    assert b.links_to == {a.path.resolve()} and not a.links_to and not c.links_to
    assert (a.last_used, b.last_used, c.last_used) == (100.0, 200.0, 300.0)
    assert all(s.finished for s in stages) and b.stage == "proposer_stage"
    (b.path / "config.yaml").write_text("seed: 3\nagent: {name: rawmpc}\ntrain: {budget: 3000}\n")
    assert stage_cache.describe(b) == "agent=rawmpc seed=3 budget=3000"  # no env key: left out
    assert stage_cache.describe(a) == ""


def test_a_pruned_stage_takes_the_stages_that_link_it(cache) -> None:
    stages = stage_cache.scan(cache)
    assert keys(stage_cache.to_prune(stages, now=1000.0, older_than_s=850)) == ["a", "b"]
    assert keys(stage_cache.to_prune(stages, now=1000.0, older_than_s=950)) == []
    # a size cap goes least recently used first until the rest fit: a (with b) is enough
    assert keys(stage_cache.to_prune(stages, now=1000.0, max_bytes=600)) == ["a", "b"]
    assert keys(stage_cache.to_prune(stages, now=1000.0, max_bytes=0)) == ["a", "b", "c"]
    assert keys(stage_cache.to_prune(stages, now=1000.0, max_bytes=10**6)) == []


def test_a_later_stage_goes_alone_and_an_earlier_one_it_links_stays(tmp_path) -> None:
    a = make_stage(tmp_path, "world_model_stage", "a", 100, 500.0)
    make_stage(tmp_path, "proposer_stage", "b", 100, 100.0, (a / "artifact.bin",))
    chosen = stage_cache.to_prune(stage_cache.scan(tmp_path), now=1000.0, older_than_s=600)
    assert keys(chosen) == ["b"]


def test_a_stage_in_training_and_what_it_links_stay(cache) -> None:
    stages = stage_cache.scan(cache)
    busy = [cache / "proposer_stage" / "b"]
    chosen = stage_cache.to_prune(stages, now=1000.0, max_bytes=0, busy=busy)
    assert keys(chosen) == ["c"]
    with pytest.raises(ValueError, match="say what to prune"):
        stage_cache.to_prune(stages, now=1000.0)


def test_remove_deletes_the_chosen_and_skips_a_stage_a_training_holds(cache) -> None:
    stages = stage_cache.scan(cache)
    holding, release = threading.Event(), threading.Event()

    def train_b() -> None:
        with exclusive(cache / "proposer_stage" / "b"):
            holding.set()
            release.wait(10)

    thread = threading.Thread(target=train_b)
    thread.start()
    holding.wait(10)
    try:
        assert [s.path.name for s in stages if stage_cache.in_use(s)] == ["b"]
        taken = stage_cache.remove(stages)
    finally:
        release.set()
        thread.join(10)
    assert keys(taken) == ["a", "b"]  # b is held, so a, which it links, stays too
    assert (cache / "world_model_stage" / "a" / "artifact.bin").exists()
    assert not (cache / "world_model_stage" / "c").exists()
    assert keys(stage_cache.remove(stage_cache.scan(cache))) == []
    assert not any(cache.iterdir())  # emptied stage folders go too


def test_a_run_that_takes_a_stage_from_the_cache_marks_it_used(cache) -> None:
    stage_dir = cache / "world_model_stage" / "a"
    with exclusive(stage_dir):  # what train.run does around each stage, trained or cached
        pass
    used = {s.key: s.last_used for s in stage_cache.scan(cache)}
    assert used["a"] > used["c"] == 300.0


def test_evaluating_a_run_whose_stage_was_pruned_says_so(tmp_path) -> None:
    run_dir = tmp_path / "trained"
    run_dir.mkdir()
    (run_dir / "summary.json").write_text(
        json.dumps({"stages": {"world_model_stage": {}, "labels_stage": {}, "proposer_stage": {}}})
    )
    (run_dir / "world_model.ckpt").symlink_to(tmp_path / "cache" / "pruned" / "world_model.ckpt")
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(config_name="evaluate", overrides=[f"checkpoint={run_dir}"])
    with pytest.raises(FileNotFoundError, match=r"gone \(world_model.ckpt\).*stage cache"):
        trained_run(cfg)


def test_evaluating_a_run_that_lacks_a_stage_names_the_stage(tmp_path) -> None:
    run_dir = tmp_path / "trained"  # e.g. trained before the labelling was a stage of its own
    run_dir.mkdir()
    (run_dir / "summary.json").write_text(
        json.dumps({"stages": {"world_model_stage": {}, "proposer_stage": {}}})
    )
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(config_name="evaluate", overrides=[f"checkpoint={run_dir}"])
    with pytest.raises(
        FileNotFoundError, match=r"not a finished rawmpc run: it lacks labels_stage \("
    ):
        trained_run(cfg)
    (run_dir / "summary.json").unlink()
    with pytest.raises(
        FileNotFoundError, match="lacks world_model_stage, labels_stage, proposer_stage"
    ):
        trained_run(cfg)


def test_the_command_lists_and_prunes(cache, capsys) -> None:
    assert stage_cache.main(["--cache-dir", str(cache), "list"]) == 0
    listed = capsys.readouterr().out
    assert "3 stages" in listed and "proposer_stage" in listed
    assert stage_cache.main(["--cache-dir", str(cache), "prune", "--max-gb", "0", "--dry-run"]) == 0
    assert "dry run" in capsys.readouterr().out
    assert len(stage_cache.scan(cache)) == 3
    assert stage_cache.main(["--cache-dir", str(cache), "prune", "--older-than", "1"]) == 0
    assert "removed 3 stages" in capsys.readouterr().out  # all were last used in 1970
    for bad in (["prune"], ["prune", "--max-gb", "-1"]):
        with pytest.raises(SystemExit):
            stage_cache.main(["--cache-dir", str(cache), *bad])
    with pytest.raises(SystemExit):
        stage_cache.main(["--cache-dir", str(cache / "missing"), "list"])
