"""``python -m rawmpc_lit.report ablation=<name>``: an ablation's paper-style table.

From the sweep's results store (``sweep_dir/results.sqlite``) it writes ``reports/<name>.md``,
``.tex`` (booktabs through pandas' Styler: the best value bold, the delta to the default row
beside each value) and ``.csv``, and ``reports/figures/<name>.png`` (each metric per row with its
95% interval). Every value is the mean over seeds with the Student-t 95% interval over the
seeds' means (clipped to the metric's range) and ``n`` seeds (with one seed, or seeds that all
reproduced one run, the interval is over that run's routes; where every seed gives a share of
routes or a rate the same value, such as no collision on any route, Wilson's or the Poisson
interval of all their routes). The paper's number stands beside
ours, and each claim of ``ablations/<name>.yaml`` gets a verdict decided by the interval of the
difference (paired by seed): reproduced (above 0 for every comparison), contradicted (below 0
for one) or inconclusive.
"""

from __future__ import annotations

import logging
import math
import shlex
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import hydra
import matplotlib
from hydra.core.hydra_config import HydraConfig

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import yaml
from omegaconf import DictConfig
from scipy import stats

from rawmpc_lit import wandb_log
from rawmpc_lit.eval import events
from rawmpc_lit.eval.metrics import mean_ci, wilson
from rawmpc_lit.eval.runner import DONE_METRIC
from rawmpc_lit.eval.store import ResultStore
from rawmpc_lit.eval.table import (
    COLUMNS,
    LOWER_IS_BETTER,
    RATES,
    SHARES,
    by_item,
    column_values,
    pivots_kept,
    rate,
)
from rawmpc_lit.models.config import WorldModelConfig
from rawmpc_lit.paths import CONFIG_DIR, PROJECT_ROOT

log = logging.getLogger(__name__)

EVENT_COLUMNS = {
    f"{g}/{s}"
    for g in events.EVENT_GROUPS
    for s in ("accuracy", "recall", "precision", "mean_p_pos", "mean_p_neg", "auroc")
} | {
    f"{events.AHEAD_GROUP}/{s}_k{k}"
    for s in ("auroc", "recall", "precision")
    for k in range(1, WorldModelConfig.max_horizon + 1)
}
"""Columns pooled over a seed's event episodes (``rawmpc_lit.eval.events``)."""

LOWER = LOWER_IS_BETTER | {c for c in EVENT_COLUMNS if c.endswith("/mean_p_neg")}
"""Columns where the smaller value is the better one."""


def seed_value(run: pd.DataFrame, column: str) -> float:
    """One run's value of ``column``."""
    if column in COLUMNS:
        values = column_values(run, column)
        return float(values.mean()) if len(values) else math.nan
    if column in RATES:
        return rate(by_item(run), column)[0]
    if column in EVENT_COLUMNS:
        wide = by_item(run)
        if "kept" not in wide:
            return math.nan
        pooled = wide[wide["kept"] > 0].sum().to_dict()
        return events.scores(pooled).get(column, math.nan)  # e.g. no per-k histograms stored
    raise ValueError(f"unknown metric column {column!r}")


def bounds(column: str) -> tuple[float, float]:
    """Where a column's values (and so its interval) can lie: event scores are fractions."""
    if column in RATES:
        return (0.0, math.inf)
    return COLUMNS[column][2] if column in COLUMNS else (0.0, 1.0)


@dataclass
class Cell:
    mean: float
    low: float
    high: float
    n: int
    """Seeds (or, with one seed or ``replicates``, items)."""


def replicates(runs: dict[int, pd.DataFrame]) -> bool:
    """Whether every seed's run has the same value of every metric on every item (an agent that
    neither trains nor draws at random, such as the rule-based driver, gives one run per seed)."""
    tables = [by_item(run) for run in runs.values()]
    return len(tables) >= 2 and all(t.equals(tables[0]) for t in tables[1:])


