"""The paper's Fig. 5 experiment (IV-C): the flat DQN and the skill-based HRL over seeds.

:func:`run_fig5` trains every (seed, agent) run of a :class:`agents.config.Fig5Config`, has their
policy snapshots evaluated, then writes the summary tables and the figure
(:mod:`agents.curves`).

Output folder of :func:`run_fig5`
---------------------------------
``fig5_config.json`` (the :class:`Fig5Config` and the scenario), ``<agent>/seed_<k>/`` (one
training run each, the folder of :func:`agents.train.train_dqn` /
:func:`agents.train.train_hrl`: ``config.json``, ``eval.csv``, ``snapshots/``, ``model.zip``,
...), ``fig5_summary.csv``, ``fig5_milestones.csv`` and ``fig5.png``.

Choices
-------
* By default runs are trained one after the other, in the order seed 0 (dqn, hrl), seed 1 (dqn,
  hrl), ...: the budget is seconds of training time, and two trainings side by side would share
  the cores with the evaluations. Each run's snapshots are evaluated in a second process while
  the next run trains: one core trains, the other evaluates, and the curves do not depend on how
  long evaluation takes. ``workers`` > 1 trains runs in parallel processes instead (use a CPU-time
  clock when there are more of them than cores). Interleaving the agents per seed keeps a
  partially finished experiment balanced between them.
* A run whose ``model.zip`` exists is skipped (after checking that its ``config.json`` was made
  with the same training settings and scenario, so runs of different experiments never mix): a
  killed experiment restarts where it stopped, and snapshots left unevaluated are evaluated. A
  run folder with an unfinished run makes the training function refuse to start unless
  ``resume=True``, which continues it from its last checkpoint.
* Each run is its agent's template (``Fig5Config.dqn`` / ``hrl``) with the run's seed; by
  default both templates hold the paper's DQN settings and evaluate on the same episodes.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from sumo_merge import ScenarioConfig

from .config import DqnSettings, Fig5Config
from .curves import FIG5_CONFIG_FILE, FIG5_PLOT_FILE, plot_fig5, run_dir, summarise_fig5
from .diagnostics import evaluate_snapshots
from .evaluation import DEFAULT_START_METHOD
from .records import CONFIG_FILE, MODEL_FILE, read_run_record, settings_differences, write_json
from .skill_set import SkillSet
from .train import DQN_RUN_FILES, train_dqn, train_hrl

__all__ = ["run_fig5"]

log = logging.getLogger(__name__)


# ------------------------------------------------------------------------------------ training
def _run_record(config: DqnSettings, agent: str, scenario: ScenarioConfig) -> dict[str, Any]:
    return {"kind": agent, "config": config.to_dict(), "scenario": scenario.to_dict()}


def _check_finished_run(folder: Path, expected: Mapping[str, Any]) -> None:
    """Refuse to skip a finished run that another experiment's settings made."""
    record = read_run_record(folder)
    if not record:
        raise ValueError(f"{folder}: a model.zip without {CONFIG_FILE}; not a run of train_dqn/hrl")
    problems = settings_differences(record, expected)
    if problems:
        raise ValueError(
            f"{folder} holds a finished run made with other settings ({'; '.join(problems)}): "
            "use another out_dir or delete that run"
        )


def _train_run(
    agent: str,
    run_config: DqnSettings,
    scenario: ScenarioConfig,
    folder: Path,
    resume: bool,
    evaluate_now: bool,
    progress_bar: bool = False,
) -> Path:
    """Train one run of the experiment (in this process or a pool worker)."""
    train = train_hrl if agent == "hrl" else train_dqn
    return train(
        run_config,
        scenario,
        folder,
        resume=resume,
        progress_bar=progress_bar,
        evaluate_now=evaluate_now,
    )


def _join(process: multiprocessing.process.BaseProcess | None) -> None:
    """Wait for a background evaluation; its failure is the experiment's."""
    if process is not None:
        process.join()
        if process.exitcode != 0:
            raise RuntimeError(
                f"the background snapshot evaluation failed (exit code {process.exitcode})"
            )


