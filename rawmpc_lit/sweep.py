"""``python -m rawmpc_lit.sweep ablation=<name>``: an ablation of the paper, end to end.

The ablation config (``conf/ablation/<name>.yaml``) names its rows (each a list of overrides) and
its seeds in ``hydra.sweeper.params``; ``conf/sweep.yaml`` makes the command a Hydra multirun with
the launcher ``hydra/launcher=...`` (joblib by default: one job per core). A job composes its
row's config, trains what the stage cache does not hold (``train.run``) and evaluates what the
results store does not hold (``evaluate``), so an interrupted sweep reruns only what is missing.
When every job is done, ``ReportCallback`` writes the report (``rawmpc_lit.report``).

``python -m rawmpc_lit.sweep hparams_search=<name>`` runs an Optuna search instead
(``rawmpc_lit.search``).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

import hydra
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from rawmpc_lit.evaluate import evaluate
from rawmpc_lit.interrupt import stop_on_sigterm
from rawmpc_lit.paths import CONFIG_DIR
from rawmpc_lit.train import set_threads

log = logging.getLogger(__name__)


def row_overrides(cfg: DictConfig, row: str, command: Sequence[str] = ()) -> list[str]:
    """The overrides that make ``row`` of the ablation: the ablation's own ones, then the
    ``command``'s (which may change them, e.g. more event episodes), then the row's (which define
    it)."""
    rows = cfg.ablation.rows
    if row not in rows:
        raise ValueError(f"ablation {cfg.ablation.name!r} has no row {row!r}; rows: {list(rows)}")
    return [*cfg.ablation.get("overrides", []), *command, *rows[row]]


def compose_sweep(overrides: list[str]) -> DictConfig:
    """The sweep config with ``overrides`` (inside a running app or not)."""
    if GlobalHydra.instance().is_initialized():
        return compose(config_name="sweep", overrides=overrides)
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose(config_name="sweep", overrides=overrides)


def job(cfg: DictConfig, overrides: list[str]) -> float:
    """Train and evaluate one row x seed (``row_overrides`` with the command's); returns its mean
    driving score."""
    set_threads(cfg)
    row_cfg = compose_sweep(row_overrides(cfg, cfg.ablation.row, overrides))
    summary = evaluate(row_cfg)
    return float(summary.iloc[0].get("DS/mean", float("nan")))


class ReportCallback(Callback):
    """Writes the ablation's report once the multirun is over."""

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        from rawmpc_lit import report

        command = report.command_line("rawmpc_lit.sweep", config.hydra.overrides.task)
        report.write_report(config, command)


@hydra.main(config_path=str(CONFIG_DIR), config_name="sweep", version_base="1.3")
def main(cfg: DictConfig) -> float | None:
    if cfg.get("hparams_search"):
        from rawmpc_lit import search

        return search.run(cfg)
    return job(cfg, list(HydraConfig.get().overrides.task))


if __name__ == "__main__":
    stop_on_sigterm()
    main()