def pooled_interval(runs: dict[int, pd.DataFrame], column: str) -> tuple[float, float]:
    """The 95% interval of every seed's routes taken together: Wilson's for a share of routes
    (``SHARES``, as ``table.summarize`` gives a run's), Garwood's Poisson one for a ``RATES``
    column; NaN for any other column."""
    if column in RATES:
        _, low, high = rate(pd.concat([by_item(run) for run in runs.values()]), column)
        return low, high
    if column in SHARES:
        scale = COLUMNS[column][1]
        hits = np.concatenate([column_values(run, column) for run in runs.values()]) / scale
        if len(hits):
            low, high = wilson(int(hits.sum()), len(hits))
            return low * scale, high * scale
    return math.nan, math.nan


def cell(runs: dict[int, pd.DataFrame], column: str) -> Cell:
    """Mean over seeds with the interval over seeds; over items when there is one seed, or when
    the seeds are ``replicates`` of one run (whose spread over seeds, zero, says nothing of how
    far its mean could lie from the agent's). Where every seed (or every route of the one seed)
    gives a share of routes or a rate the same value (no route collided, say), that interval has
    no width, and the ``pooled_interval`` of the routes stands instead."""
    if replicates(runs):
        first = min(runs)
        runs = {first: runs[first]}
    per_seed = np.array([seed_value(run, column) for run in runs.values()])
    per_seed = per_seed[np.isfinite(per_seed)]
    if len(per_seed) >= 2:
        (mean, low, high), n = mean_ci(per_seed, bounds=bounds(column)), len(per_seed)
    elif len(per_seed) == 1 and column in COLUMNS:
        items = column_values(next(iter(runs.values())), column)
        (mean, low, high), n = mean_ci(items, bounds=bounds(column)), len(items)
    elif len(per_seed) == 1 and column in RATES:  # the run's Poisson interval
        return Cell(*rate(by_item(next(iter(runs.values()))), column), 1)
    else:
        return Cell(float(per_seed[0]) if len(per_seed) else math.nan, math.nan, math.nan, 1)
    pooled = pooled_interval(runs, column) if low == high else (math.nan, math.nan)
    if np.isfinite(pooled).all():
        low, high = pooled
    return Cell(mean, low, high, n)


def seed_differences(
    a: dict[int, pd.DataFrame], b: dict[int, pd.DataFrame], column: str
) -> np.ndarray:
    """``a - b`` on each common seed (in seed order) where both are defined."""
    seeds = sorted(set(a) & set(b))
    diffs = np.array([seed_value(a[s], column) - seed_value(b[s], column) for s in seeds])
    return diffs[np.isfinite(diffs)]


def difference(
    a: dict[int, pd.DataFrame], b: dict[int, pd.DataFrame], column: str
) -> tuple[float, float, float]:
    """Mean of ``a - b`` and its 95% interval: paired over common seeds (>= 2), else Welch over
    the items of the single seed."""
    diffs = seed_differences(a, b, column)
    if len(diffs) >= 2:
        return mean_ci(diffs)
    if column in COLUMNS and len(a) == len(b) == 1:
        x, y = (
            column_values(next(iter(a.values())), column),
            column_values(next(iter(b.values())), column),
        )
        if len(x) >= 2 and len(y) >= 2:
            test = stats.ttest_ind(x, y, equal_var=False)
            interval = test.confidence_interval(0.95)
            return float(x.mean() - y.mean()), float(interval.low), float(interval.high)
    mean = float(diffs[0]) if len(diffs) else math.nan
    return mean, math.nan, math.nan


def route_contributions(a: pd.DataFrame, b: pd.DataFrame, column: str) -> pd.Series | None:
    """What each route pair (scenario, route seed) adds to one seed's ``a - b`` of ``column``
    (two runs' ``by_item``), such that their variance over the ``n`` pairs, divided by ``n``, is
    the variance the routes' sampling gives that difference. For a mean over routes (``COLUMNS``)
    it is the routes' paired difference. A rate over exposure (``RATES``: ``R = sum c / sum k``)
    is a ratio of means, so each route adds its linearised residual ``(c - R k) / mean(k)``
    (the delta method), ``a``'s minus ``b``'s, with ``R`` and ``mean(k)`` over the paired
    routes. Only routes both runs hold count (where one holds more, its value, over all of
    them, may differ from the paired routes'). None where a metric is missing or a run's paired
    routes have no exposure."""
    if column in COLUMNS:
        metric, scale, _ = COLUMNS[column]
        if metric not in a or metric not in b:
            return None
        return ((a[metric] - b[metric]) * scale).dropna()
    count, exposure, scale = RATES[column]
    if not {count, exposure} <= set(a) & set(b):
        return None
    paired = pd.concat({"a": a[[count, exposure]], "b": b[[count, exposure]]}, axis=1).dropna()
    residuals = []
    for side in ("a", "b"):
        c, k = paired[side][count], paired[side][exposure]
        if not k.sum() > 0:
            return None
        residuals.append((c - c.sum() / k.sum() * k) / k.mean())
    return (residuals[0] - residuals[1]) * scale


