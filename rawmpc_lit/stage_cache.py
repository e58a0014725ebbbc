"""The stage cache's housekeeping: ``python -m rawmpc_lit.stage_cache list`` shows every cached
training stage (``cache_dir/<stage>/<hash>``: its size, when a run last used it, whether it
finished), ``python -m rawmpc_lit.stage_cache prune --older-than DAYS | --max-gb GB [--dry-run]``
removes the least recently used ones.

Nothing else ever removes a stage, so a cache that many sweeps share grows without end. A stage
whose artifacts a later stage links (the proposer links the world model's checkpoint and
buffer) goes with every stage after it, so no cached stage is left pointing at files that are
gone; a stage a training holds (its lock) is never removed, nor any stage before it. A run
directory links its stages' artifacts: after a prune, a run of a removed stage is left with
dangling links (``evaluate checkpoint=<it>`` says so) until ``python -m rawmpc_lit.train`` (or an
``evaluate`` or sweep of the same config) retrains the stage in the same cache directory and
links it again.
"""

from __future__ import annotations

import argparse
import fcntl
import shutil
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from omegaconf import OmegaConf
from tabulate import tabulate

LOCK = ".lock"
"""A stage directory's lock: ``rawmpc_lit.stages.exclusive`` opens it for writing whenever a run
trains the stage or takes it from the cache, so its mtime is the stage's last use."""


@dataclass(frozen=True)
class CachedStage:
    """One stage directory ``cache_dir/<stage>/<key>``."""

    path: Path
    size: int
    """Bytes of its own files (links to earlier stages' artifacts not counted)."""
    last_used: float
    """When a run last trained it or took it from the cache (epoch seconds)."""
    finished: bool
    links_to: frozenset[Path]
    """The stage directories whose artifacts it links."""

    @property
    def stage(self) -> str:
        return self.path.parent.name

    @property
    def key(self) -> str:
        return self.path.name


def scan(cache_dir: Path) -> list[CachedStage]:
    """Every stage directory under ``cache_dir``, least recently used first."""
    dirs = sorted(d for d in Path(cache_dir).glob("*/*") if d.is_dir() and not d.is_symlink())
    known = {d.resolve() for d in dirs}
    stages = []
    for d in dirs:
        lock = d / LOCK
        links = {item.resolve().parent for item in d.iterdir() if item.is_symlink()}
        stages.append(
            CachedStage(
                path=d,
                size=_own_bytes(d),
                last_used=(lock if lock.exists() else d).stat().st_mtime,
                finished=(d / "done.json").exists(),
                links_to=frozenset(links & known),
            )
        )
    return sorted(stages, key=lambda s: (s.last_used, str(s.path)))


def _own_bytes(directory: Path) -> int:
    return sum(
        p.lstat().st_size for p in directory.rglob("*") if p.is_file() and not p.is_symlink()
    )


