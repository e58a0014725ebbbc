"""``python -m rawmpc_lit.evaluate agent=<name> [checkpoint=DIR]``: the closed-loop benchmark.

Every scenario of ``eval.scenarios`` x ``eval.routes`` held-out route seeds, driven by the agent
in parallel workers: Bench2Drive-style route metrics (RC, DS, SR, Efficiency, Comfortness), the
NAVSIM-style PDMS on 4 s non-reactive rollouts from logged states, and, for agents with a world
model, the event-prediction quality (Table 10). The agent's training run (``checkpoint``,
``run_dir`` by default) is trained first when it is unfinished. Results go to the results store
(``results``) one task at a time, so a killed evaluation resumes where it stopped; the summary
table is written to ``eval.out_dir/summary.md`` and printed.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import hydra
import pandas as pd
from omegaconf import DictConfig, OmegaConf
from tqdm.auto import tqdm

from rawmpc_lit import env_configs, train, wandb_log
from rawmpc_lit.eval import runner, table
from rawmpc_lit.eval.store import ResultStore
from rawmpc_lit.interrupt import stop_on_sigterm
from rawmpc_lit.paths import CONFIG_DIR

log = logging.getLogger(__name__)


def trained_run(cfg: DictConfig) -> Path | None:
    """The agent's training run: ``checkpoint`` if it names another finished run (trained on
    this config's sensor, ``env.config.observation``), else this config's own run (its stages
    trained first, or taken from the stage cache)."""
    if not cfg.agent.stages:
        return None
    checkpoint = Path(cfg.checkpoint)
    if checkpoint.resolve() != Path(cfg.run_dir).resolve():
        missing = train.missing_stages(cfg, checkpoint)
        if missing:
            raise FileNotFoundError(
                f"{checkpoint} is not a finished {cfg.agent.name} run: it lacks "
                f"{', '.join(missing)} (a run from before a stage existed lacks it too); train it "
                "with python -m rawmpc_lit.train and that run's settings, which reuses the "
                "stages it has from the stage cache"
            )
        gone = sorted(p.name for p in checkpoint.iterdir() if p.is_symlink() and not p.exists())
        if gone:
            raise FileNotFoundError(
                f"{checkpoint} links artifacts that are gone ({', '.join(gone)}): their stage "
                "was removed from the stage cache (python -m rawmpc_lit.stage_cache prune); "
                "rerun the training of that run's config.yaml to restore them"
            )
        trained_with = env_configs.sensor(OmegaConf.load(checkpoint / "config.yaml"))
        shown = env_configs.sensor(cfg)
        if trained_with != shown:
            raise ValueError(
                f"{checkpoint} was trained on the raster {trained_with}, and this evaluation "
                f"would show it {shown}: set env.config.observation to the run's "
                "(e.g. env.config.observation.velocity_channels=false for a run from before "
                "the velocity channels were on by default)"
            )
        return checkpoint
    return train.run(cfg)


def evaluate(cfg: DictConfig) -> pd.DataFrame:
    """Run the missing tasks of this evaluation; return its summary (one row)."""
    start = time.perf_counter()
    train.check_seed(cfg)  # also for an agent without training
    key = runner.config_hash(cfg)  # before any training: an edit made meanwhile changes no key
    run_dir = trained_run(cfg)
    store = ResultStore(cfg.results)
    agent = runner.build_agent(cfg, run_dir, cfg.eval.first_seed)  # fails early on a bad run
    with_events = getattr(agent, "world_model", None) is not None
    store.mark_evaluated(cfg.run_id, key)
    todo = runner.tasks(cfg, store, with_events, key)
    log.info("%s: %d tasks to run (%s)", cfg.run_id, len(todo), cfg.results)
    results = runner.execute(cfg, run_dir, todo, cfg.eval.workers)
    for task, metrics, reference in tqdm(results, total=len(todo), desc="evaluate"):
        runner.file_result(cfg, store, task, metrics, reference, key)
    frame = store.frame(run_id=cfg.run_id, config_hash=key)
    summary = table.summarize(frame)
    out_dir = Path(cfg.eval.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    text = table.markdown(summary)
    (out_dir / "summary.md").write_text(text + "\n")
    summary.to_json(out_dir / "summary.json", orient="records", indent=2)
    (out_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    wandb_log.log_evaluation(cfg, summary)
    log.info("%s\n%s\n(%.0f s)", cfg.run_id, text, time.perf_counter() - start)
    return summary


@hydra.main(config_path=str(CONFIG_DIR), config_name="evaluate", version_base="1.3")
def main(cfg: DictConfig) -> None:
    train.set_threads(cfg)
    evaluate(cfg)


if __name__ == "__main__":
    stop_on_sigterm()
    main()