def route_sampling_variance(
    a: dict[int, pd.DataFrame], b: dict[int, pd.DataFrame], column: str
) -> float:
    """The variance a seed's ``a - b`` (a ``COLUMNS`` or ``RATES`` column) has from its routes'
    sampling alone: the mean over common seeds of ``var(route_contributions) / n``, over the
    seed's ``n`` route pairs. A seed without an event in either run adds 0, as it should on
    average (each seed's estimate is unbiased, or nearly so for a rate, and so is their mean).
    nan with fewer than two common seeds, an event column, or a seed whose
    ``route_contributions`` are None or fewer than two."""
    seeds = sorted(set(a) & set(b))
    if (column not in COLUMNS and column not in RATES) or len(seeds) < 2:
        return math.nan
    sampling = []
    for seed in seeds:
        paired = route_contributions(by_item(a[seed]), by_item(b[seed]), column)
        if paired is None or len(paired) < 2:
            return math.nan
        sampling.append(paired.var(ddof=1) / len(paired))
    return float(np.mean(sampling))


def route_share(a: dict[int, pd.DataFrame], b: dict[int, pd.DataFrame], column: str) -> float:
    """How much of the seeds' spread in ``a - b`` (a ``COLUMNS`` or ``RATES`` column) the routes'
    sampling explains: ``route_sampling_variance`` over the variance of the seeds' differences
    that ``difference`` takes its interval from. Near 1 (or above it: the training's own share is
    then too small to measure) more routes per seed narrow the interval; near 0 the trainings
    differ, and only more seeds do. Both variances are estimated from the seeds at hand, so with
    a few seeds the share is rough. nan with fewer than two common seeds, an event column, or
    no spread."""
    sampling = route_sampling_variance(a, b, column)
    if math.isnan(sampling):
        return math.nan
    spread = np.var(seed_differences(a, b, column), ddof=1)
    return float(sampling / spread) if spread > 0 else math.nan


def floored_difference(
    a: dict[int, pd.DataFrame], b: dict[int, pd.DataFrame], column: str
) -> tuple[float, float, float]:
    """``difference``'s paired mean and t-interval over the common seeds, with the seeds'
    variance taken as at least ``route_sampling_variance``: a seed's difference varies by at
    least what its routes' sampling gives it, so where the seeds happen to agree more closely
    (rare 0/1 events: four seeds each one collision apart read a zero-width interval) the
    interval does not narrow below what the routes allow. ``difference`` where the floor is not
    defined (an event column, fewer than two seeds)."""
    diffs = seed_differences(a, b, column)
    sampling = route_sampling_variance(a, b, column)
    if math.isnan(sampling) or len(diffs) < 2:
        return difference(a, b, column)
    mean = float(diffs.mean())
    variance = max(float(np.var(diffs, ddof=1)), sampling)
    half = stats.t.ppf(0.975, len(diffs) - 1) * math.sqrt(variance / len(diffs))
    return mean, mean - half, mean + half


def verdict(intervals: list[tuple[float, float, float]], lower_is_better: bool = False) -> str:
    """From the intervals of ``better - other``: reproduced when every one lies on the better
    side of 0 (above; below for a ``LOWER`` metric), contradicted when any lies on the
    other side."""
    if lower_is_better:
        intervals = [(-m, -high, -low) for m, low, high in intervals]
    if any(high < 0 for _, _, high in intervals):
        return "contradicted"
    if intervals and all(low > 0 for _, low, _ in intervals):
        return "reproduced"
    return "inconclusive"


