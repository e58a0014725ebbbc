"""``python -m rawmpc_lit.sweep hparams_search=<name>``: an Optuna search, driven directly.

A study (``conf/hparams_search/<name>.yaml``) names the parameters (override key ->
distribution), the metric to maximise and the number of trials. Each trial composes the sweep
config with its drawn overrides, trains (through the stage cache) and is evaluated on validation
routes scenario by scenario: after each scenario the running mean is reported to Optuna, whose
pruner may stop the trial early. Storage is SQLite in the sweep dir by default, or any RDB URL
(PostgreSQL for many workers); a rerun with the same study name resumes: it runs only the
missing trials, and a trial that was running when the search died is run again.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import hydra
import optuna
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from rawmpc_lit.evaluate import evaluate
from rawmpc_lit.sweep import compose_sweep

log = logging.getLogger(__name__)


def suggest(trial: optuna.Trial, params: DictConfig) -> list[str]:
    """The trial's overrides, one per searched key."""
    overrides = []
    for key, spec in params.items():
        if spec.type == "float":
            value: Any = trial.suggest_float(key, spec.low, spec.high, log=spec.get("log", False))
        elif spec.type == "int":
            value = trial.suggest_int(key, spec.low, spec.high, log=spec.get("log", False))
        elif spec.type == "categorical":
            value = trial.suggest_categorical(key, list(spec.choices))
        else:
            raise ValueError(f"{key}: unknown distribution type {spec.type!r}")
        overrides.append(f"{key}={spec.get('template', '{}').format(value)}")
    return overrides


def storage_url(cfg: DictConfig) -> str:
    if cfg.hparams_search.storage:
        return str(cfg.hparams_search.storage)
    path = Path(cfg.sweep_dir) / "optuna.db"
    path.parent.mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{path}"


def trial_overrides(cfg: DictConfig, number: int) -> list[str]:
    """Trial ``number``'s own run id, run dir and evaluation dir (``sweep_dir/trials/trial<n>``):
    trials run side by side (many workers on one storage) never read or overwrite each other's
    models, summaries or trajectories."""
    trial_dir = Path(cfg.sweep_dir) / "trials" / f"trial{number}"
    return [
        f"run_id=search/{cfg.hparams_search.name}/trial{number}",
        f"run_dir={trial_dir}",
        f"eval.out_dir={trial_dir / 'eval'}",
    ]


def objective(cfg: DictConfig, overrides: list[str]):
    s = cfg.hparams_search

    def score(trial: optuna.Trial) -> float:
        drawn = suggest(trial, s.params)
        base = [*overrides, *s.validation, *drawn, *trial_overrides(cfg, trial.number)]
        trial_cfg = compose_sweep(base)
        values = []
        for step, scenario in enumerate(trial_cfg.eval.scenarios):
            part = compose_sweep([*base, f"eval.scenarios=[{scenario}]"])
            summary = evaluate(part)
            values.append(float(summary.iloc[0].get(f"{s.metric}/mean", math.nan)))
            trial.report(sum(values) / len(values), step)
            if trial.should_prune():
                raise optuna.TrialPruned()
        return sum(values) / len(values)

    return score


def run(cfg: DictConfig) -> float:
    """Run the study's missing trials; returns the best value so far."""
    s = cfg.hparams_search
    study = optuna.create_study(
        study_name=s.name,
        storage=storage_url(cfg),
        direction="maximize",
        sampler=optuna.samplers.TPESampler(seed=s.seed),
        pruner=hydra.utils.instantiate(s.pruner),
        load_if_exists=True,
    )
    for stale in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study.enqueue_trial(stale.params, skip_if_exists=False)  # died mid-trial: run it again
        study.tell(stale.number, state=optuna.trial.TrialState.FAIL)
    finished = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    missing = s.n_trials - len(study.get_trials(deepcopy=False, states=finished))
    overrides = list(HydraConfig.get().overrides.task)
    if missing > 0:
        study.optimize(objective(cfg, overrides), n_trials=missing)
    complete = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    if not complete:
        log.info("no trial completed")
        return math.nan
    log.info("best %s %.2f with %s", s.metric, study.best_value, study.best_params)
    return float(study.best_value)