def run_fig5(
    config: Fig5Config,
    scenario: ScenarioConfig,
    out_dir: str | os.PathLike[str],
    *,
    resume: bool = False,
    progress_bar: bool = False,
    background_evaluation: bool = True,
    workers: int = 1,
) -> Path:
    """Run the Fig. 5 experiment: train every (seed, agent) run, then summarise and plot.

    Runs are trained one after the other in this process (see the module docstring for why not
    in parallel), each with :func:`agents.train.train_dqn` or :func:`agents.train.train_hrl` into
    ``out_dir/<agent>/seed_<k>/``. The caller must not hold a ``SumoMergeEnv`` open (libsumo runs
    one simulation per process), and a script calling this must keep its top-level code under
    ``if __name__ == "__main__":`` (the evaluation workers use ``forkserver``).

    Parameters
    ----------
    config
        The experiment.
    scenario
        Scenario of training and evaluation, the same for every run.
    out_dir
        Output folder (created); see the module docstring for its layout.
    resume
        Continue unfinished runs from their checkpoints. Finished runs (``model.zip`` present)
        are skipped either way; runs not started yet start.
    progress_bar
        Show each run's training-time progress bar.
    background_evaluation
        With snapshot evaluation, evaluate each run's snapshots in another process while the
        next run trains (one evaluator at a time: one core trains, the other evaluates); False
        evaluates each run right after its training.
    workers
        Runs trained at once, each in its own process (which then evaluates its snapshots); 1
        trains them one after the other in this process (the evaluation of one run overlapping
        the training of the next). More workers than cores bend a wall-clock time axis: use
        the templates' ``training_clock="process_cpu"`` then.

    Returns
    -------
    pathlib.Path
        The figure, ``out_dir / "fig5.png"``.

    Raises
    ------
    FileNotFoundError
        If the HRL agent is requested and its skill set does not exist.
    FileExistsError
        If a run folder holds an unfinished run and ``resume`` is False.
    ValueError
        If a finished run in ``out_dir`` was made with other training settings or scenario.
    """
    if not isinstance(config, Fig5Config):
        raise TypeError(f"config must be a Fig5Config, got {type(config).__name__}")
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ValueError(f"workers = {workers!r}: expected an integer >= 1")
    if not isinstance(scenario, ScenarioConfig):
        raise TypeError(f"scenario must be a ScenarioConfig, got {type(scenario).__name__}")
    if "hrl" in config.agents:
        SkillSet.check_folder(config.template("hrl").skill_set, what="Fig5Config.hrl.skill_set")
    out = Path(out_dir)
    plan = [
        (agent, seed, run_dir(out, agent, seed), config.run_config(agent, seed))
        for seed in config.seeds
        for agent in config.agents
    ]
    for agent, _, folder, run_config in plan:  # fail before training anything
        if (folder / MODEL_FILE).is_file():
            _check_finished_run(folder, _run_record(run_config, agent, scenario))

    write_json(out / FIG5_CONFIG_FILE, {"config": config.to_dict(), "scenario": scenario.to_dict()})
    todo = []
    for index, (agent, seed, folder, run_config) in enumerate(plan, start=1):
        tag = f"[{index}/{len(plan)}] {agent} seed {seed}"
        if (folder / MODEL_FILE).is_file():
            log.info("%s: finished run in %s, skipped", tag, folder)
            continue
        started = any((folder / name).exists() for name in DQN_RUN_FILES)
        todo.append((tag, agent, run_config, folder, resume and started))
    context = multiprocessing.get_context(DEFAULT_START_METHOD)
    evaluator: multiprocessing.process.BaseProcess | None = None
    if workers > 1:  # whole runs in parallel processes, each evaluating its own snapshots
        with ProcessPoolExecutor(workers, mp_context=context, max_tasks_per_child=1) as pool:
            futures = {
                pool.submit(_train_run, agent, run_config, scenario, folder, again, True): tag
                for tag, agent, run_config, folder, again in todo
            }
            for tag, *_ in todo:
                log.info("%s: queued for %d workers", tag, workers)
            for future in as_completed(futures):
                future.result()  # a failed run fails the experiment
                log.info("%s: finished", futures[future])
    else:
        background = background_evaluation and any(
            config.run_config(a, 0).evaluation == "snapshots" for a in config.agents
        )
        for tag, agent, run_config, folder, again in todo:
            log.info("%s: training %g s into %s", tag, run_config.budget_s, folder)
            _train_run(agent, run_config, scenario, folder, again, not background, progress_bar)
            if background:  # evaluate this run on the other core while the next one trains
                _join(evaluator)
                evaluator = context.Process(target=evaluate_snapshots, args=(folder,))
                evaluator.start()
    _join(evaluator)
    for _, _, folder, _ in plan:  # runs whose evaluation a killed experiment left unfinished
        evaluate_snapshots(folder)

    summary = summarise_fig5(out, config)
    return plot_fig5(summary, out / FIG5_PLOT_FILE, running_average_s=config.running_average_s)