def load_runs(store: ResultStore, name: str) -> dict[str, dict[int, pd.DataFrame]]:
    """Row -> seed -> that run's results (run ids ``<ablation>/<row>/seed<k>``), each of the
    configuration it was last evaluated with (``ResultStore.current_frame``)."""
    frame = store.current_frame()
    frame = frame[frame.run_id.str.startswith(f"{name}/")]
    runs: dict[str, dict[int, pd.DataFrame]] = {}
    for run_id, run in frame.groupby("run_id"):
        _, row, seed = run_id.split("/")
        runs.setdefault(row, {})[int(seed.removeprefix("seed"))] = run
    return runs


def spec_for(name: str) -> dict[str, Any]:
    path = PROJECT_ROOT / "ablations" / f"{name}.yaml"
    return yaml.safe_load(path.read_text()) if path.exists() else {"paper": {}, "claims": []}


def build_table(ablation: DictConfig, runs: dict[str, dict[int, pd.DataFrame]]) -> pd.DataFrame:
    """Long table: one row per (row, metric) with ours, the paper's and the delta to default."""
    spec = spec_for(ablation.name)
    labels = ablation.get("labels") or {}
    records = []
    for row in ablation.rows:
        if row not in runs:
            continue
        for column in ablation.metrics:
            ours = cell(runs[row], column)
            default = cell(runs[ablation.default], column) if ablation.default in runs else None
            records.append(
                {
                    "row": row,
                    "label": labels.get(row, row),
                    "metric": column,
                    "mean": ours.mean,
                    "low": ours.low,
                    "high": ours.high,
                    "n": ours.n,
                    "seeds": len(runs[row]),
                    "delta": ours.mean - default.mean if default else math.nan,
                    "paper": (spec.get("paper") or {}).get(row, {}).get(column, math.nan),
                }
            )
    return pd.DataFrame(records)


def claim_verdicts(ablation: DictConfig, runs: dict[str, dict[int, pd.DataFrame]]) -> list[dict]:
    out = []
    for claim in spec_for(ablation.name).get("claims", []):
        better, metric = claim["better"], claim["metric"]
        if better not in runs or any(o not in runs for o in claim["than"]):
            out.append({**claim, "verdict": "not run", "differences": [], "route_shares": []})
            continue
        diffs = [floored_difference(runs[better], runs[other], metric) for other in claim["than"]]
        shares = [route_share(runs[better], runs[other], metric) for other in claim["than"]]
        lower = metric in LOWER
        verdicts = {"verdict": verdict(diffs, lower), "differences": diffs, "route_shares": shares}
        out.append({**claim, **verdicts})
    return out


def _fmt(value: float, digits: int) -> str:
    return "–" if not np.isfinite(value) else f"{value:.{digits}f}"


def shown_metrics(table: pd.DataFrame, ablation: DictConfig) -> list[str]:
    """The ablation's metrics that some row has a value of, ours or the paper's (event scores
    are left out where no row scored events); all of them where none has one."""
    valued = table[table[["mean", "paper"]].notna().any(axis=1)]
    shown = [m for m in ablation.metrics if (valued.metric == m).any()]
    return shown or list(ablation.metrics)


def wide_strings(table: pd.DataFrame, ablation: DictConfig, latex: bool) -> pd.DataFrame:
    """Row x (metric, ours | paper) strings of the ``shown_metrics``: mean [95% interval],
    delta, best in bold (when at least two rows have a value)."""
    best = {
        metric: means.min() if metric in LOWER else means.max()
        for metric, means in table.groupby("metric")["mean"]
        if means.notna().sum() > 1
    }
    out: dict[tuple[str, str], list[str]] = {}
    rows = list(dict.fromkeys(table["label"]))
    for column in shown_metrics(table, ablation):
        # event scores are fractions, rates a few per km, the rest percentages
        d = 3 if "/" in column else 2 if column in RATES else 1
        part = table[table.metric == column].set_index("label")
        ours, paper = [], []
        for label in rows:
            r = part.loc[label]
            text = _fmt(r["mean"], d)
            if np.isfinite(r["low"]):
                text += f" [{_fmt(r['low'], d)}, {_fmt(r['high'], d)}]"
            if column in best and r["mean"] == best[column]:
                text = f"\\textbf{{{text}}}" if latex else f"**{text}**"
            if np.isfinite(r["delta"]) and r["row"] != ablation.default:
                text += f" ({r['delta']:+.{d}f})"
            ours.append(text)
            paper.append(_fmt(r["paper"], d))
        out[(column, "ours")] = ours
        out[(column, "paper")] = paper
    frame = pd.DataFrame(out, index=rows)
    frame.index.name = "row"
    return frame


