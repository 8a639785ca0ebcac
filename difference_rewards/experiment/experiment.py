"""Experiment: builds the components one config names and runs them; Hydra-free.

    from difference_rewards import Config, Experiment
    result = Experiment(Config()).run()          # no tracking
    result.curve["G"]                             # [n_logs, trials]
"""
from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from omegaconf import DictConfig

from ..base.errors import first_line
from ..base.heap import frozen_heap
from ..base.progress import progress_bar
from ..config import Checked, Config, check, option, trial_seeds
from .checkpoints import CheckpointError, check_shapes, load_state, save_state
from .faults import inject, injected_fault


@dataclass
class Result:
    """What a run produced: logged steps, per-trial metric curves, final state."""

    seeds: list[int]
    steps: list[int] = field(default_factory=list)
    curve: dict[str, list[np.ndarray]] = field(default_factory=dict)
    state: dict[str, np.ndarray] = field(default_factory=dict)
    spec: dict = field(default_factory=dict)
    resumed_from: int | None = None  # the checkpoint step a resumed run continued from
    measured: dict[str, np.ndarray] = field(default_factory=dict)  # factoredness etc., if measured
    engine: str = ""  # what ran the learner's inner loop, e.g. "fused" or "eager (<why>)"
    threads: str = ""  # torch threads and why (experiment/threads.py)

    def final(self, name: str) -> np.ndarray:
        return self.curve[name][-1]

    def as_arrays(self) -> dict[str, np.ndarray]:
        return {k: np.stack(v) for k, v in self.curve.items()}


