"""The results store: one long-format row per (run, agent, config hash, scenario, route seed,
metric, value) in SQLite.

Every route's rows go in with one transaction, so a killed evaluation leaves no half route, and
the primary key makes a repeated insert a no-op, so a resumed one never duplicates a row. Tables
and figures are always computed from the store, never edited by hand.

A run id may hold results of several configurations (a sweep rerun with other overrides into the
same directory). The store also logs which configuration each run id was last evaluated with
(``mark_evaluated``), so that a report shows each run as its last command ran it
(``current_frame``), never a mixture.

``python -m rawmpc_lit.eval.store merge --into OUT STORE [STORE ...]`` files the rows of several
stores in one, say a sweep extended with new seeds into a directory of its own, so that
``python -m rawmpc_lit.report ablation=<name> results=OUT`` and ``rawmpc_lit.eval.table`` read
them together. ``python -m rawmpc_lit.eval.store extract STORE --runs PREFIX [PREFIX ...] --into
OUT`` files only the current rows of the runs whose ids start so: a small store that keeps one
table's results beside its report.
"""

from __future__ import annotations

import argparse
import sqlite3
import sys
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

COLUMNS = ("run_id", "agent", "config_hash", "scenario", "route_seed", "metric", "value")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS results (
    run_id TEXT NOT NULL,
    agent TEXT NOT NULL,
    config_hash TEXT NOT NULL,
    scenario TEXT NOT NULL,
    route_seed INTEGER NOT NULL,
    metric TEXT NOT NULL,
    value REAL,
    PRIMARY KEY (run_id, agent, config_hash, scenario, route_seed, metric)
)
"""


_INSERT = (
    "INSERT INTO results VALUES (?, ?, ?, ?, ?, ?, ?) ON CONFLICT "
    "(run_id, agent, config_hash, scenario, route_seed, metric) DO NOTHING"
)
"""A row already filed stays as it is; any other failure aborts the item's transaction."""

_EVALUATIONS = """
CREATE TABLE IF NOT EXISTS evaluations (
    run_id TEXT PRIMARY KEY,
    config_hash TEXT NOT NULL,
    evaluated_at REAL NOT NULL
)
"""


@dataclass(frozen=True)
class RouteKey:
    """What one evaluated item (a route, a PDMS state, an event episode) is filed under."""

    run_id: str
    agent: str
    config_hash: str
    scenario: str
    route_seed: int