def flat_columns(frame: pd.DataFrame) -> pd.DataFrame:
    out = frame.copy()
    out.columns = [f"{metric} ({source})" for metric, source in frame.columns]
    return out


PANELS_PER_ROW = 4
"""Metric panels side by side in an ablation's figure; more wrap onto further rows."""

LABEL_CHARACTERS = 24
"""Row labels wrap at this width, on the left of each row of panels."""


def plot(table: pd.DataFrame, ablation: DictConfig, path: Path) -> Path:
    """Each metric in a panel: one line per row of the ablation (the same order in every panel,
    labelled on the left), its mean and 95% interval, and the paper's value where it has one.
    Only ``shown_metrics`` get a panel."""
    metrics = shown_metrics(table, ablation)
    labels = list(dict.fromkeys(table["label"]))
    wrapped = [textwrap.fill(str(label), LABEL_CHARACTERS) for label in labels]
    columns = min(len(metrics), PANELS_PER_ROW)
    rows = -(-len(metrics) // columns)
    lines = sum(label.count("\n") + 1 for label in wrapped)  # a tick label's lines need room
    panel_height = 0.9 + 0.32 * len(labels) + 0.12 * (lines - len(labels))
    fig, axes = plt.subplots(
        rows,
        columns,
        figsize=(2.2 + 2.6 * columns, 0.5 + panel_height * rows),
        squeeze=False,
        sharey=True,
    )
    for ax in axes.flat[len(metrics) :]:
        ax.set_visible(False)
    y = np.arange(len(labels))
    for ax, column in zip(axes.flat, metrics, strict=False):
        part = table[table.metric == column].set_index("label").reindex(labels)
        err = np.vstack([part["mean"] - part["low"], part["high"] - part["mean"]])
        ax.errorbar(part["mean"], y, xerr=np.nan_to_num(err), fmt="o", capsize=3, label="ours")
        if part["paper"].notna().any():
            ax.plot(part["paper"], y, "x", color="crimson", label="paper")
            ax.legend(fontsize=7)
        ax.set_title(column, fontsize=9)
        ax.tick_params(labelsize=8)
        ax.grid(axis="x", alpha=0.3)
    axes[0, 0].set_yticks(y, wrapped)
    axes[0, 0].set_ylim(len(labels) - 0.5, -0.5)  # the first row on top
    fig.suptitle(f"{ablation.name} ({source(ablation)}): mean and 95% interval")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def source(ablation: DictConfig) -> str:
    table = ablation.get("table")
    return "not a paper table" if table is None else f"paper Table {table}"


def spread_note(share: float) -> str:
    """A claim's ``route_share``, as the report prints it beside the difference."""
    if not np.isfinite(share):
        return ""
    return f", routes {min(share, 1.0):.0%} of the seeds' spread"


def driven_routes(runs: dict[str, dict[int, pd.DataFrame]]) -> str:
    """What the rows were driven on, read from their results: per scenario, how many routes a
    training seed holds and their route seeds ("" where no run holds a route)."""
    counts: dict[str, set[int]] = {}
    seeds: dict[str, set[int]] = {}
    for row in runs.values():
        for run in row.values():
            driven = run[run.metric == DONE_METRIC["route"]]
            for scenario, routes in driven.groupby("scenario"):
                counts.setdefault(scenario, set()).add(routes.route_seed.nunique())
                seeds.setdefault(scenario, set()).update(routes.route_seed.astype(int))
    parts = []
    for scenario in sorted(counts):
        low, high = min(counts[scenario]), max(counts[scenario])
        many = f"{low}" if low == high else f"{low}–{high}"
        first, last = min(seeds[scenario]), max(seeds[scenario])
        parts.append(f"{scenario} {many} a training seed (route seeds {first}–{last})")
    return f"Routes: {', '.join(parts)}." if parts else ""


def markdown(
    table: pd.DataFrame,
    claims: list[dict],
    ablation: DictConfig,
    routes: str = "",
    command: str = "",
) -> str:
    """The report's text; ``routes``: ``driven_routes``; ``command``: what made it."""
    spec = spec_for(ablation.name)
    seeds = sorted(set(table["seeds"])) if len(table) else []
    lines = [
        f"# {spec.get('title', ablation.name)} ({source(ablation)})",
        "",
        *([f"Made with `{command}`.", ""] if command else []),
        f"Ours: mean [95% interval] over seeds ({'/'.join(map(str, seeds))} per row; with one"
        " seed, or seeds that all reproduced one run, over its routes; where every seed gives a"
        " share of routes or a rate the same value, over all their routes), the delta to the"
        f" default row `{ablation.default}` in brackets, the best value bold. Paper: "
        f"{spec.get('paper_setting', 'the paper')}.{' ' + routes if routes else ''}",
        "",
        flat_columns(wide_strings(table, ablation, latex=False)).to_markdown(),
        "",
        "## Claims",
        "",
        "Each difference is paired by seed, with its 95% interval (for a mean or a per-km rate"
        " over routes, the seeds' variance taken as at least what sampling the routes gives a"
        ' seed: seeds that agree by chance do not narrow it); "routes" is the share of the'
        " seeds' spread in it that sampling the routes explains: near 100% more routes per seed"
        " narrow the interval, well below it only more seeds do.",
        "",
    ]
    for claim in claims:
        diffs = "; ".join(
            f"vs {o}: {m:+.2f} [{lo:.2f}, {hi:.2f}]{spread_note(share)}"
            for o, (m, lo, hi), share in zip(
                claim["than"], claim["differences"], claim["route_shares"], strict=False
            )
        )
        lines.append(f"- **{claim['verdict']}** — {claim['claim']} ({claim['metric']}; {diffs})")
    if spec.get("notes"):
        lines += ["", "## Notes", "", spec["notes"]]
    return "\n".join(lines) + "\n"


def command_line(module: str, overrides: Sequence[str]) -> str:
    """The shell command ``python -m module overrides...``, each override quoted as needed."""
    return " ".join(["python", "-m", module, *map(shlex.quote, overrides)])


def write_report(cfg: DictConfig, command: str = "") -> dict[str, Path]:
    """Write the ablation's .md, .tex, .csv and figure (``command``: the command line that made
    it, for the .md); return their paths."""
    ablation = cfg.ablation
    store_path = Path(cfg.results)
    if not store_path.exists():
        raise FileNotFoundError(f"no results at {store_path}: run python -m rawmpc_lit.sweep first")
    runs = load_runs(ResultStore(store_path), ablation.name)
    if not runs:
        raise ValueError(f"{store_path} holds no run of ablation {ablation.name!r}")
    with pivots_kept():
        table = build_table(ablation, runs)
        claims = claim_verdicts(ablation, runs)
    out = Path(cfg.report.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "md": out / f"{ablation.name}.md",
        "tex": out / f"{ablation.name}.tex",
        "csv": out / f"{ablation.name}.csv",
        "figure": plot(table, ablation, out / "figures" / f"{ablation.name}.png"),
    }
    paths["md"].write_text(markdown(table, claims, ablation, driven_routes(runs), command))
    wide = wide_strings(table, ablation, latex=True).rename_axis(index=None)
    caption = f"{ablation.name}: mean [95\\% interval] (delta to the default)"
    latex = wide.style.to_latex(hrules=True, multicol_align="c", caption=caption)
    paths["tex"].write_text(latex.replace("ε", "$\\varepsilon$"))
    table.to_csv(paths["csv"], index=False)
    wandb_log.log_report(cfg, table, claims, paths["figure"])
    log.info("report: %s", ", ".join(str(p) for p in paths.values()))
    return paths


@hydra.main(config_path=str(CONFIG_DIR), config_name="report", version_base="1.3")
def main(cfg: DictConfig) -> None:
    write_report(cfg, command_line("rawmpc_lit.report", HydraConfig.get().overrides.task))


if __name__ == "__main__":
    main()