class Experiment:
    """One job: ``cfg.trials`` batched trials of one domain/reward/learner setting."""

    def __init__(self, cfg: Config | DictConfig | Checked, tracker=None, in_worker: bool = False, state_path=None):
        """``cfg``: a config, validated here, or a :class:`~difference_rewards.config.Checked`
        one (validated by the caller, not again). ``state_path``: where this job keeps its
        full-state checkpoint (every ``learner.checkpoint_every``); if one is there, the
        run continues from it."""
        checked = check(cfg)
        self.cfg, self.digest = checked.cfg, checked.digest
        self.tracker = tracker
        self.in_worker = in_worker
        self.state_path = state_path
        self.seeds = trial_seeds(self.cfg)

    def build(self):
        """The domain, approximator (or None), reward and learner the config names."""
        cfg = self.cfg
        build = lambda axis: option(axis, getattr(cfg, axis).name).build()  # noqa: E731
        domain = build("domain").from_config(cfg.domain, device=cfg.device)
        approximator = None
        if option("reward", cfg.reward.name).needs_approximator:
            approximator = build("approximator")(cfg.approximator, domain, len(self.seeds))
        reward = build("reward")(cfg.reward, domain, approximator)
        learner = build("learner")(cfg.learner, domain, reward, self.seeds, device=cfg.device,
                                   approximator=approximator)
        return domain, approximator, reward, learner

    def run(self) -> Result:
        domain, approximator, reward, learner = self.build()
        result = Result(seeds=self.seeds)
        warmup = getattr(getattr(approximator, "cfg", None), "warmup", None)
        if warmup is not None and warmup >= learner.rewarded_steps:  # (a smoke-scale budget, say)
            print(f"warning: approximator.warmup={warmup:,} covers all {learner.rewarded_steps:,} rewarded steps of "
                  f"this run: every agent learns from G (lower the warm-up or raise the budget)", file=sys.stderr)

        fault = injected_fault(self.cfg.seed)

        def on_log(step: int, metrics: dict[str, np.ndarray]) -> None:
            if fault and step >= fault[1]:
                inject(fault[0], step)
            result.steps.append(step)
            for name, values in metrics.items():
                result.curve.setdefault(name, []).append(np.asarray(values, dtype=np.float64))
            if self.tracker is not None:
                self.tracker.log_step(step, metrics, self.seeds)
            # at least every checkpoint_seconds of wall time, on a logged step, so that an
            # interrupted run continues by default (the learner's own are every checkpoint_every)
            if (self.state_path is not None and 0 < seconds <= time.monotonic() - saved[1]
                    and step < learner.budget):
                save(step)

        # validate() allows the selection measure only for learners with populations
        selection = self.cfg.measure.selection_at if self.cfg.measure.selection_teams > 0 else None
        resuming = self.state_path is not None and self.state_path.exists()
        if selection == "fresh":
            # the initial populations; a resumed run logged them before its first checkpoint
            self._measure_selection(learner, approximator, result, log_step=None if resuming else 0)
        if resuming:
            self._resume(learner, approximator, result)

        seconds = self.cfg.checkpoint_seconds
        saved = [None, time.monotonic()]  # the step and the time of the last checkpoint

        def on_checkpoint(step: int, state: dict) -> None:
            if self.tracker is not None and self.spec:  # the champion, for export
                self.tracker.log_checkpoint(step, state, self.spec)
            if self.state_path is not None and saved[0] != step:
                save(step)

        def save(step: int) -> None:
            meta = {
                "config_digest": self.digest,
                "step": step,
                "run_id": getattr(self.tracker, "run_id", None),
                "rows": getattr(self.tracker, "rows", []),
            }
            # the checkpoint first, then its points: a kill in between leaves points
            # missing from MLflow, which the resume sends from the rows, never twice
            save_state(self.state_path, self._full_state(learner, approximator), meta)
            saved[:] = [step, time.monotonic()]
            if self.tracker is not None:
                self.tracker.flush()

        if option("learner", self.cfg.learner.name).backend == "torch":
            import torch  # 2.3 s: a numpy learner's job (the bar) never loads it

            from . import threads  # torch, as above

            n, why = threads.choose(lambda: self.build()[3], learner, self.in_worker, learner.budget)
            torch.set_num_threads(n)
            result.threads = f"{n} ({why})"
            if self.tracker is not None:
                self.tracker.set_tag("threads", result.threads)
        self.spec = getattr(learner, "policy_spec", dict)()
        result.engine = getattr(learner, "engine", "numpy" if option("learner", self.cfg.learner.name).backend != "torch" else "eager")
        if self.tracker is not None:
            self.tracker.set_tag("engine", result.engine)
        budget = learner.budget
        with progress_bar(budget, self.cfg.reward.name, self.cfg.progress, self.in_worker) as bar, frozen_heap():
            learner.run(budget, self.cfg.log_every, on_log, progress=bar, on_checkpoint=on_checkpoint)
        result.state = dict(learner.state_dict())
        if approximator is not None:
            result.state.update({k: numpy_state(v) for k, v in approximator.state_dict().items()})
        result.spec = self.spec
        if selection == "final":
            self._measure_selection(learner, approximator, result,
                                    log_step=result.steps[-1] if result.steps else None)
        if self.cfg.measure.samples > 0:  # factoredness / learnability of what was trained
            from .measure import measure  # torch (2.3 s), for jobs that measure only

            m = measure(self.cfg, result.state, in_worker=self.in_worker)
            result.measured.update(m.metrics(self.cfg.reward.name))  # beside the selection measure
            if self.tracker is not None and result.steps:
                self.tracker.log_step(result.steps[-1], result.measured, self.seeds)
        return result


    def _measure_selection(self, learner, approximator, result, log_step: int | None) -> None:
        """Selection quality of G, D, D++ (``Dpp``, coupled domains only) and (if this
        run's reward needs an approximator: D_hat, the fitness critic) its reading, under
        the reward's label, on the learner's populations as they are now
        (measures/selection.py), logged at ``log_step``."""
        from ..measures.selection import selection_quality  # torch (2.3 s), for CCEA jobs only

        def build(reward):  # this config with another reward (and no approximator), or as it is
            cfg = self.cfg
            if reward is not None:
                cfg = dataclasses.replace(cfg, reward=option("reward", reward).schema(),
                                          approximator=option("approximator", "none").schema())
            return Experiment(cfg).build()[3]

        readings = {"G": "global", "D": "difference"}
        if getattr(self.cfg.domain, "coupling", 1) > 1:  # D++ is D at coupling 1
            readings["Dpp"] = "dpp"
        own = option("reward", self.cfg.reward.name)
        if own.needs_approximator:
            readings[own.label] = None
        measured = selection_quality(build, readings, self._full_state(learner, approximator),
                                     self.cfg.measure.selection_teams)
        result.measured.update(measured)
        if self.tracker is not None and log_step is not None:
            self.tracker.log_step(log_step, measured, self.seeds)

    @staticmethod
    def _full_state(learner, approximator) -> dict[str, np.ndarray]:
        state = dict(learner.full_state())
        if approximator is not None:
            state.update({k: numpy_state(v) for k, v in approximator.state_dict().items()})
        return state

    def _resume(self, learner, approximator, result) -> None:
        state, meta = load_state(self.state_path, self.digest)
        check_shapes(self.state_path, state, self._full_state(learner, approximator))
        step = int(meta["step"])
        if step > learner.budget:
            raise CheckpointError(self.state_path, f"its step {step:,} is beyond this job's {learner.budget:,}")
        try:
            learner.load_full_state(state)
            if approximator is not None:
                approximator.load_state_dict(state)
        except (ValueError, TypeError, KeyError, IndexError, RuntimeError) as e:  # an RNG state, a table that does not load
            raise CheckpointError(self.state_path, f"its state cannot be restored ({type(e).__name__}: "
                                                   f"{first_line(e)})") from None
        own = learner.steps_done
        if own != step:
            raise CheckpointError(self.state_path, f"its meta record says step {step:,}, its learner's state "
                                                   f"{own:,}")
        result.resumed_from = step


def numpy_state(x):
    return x.detach().cpu().numpy() if hasattr(x, "detach") else x
