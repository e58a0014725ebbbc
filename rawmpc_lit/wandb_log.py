"""W&B logging of evaluations and ablation reports (``logger=wandb`` sets ``wandb.enabled``).

Every evaluation is a run (its resolved config and summary metrics), grouped by ablation and
tagged by row; a report is a run of job type ``report`` with the ablation table as a
``wandb.Table``, the claims' verdicts and the figure. Offline by default (``wandb.mode``); with
``wandb.entity`` set and online mode, a W&B report (wandb-workspaces) is built from the ablation
spec and saved: a bar chart per metric over the rows, aggregated over seeds.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pandas as pd
import wandb
from omegaconf import DictConfig, OmegaConf


def _group_and_tags(cfg: DictConfig) -> tuple[str, list[str]]:
    if "ablation" in cfg:
        return str(cfg.ablation.name), [str(cfg.ablation.row), str(cfg.agent.name)]
    return "evaluate", [str(cfg.agent.name)]


@contextmanager
def wandb_run(cfg: DictConfig, job_type: str, name: str) -> Iterator[wandb.Run]:
    group, tags = _group_and_tags(cfg)
    Path(cfg.wandb.dir).mkdir(parents=True, exist_ok=True)
    run = wandb.init(
        project=cfg.wandb.project,
        entity=cfg.wandb.entity,
        mode=os.environ.get("WANDB_MODE", cfg.wandb.mode),
        dir=cfg.wandb.dir,
        group=group,
        job_type=job_type,
        name=name,
        tags=tags,
        config=OmegaConf.to_container(cfg, resolve=True),
        reinit="create_new",
    )
    try:
        yield run
    finally:
        run.finish()


def log_evaluation(cfg: DictConfig, summary: pd.DataFrame) -> None:
    if not cfg.wandb.enabled:
        return
    row = summary.iloc[0]
    metrics = {k: float(v) for k, v in row.items() if isinstance(v, int | float)}
    with wandb_run(cfg, "evaluate", str(cfg.run_id)) as run:
        run.summary.update(metrics)


def log_report(cfg: DictConfig, table: pd.DataFrame, claims: list[dict], figure: Path) -> None:
    if not cfg.wandb.enabled:
        return
    with wandb_run(cfg, "report", f"{cfg.ablation.name}/report") as run:
        verdicts = pd.DataFrame(
            [{k: c[k] for k in ("claim", "metric", "better", "verdict")} for c in claims]
        )
        run.log(
            {
                "ablation_table": wandb.Table(dataframe=table),
                "claims": wandb.Table(dataframe=verdicts),
                "figure": wandb.Image(str(figure)),
            }
        )
    if cfg.wandb.entity and os.environ.get("WANDB_MODE", cfg.wandb.mode) == "online":
        dashboard(cfg).save()


def dashboard(cfg: DictConfig):
    """The ablation's W&B report: one bar chart per metric, rows on the axis, seeds averaged."""
    import wandb_workspaces.reports.v2 as wr

    a = cfg.ablation
    runset = wr.Runset(
        entity=cfg.wandb.entity,
        project=cfg.wandb.project,
        name=a.name,
        filters=f"Group == '{a.name}'",
    )
    panels = [
        wr.BarPlot(
            title=metric,
            metrics=[f"{metric}/mean"],
            groupby="config.ablation.row",
            groupby_aggfunc="mean",
            groupby_rangefunc="stderr",
        )
        for metric in a.metrics
    ]
    return wr.Report(
        project=cfg.wandb.project,
        entity=cfg.wandb.entity,
        title=f"rawmpc_lit: {a.name} (paper Table {a.get('table', '?')})",
        description="Generated from the ablation spec by rawmpc_lit.report.",
        blocks=[wr.H1(f"{a.name}"), wr.PanelGrid(runsets=[runset], panels=panels)],
    )