@contextmanager
def _lock_if_free(stage_dir: Path) -> Iterator[bool]:
    """Take the stage's lock without waiting: yields whether it was free (then held until exit)."""
    with open(stage_dir / LOCK, "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def in_use(stage: CachedStage) -> bool:
    """Whether a training holds the stage's lock now."""
    if not (stage.path / LOCK).exists():
        return False
    with _lock_if_free(stage.path) as free:
        return not free


def _closure(start: Iterable[Path], edges: dict[Path, set[Path]]) -> set[Path]:
    """``start`` and everything reachable from it along ``edges``."""
    seen, todo = set(), list(start)
    while todo:
        node = todo.pop()
        if node not in seen:
            seen.add(node)
            todo.extend(edges.get(node, ()))
    return seen


def to_prune(
    stages: Sequence[CachedStage],
    now: float,
    older_than_s: float | None = None,
    max_bytes: int | None = None,
    busy: Iterable[Path] = (),
) -> list[CachedStage]:
    """The stages to remove, least recently used first: every one unused for ``older_than_s``,
    then more until the rest fit in ``max_bytes``; each with the stages that link to it. The
    ``busy`` stages (in training) and those they link to stay."""
    if older_than_s is None and max_bytes is None:
        raise ValueError("say what to prune: older_than_s, max_bytes or both")
    by_path = {s.path.resolve(): s for s in stages}
    earlier = {path: set(s.links_to) for path, s in by_path.items()}
    later: dict[Path, set[Path]] = {}
    for path, targets in earlier.items():
        for target in targets:
            later.setdefault(target, set()).add(path)
    kept = _closure((Path(p).resolve() for p in busy), earlier)
    removed: set[Path] = set()
    total = sum(s.size for s in stages)

    def take(path: Path) -> None:
        nonlocal total
        group = _closure([path], later) - removed
        if group & kept:
            return
        removed.update(group)
        total -= sum(by_path[p].size for p in group)

    ordered = sorted(by_path, key=lambda p: (by_path[p].last_used, str(p)))
    for path in ordered:
        if older_than_s is not None and now - by_path[path].last_used > older_than_s:
            take(path)
    for path in ordered:
        if max_bytes is None or total <= max_bytes:
            break
        if path not in removed:
            take(path)
    return [by_path[p] for p in ordered if p in removed]


def remove(stages: Sequence[CachedStage]) -> list[CachedStage]:
    """Delete the stage directories, each under its lock, every stage before the stages it
    links to. Returns those a training took meanwhile, left as they are with what they link."""
    kept: set[Path] = set()
    for stage in sorted(stages, key=lambda s: len(s.links_to), reverse=True):
        if stage.path.resolve() in kept:
            continue
        with _lock_if_free(stage.path) as free:
            if not free:
                kept.add(stage.path.resolve())
                kept.update(stage.links_to)
                continue
            shutil.rmtree(stage.path)
        if not any(stage.path.parent.iterdir()):
            stage.path.parent.rmdir()
    return [s for s in stages if s.path.resolve() in kept]


def describe(stage: CachedStage) -> str:
    """The run a stage was trained for, from its ``config.yaml``."""
    config = stage.path / "config.yaml"
    if not config.exists():
        return ""
    cfg = OmegaConf.load(config)
    keys = {"agent": "agent.name", "env": "env.name", "seed": "seed", "budget": "train.budget"}
    values = {name: OmegaConf.select(cfg, key) for name, key in keys.items()}
    return " ".join(f"{name}={value}" for name, value in values.items() if value is not None)


def table(stages: Sequence[CachedStage], now: float, busy: Iterable[Path] = ()) -> str:
    """One line per stage, and their total size; ``busy`` ones show as in training."""
    training = {Path(p).resolve() for p in busy}
    rows = []
    for s in stages:
        state = "finished" if s.finished else "unfinished"
        state = "in training" if s.path.resolve() in training else state
        rows.append((s.stage, s.key, s.size / 2**20, _age(now - s.last_used), state, describe(s)))
    headers = ("stage", "key", "MB", "last used", "state", "run")
    total = sum(s.size for s in stages) / 2**30
    listing = tabulate(rows, headers=headers, tablefmt="plain", floatfmt=".1f")
    return f"{listing}\n{len(stages)} stages, {total:.2f} GB"


def _age(seconds: float) -> str:
    for unit, span in (("d", 86400), ("h", 3600), ("min", 60)):
        if seconds >= span:
            return f"{seconds / span:.1f} {unit} ago"
    return "just now"


def default_cache_dir() -> Path:
    """``cache_dir`` as the training config resolves it (``$RAWMPC_CACHE`` or ``outputs/cache``)."""
    from hydra import compose, initialize_config_dir

    from rawmpc_lit.paths import CONFIG_DIR

    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return Path(compose(config_name="train").cache_dir)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rawmpc_lit.stage_cache", description=__doc__)
    parser.add_argument("--cache-dir", type=Path, default=None, help="default: the train config's")
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("list", help="every cached stage, least recently used first")
    prune = commands.add_parser("prune", help="remove the least recently used stages")
    prune.add_argument("--older-than", type=float, metavar="DAYS", help="unused for this long")
    prune.add_argument("--max-gb", type=float, metavar="GB", help="until the cache fits in this")
    prune.add_argument("--dry-run", action="store_true", help="list them, remove nothing")
    args = parser.parse_args(argv)
    cache_dir = args.cache_dir or default_cache_dir()
    if not cache_dir.is_dir():
        parser.error(f"no stage cache at {cache_dir}")
    stages, now = scan(cache_dir), time.time()
    busy = [s.path for s in stages if in_use(s)]
    if args.command == "list":
        print(table(stages, now, busy))
        return 0
    if args.older_than is None and args.max_gb is None:
        parser.error("prune needs --older-than DAYS, --max-gb GB or both")
    for value, flag in ((args.older_than, "--older-than"), (args.max_gb, "--max-gb")):
        if value is not None and value < 0:
            parser.error(f"{flag} must be >= 0, got {value}")
    chosen = to_prune(
        stages,
        now,
        older_than_s=None if args.older_than is None else args.older_than * 86400,
        max_bytes=None if args.max_gb is None else int(args.max_gb * 2**30),
        busy=busy,
    )
    print(table(chosen, now))
    if args.dry_run:
        print("dry run: nothing removed")
        return 0
    taken = remove(chosen)
    for stage in taken:
        print(f"kept {stage.path}: a training took it meanwhile")
    print(f"removed {len(chosen) - len(taken)} stages from {cache_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