class ResultStore:
    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self._connect() as db:
            db.execute(_SCHEMA)
            db.execute(_EVALUATIONS)

    def _connect(self) -> sqlite3.Connection:
        return sqlite3.connect(self.path, timeout=60.0)

    def add(self, key: RouteKey, metrics: Mapping[str, float]) -> None:
        """File all ``metrics`` of one item at once (all or nothing)."""
        rows = [
            (key.run_id, key.agent, key.config_hash, key.scenario, key.route_seed, name, value)
            for name, value in metrics.items()
        ]
        db = self._connect()
        try:
            with db:
                db.executemany(_INSERT, rows)
        finally:
            db.close()

    def done(self, run_id: str, config_hash: str, metric: str) -> set[tuple[str, int]]:
        """The (scenario, route seed) items of a run that already have ``metric``."""
        db = self._connect()
        try:
            found = db.execute(
                "SELECT scenario, route_seed FROM results "
                "WHERE run_id = ? AND config_hash = ? AND metric = ?",
                (run_id, config_hash, metric),
            ).fetchall()
        finally:
            db.close()
        return {(scenario, int(seed)) for scenario, seed in found}

    def mark_evaluated(self, run_id: str, config_hash: str) -> None:
        """Log that ``run_id`` is (now) evaluated with the configuration ``config_hash``."""
        db = self._connect()
        try:
            with db:
                db.execute(
                    "INSERT OR REPLACE INTO evaluations VALUES (?, ?, ?)",
                    (run_id, config_hash, time.time()),
                )
        finally:
            db.close()

    def merge(self, other: ResultStore) -> int:
        """File every row of ``other`` that this store lacks (a row already filed stays as it
        is) and its log of evaluations, where a run id logged in both keeps the later entry.
        One transaction; ``other``'s rows keep their order, so a run it never logged keeps the
        configuration of its last filed row. Returns how many rows were added."""
        if other.path.resolve() == self.path.resolve():
            raise ValueError(f"cannot merge {self.path} into itself")
        db = self._connect()
        try:
            with db:
                db.execute("ATTACH DATABASE ? AS other", (str(other.path),))
                before = db.total_changes
                db.execute(
                    f"INSERT INTO results SELECT {', '.join(COLUMNS)} FROM other.results "
                    "WHERE true ORDER BY rowid ON CONFLICT DO NOTHING"
                )
                added = db.total_changes - before
                db.execute(
                    "INSERT INTO evaluations SELECT run_id, config_hash, evaluated_at "
                    "FROM other.evaluations WHERE true ON CONFLICT (run_id) DO UPDATE SET "
                    "config_hash = excluded.config_hash, evaluated_at = excluded.evaluated_at "
                    "WHERE excluded.evaluated_at > evaluations.evaluated_at"
                )
            db.execute("DETACH DATABASE other")
        finally:
            db.close()
        return added

    def extract(self, into: ResultStore, prefixes: Iterable[str]) -> int:
        """File in ``into`` the current rows (``current_frame``) of the runs whose id starts with
        one of ``prefixes``, and their log entries, so that ``into`` reads them as this store
        does: a small store of one table's runs to keep with its report. Returns how many rows
        were added."""
        prefixes = tuple(prefixes)
        if not prefixes:
            raise ValueError("extract needs at least one run id prefix")
        if into.path.resolve() == self.path.resolve():
            raise ValueError(f"cannot extract {self.path} into itself")
        frame = self.current_frame()
        frame = frame[frame.run_id.str.startswith(prefixes)]
        if frame.empty:
            raise ValueError(f"no run of {self.path} has an id starting with {', '.join(prefixes)}")
        before = len(into.frame())
        for key, rows in frame.groupby(list(COLUMNS[:5]), sort=False):
            into.add(RouteKey(*key), dict(zip(rows.metric, rows.value, strict=True)))
        runs = set(frame.run_id)
        db = self._connect()
        try:
            logged = db.execute("SELECT run_id, config_hash, evaluated_at FROM evaluations")
            entries = [entry for entry in logged if entry[0] in runs]
        finally:
            db.close()
        into_db = into._connect()
        try:
            with into_db:
                into_db.executemany("INSERT OR REPLACE INTO evaluations VALUES (?, ?, ?)", entries)
        finally:
            into_db.close()
        return len(into.frame()) - before

    def current_frame(self) -> pd.DataFrame:
        """Every run's rows of the configuration it was last evaluated with; a run that
        ``mark_evaluated`` never logged (a store from before the log) keeps the configuration of
        its last filed row (SQLite's insertion order). One configuration per run id, as a
        sweep's runs have: of a run id filed under several at once (an Optuna trial's
        scenarios, the PDMS references), only the last one's rows."""
        query = """
            SELECT r.* FROM results r
            JOIN (
                SELECT run_id, COALESCE(
                    (SELECT e.config_hash FROM evaluations e WHERE e.run_id = last.run_id),
                    last.config_hash
                ) AS config_hash
                FROM (
                    SELECT run_id, config_hash FROM results
                    WHERE rowid IN (SELECT MAX(rowid) FROM results GROUP BY run_id)
                ) AS last
            ) AS current USING (run_id, config_hash)
        """
        db = self._connect()
        try:
            return pd.read_sql_query(query, db)
        finally:
            db.close()

    def frame(self, **where: str | Iterable[str]) -> pd.DataFrame:
        """All rows (optionally only those whose columns equal / lie in the given values)."""
        clauses, params = [], []
        for column, value in where.items():
            if column not in COLUMNS:
                raise ValueError(f"unknown column {column!r}; columns are {COLUMNS}")
            values = [value] if isinstance(value, str | int) else list(value)
            clauses.append(f"{column} IN ({', '.join('?' * len(values))})")
            params.extend(values)
        query = "SELECT * FROM results" + (" WHERE " + " AND ".join(clauses) if clauses else "")
        db = self._connect()
        try:
            return pd.read_sql_query(query, db, params=params)
        finally:
            db.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rawmpc_lit.eval.store")
    commands = parser.add_subparsers(dest="command", required=True)
    merge = commands.add_parser("merge", help="file the rows of several stores in one")
    merge.add_argument("stores", nargs="+", type=Path, help="the stores to read")
    merge.add_argument("--into", type=Path, required=True, help="the store to write (created)")
    extract = commands.add_parser(
        "extract", help="file the current rows of some runs of a store in another"
    )
    extract.add_argument("stores", nargs=1, type=Path, metavar="store", help="the store to read")
    extract.add_argument(
        "--runs", nargs="+", required=True, metavar="PREFIX", help="run ids starting with these"
    )
    extract.add_argument("--into", type=Path, required=True, help="the store to write (created)")
    args = parser.parse_args(argv)
    missing = [str(path) for path in args.stores if not path.is_file()]
    if missing:
        parser.error(f"no results store at {', '.join(missing)}")
    if any(path.resolve() == args.into.resolve() for path in args.stores):
        parser.error(f"--into {args.into} is also one of the stores to read")
    created = not args.into.exists()
    into = ResultStore(args.into)
    for path in args.stores:
        source = ResultStore(path)
        if args.command == "merge":
            added = into.merge(source)
        else:
            try:
                added = source.extract(into, args.runs)
            except ValueError as error:
                if created:  # leave no empty store behind
                    args.into.unlink()
                parser.error(str(error))
        print(f"{path}: {added} rows added to {args.into}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
