"""Cooperative coevolution of rover policies (paper Algorithm 3), batched in torch.

State: one population of k policy networks per rover, per trial, as a tensor
``[R, N, k, n_params]`` (trials, rovers, members). One generation:
  1. every member gets a mutated copy (a successor): 2k members per population;
  2. each population's 2k members are shuffled into 2k teams, one member per
     population in each team;
  3. all 2k teams of all trials run one episode at once, ``[R, 2k, N]``; a member's
     fitness is the sum over steps of its reward (G, D or D_hat);
  4. epsilon-greedy selection keeps k members per population;
  5. the team of each population's fittest member runs a fresh episode, and its G
     is the plotted performance (paper-notes row 13).
Python loops run over time steps and over the k selection picks (each pick removes
a candidate from the next, so picks are sequential); every pick and step is batched
over trials, teams and rovers.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from dr_robot import rover_core

from ..fused.rover import fused_or_reason, static_reason
from ..fused.torch_uniforms import rand_fn
from ..nets import MLPShape, layers_forward, take_rows, to_layers
from ..options import ConfigError


def top_m(u: torch.Tensor, m: int) -> torch.Tensor:
    """Indices of the ``m`` largest of each row of ``u``, largest first, ties to the lower
    index: the fused kernel's order. ``torch.topk`` leaves tied values in any order, and a
    float32 uniform ties about once in a few thousand generations: the engines would part."""
    vals, idx = u.topk(min(m + 1, u.shape[-1]), dim=-1)
    tied = (vals[..., 1:] == vals[..., :-1]).any(-1)
    idx = idx[..., :m]
    if tied.any():  # the rare rows: a stable sort keeps the lower index first
        idx[tied] = torch.sort(u[tied], dim=-1, descending=True, stable=True).indices[..., :m]
    return idx


def trial_generator(seed: int, device) -> torch.Generator:
    """A torch generator whose stream is independent for each seed (0 included)."""
    state = np.random.SeedSequence(seed).generate_state(1, dtype=np.uint64)[0]
    return torch.Generator(device=device).manual_seed(int(state & np.uint64(2**63 - 1)))


class CCEALearner:

    @staticmethod
    def memory_bytes(cfg) -> int:
        """A lower bound of the tensors a job of ``cfg`` (a Config) holds at once: the
        2k members of every population with their mutations, and for each of the 2k
        teams the rover-rover and rover-POI offsets and distances and the sensors."""
        R, N, k, P = cfg.trials, cfg.domain.n_rovers, cfg.learner.population_size, cfg.domain.n_pois
        W = cfg.learner.hidden * 11 + 2  # 8 -> H -> 2 weights and biases
        return 4 * R * (3 * N * 2 * k * W + 2 * k * (4 * N * N + 8 * N * P + 16 * N))

    @staticmethod
    def check_config(cfg) -> None:
        """``learner.engine=fused`` where the kernel cannot run is refused before compute
        (the compiler itself is found only when the learner is built)."""
        why = static_reason(cfg) if cfg.learner.engine == "fused" else None
        if why:
            raise ConfigError("learner.engine", f"learner.engine=fused cannot run with {why}; use auto or eager")

    def __init__(self, cfg, domain, reward, seeds: list[int], device: str = "cpu", approximator=None):
        self.cfg, self.domain, self.reward = cfg, domain, reward
        self.approximator = approximator
        # private approximators live per member or population (copied, gathered, selected
        # with them); a joint model (the learned difference) is one per trial
        self.members = approximator if getattr(approximator, "private", True) else None
        self.device, self.dtype = torch.device(device), domain.dtype
        self.gens = [trial_generator(s, self.device) for s in seeds]
        R, N, k = len(seeds), domain.n_agents, cfg.population_size
        self.policy = MLPShape(domain.obs_dim, cfg.hidden, domain.act_dim)
        self.pois = domain.draw_pois(self.gens)
        self.pop = self._normal(N, k, self.policy.n_params) * cfg.init_std
        if self.members is not None:
            self.members.init(self.gens, N, k)
        self.champion = self.pop[:, :, 0].clone()  # [R, N, n_params]
        self.generation = 0
        # episodes and selection in C where supported; the eager torch code is the reference
        self.fused, self.engine = fused_or_reason(self, cfg.engine)
        # with the kernel, torch.rand's numbers drawn in C (the same numbers and states)
        self._rand = None
        if self.fused is not None and self.dtype == torch.float32:
            self._rand = rand_fn()

    @property
    def budget(self) -> int:
        return self.cfg.generations

    @property
    def steps_done(self) -> int:
        """The generations run so far: what a checkpoint's step counts."""
        return self.generation

    @property
    def rewarded_steps(self) -> int:
        """The episode steps whose rewards the members are scored by in the whole budget."""
        return self.cfg.generations * self.domain.cfg.steps

    # -- per-trial random draws (each trial its own stream) -----------------------
    def _uniform(self, *shape) -> torch.Tensor:
        if self._rand is not None:
            return torch.stack([self._rand(g, *shape) for g in self.gens])
        return torch.stack([torch.rand(*shape, generator=g, device=self.device, dtype=self.dtype) for g in self.gens])

    def _normal(self, *shape) -> torch.Tensor:
        return torch.stack([torch.randn(*shape, generator=g, device=self.device, dtype=self.dtype) for g in self.gens])

    # -- the evolutionary operators -----------------------------------------------
    def mutate(self, parents: torch.Tensor) -> torch.Tensor:
        """Copies of ``parents [R, N, k, P]`` with N(0, std) added to ``mutation_count``
        distinct random weights of each."""
        m = self.cfg.mutation_count
        children = parents.clone()
        if m == 0:
            return children
        R, N, k, P = parents.shape
        u = self._uniform(N, k, P)
        idx = self.fused.top_m(u, m) if self.fused is not None else top_m(u, m)
        noise = self._normal(N, k, m) * self.cfg.mutation_std
        return children.scatter_add_(-1, idx, noise)

    def select(self, fitness: torch.Tensor) -> torch.Tensor:
        """Epsilon-greedy survival: indices ``[R, N, k]`` of the kept members of 2k.

        Each pick takes the best remaining member with probability 1 - epsilon,
        else a uniformly random remaining one.
        """
        k = self.cfg.population_size
        R, N, two_k = fitness.shape
        greedy = self._uniform(N, k) >= self.cfg.epsilon
        random_keys = self._uniform(N, k, two_k)
        if self.fused is not None:
            return self.fused.select(fitness, greedy, random_keys)
        taken = torch.zeros_like(fitness, dtype=torch.bool)
        picks = []
        for slot in range(k):
            best = fitness.masked_fill(taken, float("-inf")).argmax(-1)
            rand = random_keys[:, :, slot].masked_fill(taken, -1.0).argmax(-1)
            pick = torch.where(greedy[:, :, slot], best, rand)
            taken.scatter_(-1, pick.unsqueeze(-1), True)
            picks.append(pick)
        return torch.stack(picks, dim=-1)

    # -- episodes -------------------------------------------------------------------
    def act(self, team, states: torch.Tensor) -> torch.Tensor:
        """Policy outputs, tanh scaled to the move limit: ``[R, B, N, 2]``.

        ``team``: the team's networks in compute layout (``nets.to_layers``)."""
        return layers_forward(team, states, out_tanh=True) * self.domain.cfg.move_limit

    def step(self, team, pos: torch.Tensor, states: torch.Tensor, train: bool, last: bool):
        """One step of every team: move, evaluate, reward, sense.

        Returns the new positions, the sensors there (``states`` unchanged on the
        ``last`` step), G_t ``[R, B]`` and the rewards (None unless ``train``)."""
        dom = self.domain
        action = self.act(team, states)
        if train and self.cfg.action_noise > 0:  # exploration: G_hat sees what other actions do
            action = action + self._normal(*action.shape[1:]) * self.cfg.action_noise
        new_pos = dom.move(pos, action)
        poi_pairs = dom.poi_pairs(new_pos, self.pois)  # shared by G_t and the next sensors
        outcome = dom.evaluate(new_pos, self.pois, actions=new_pos - pos, states=states, poi_pairs=poi_pairs)
        self._outcome = outcome
        r = self.reward(outcome) if train else None
        if not last:
            states = dom.observe(new_pos, self.pois, poi_pairs)
        return new_pos, states, outcome.G, r

    def episode(self, team_params: torch.Tensor, train: bool, measure: bool = False):
        """Run every team ``[R, B, N, P]`` for one episode from fresh starts.

        Returns (fitness ``[R, B, N]`` or None, team G ``[R, B]``, extras).
        """
        dom, B = self.domain, team_params.shape[1]
        team = to_layers(self.policy, team_params)
        pos = dom.draw_starts(self.gens, B)
        fitness = torch.zeros(pos.shape[:-1], device=self.device, dtype=self.dtype) if train else None
        G_sum = torch.zeros(pos.shape[:-2], device=self.device, dtype=self.dtype)
        trajectory, d_err, d_sign = [], [], []
        states = dom.observe(pos, self.pois)
        critic = train and hasattr(self.reward, "finish")  # an episode-level reward (the fitness critic)
        episodic = train and getattr(self.reward, "episodic", False)  # scored on the whole episode (D++)
        for t in range(dom.cfg.steps):
            last = t + 1 == dom.cfg.steps
            pos, states, G_t, r = self.step(team, pos, states, train, last)
            G_sum += G_t
            if dom.cfg.aggregate == "max" or episodic:
                trajectory.append(pos)
            if train:
                fitness += r
                if measure and self.approximator is not None and not critic:
                    d = dom.difference(self._outcome)
                    d_err.append((r - d).abs().mean((-1, -2)))
                    d_sign.append((torch.sign(r) == torch.sign(d)).to(r.dtype).mean((-1, -2)))
        if critic and dom.cfg.aggregate != "max":
            fitness = self.reward.finish(G_sum / dom.cfg.steps)  # the mean G_t: G_t's scale
        extras = {}
        if d_err:
            extras["D_hat_error"] = torch.stack(d_err).mean(0)
            if self.members is None:  # a joint model: does its D point D's way
                extras["D_hat_sign_agreement"] = torch.stack(d_sign).mean(0)
        if dom.cfg.aggregate == "max":
            traj = torch.stack(trajectory, dim=2)  # [R, B, T, N, 2]
            G_team = dom.episode_global(traj, self.pois)
            if critic:
                fitness = self.reward.finish(G_team)
            elif train and self.approximator is None:
                fitness = self.reward.episode(dom, traj, self.pois).expand_as(fitness).clone()
            return fitness, G_team, extras
        if episodic:
            fitness = self.reward.episode(dom, torch.stack(trajectory, dim=2), self.pois)
        return fitness, G_sum, extras

    def candidates(self, measure: bool = False):
        """Steps 1-3 of a generation: the 2k members of every population, their teams
        ``perm [R, N, 2k]`` (team b <- member perm[..., b]) and one episode of each team.
        Returns pop2 ``[R, N, 2k, P]``, perm, fitness ``[R, N, 2k]``, team fitness
        ``[R, B, N]``, team G ``[R, B]`` and the extra metrics."""
        R, N, k, P = self.pop.shape
        pop2 = torch.cat([self.pop, self.mutate(self.pop)], dim=2)  # [R, N, 2k, P]
        if self.members is not None:  # successor j + k starts from parent j's network
            self.members.extend(torch.arange(k, device=self.device).expand(R, N, k))
        perm = torch.argsort(self._uniform(N, 2 * k), dim=-1)  # team b <- member perm[..., b]
        members = perm.permute(0, 2, 1)  # [R, B, N]
        team_params = take_rows(pop2, perm).permute(0, 2, 1, 3)
        if self.members is not None:
            self.members.gather(members)
        team_fitness, G_team, extras = self.episode(team_params, train=True, measure=measure)
        if self.members is not None:
            self.members.scatter(members)
        fitness = torch.empty(R, N, 2 * k, device=self.device, dtype=self.dtype)
        fitness.scatter_(2, perm, team_fitness.permute(0, 2, 1))
        return pop2, perm, fitness, team_fitness, G_team, extras

    def team_G(self, pop2: torch.Tensor, perm: torch.Tensor) -> torch.Tensor:
        """G of one evaluation episode (no reward, no learning) of teams ``perm`` of
        ``pop2``, ``[R, B]``."""
        if self.fused is not None:
            return self.fused.team_G(pop2, perm)
        _, G, _ = self.episode(take_rows(pop2, perm).permute(0, 2, 1, 3), train=False)
        return G

    def generation_step(self, measure: bool = False) -> dict[str, torch.Tensor]:
        """One generation (steps 1-4); its metrics per trial and ``self.last``."""
        if self.fused is not None:  # the same generation, its bookkeeping in C too
            return self.fused.generation_step(measure)
        pop2, perm, fitness, team_fitness, G_team, extras = self.candidates(measure)
        keep = self.select(fitness)
        self.pop = take_rows(pop2, keep)
        if self.members is not None:
            self.members.select(keep)
        self.last = {"perm": perm, "fitness": fitness, "team_fitness": team_fitness, "G_team": G_team, "keep": keep}
        best = fitness.argmax(-1)  # [R, N]
        self.champion = take_rows(pop2, best.unsqueeze(-1)).squeeze(2)
        self.generation += 1
        metrics = {"G_best_team": G_team.max(-1).values, "fitness_mean": fitness.mean((1, 2))}
        metrics.update(extras)
        return metrics

    def evaluate_champion(self) -> torch.Tensor:
        """G of the team of each population's fittest member on a fresh episode, ``[R]``."""
        if self.fused is not None:
            return self.fused.evaluate(self.champion)
        _, G, _ = self.episode(self.champion.unsqueeze(1), train=False)
        return G[:, 0]

    def run(self, generations: int, log_every: int, on_log: Callable[[int, dict], None], progress=None,
            on_checkpoint: Callable[[int, dict], None] | None = None):
        """Evolve until ``generations``; log every ``log_every`` generations.

        Metrics (per trial): ``G`` (the champion team's G on a fresh episode),
        ``G_best_team`` (the best of this generation's 2k teams), ``fitness_mean``,
        and for D_hat ``approx_mse`` (squared error of G_hat before each update,
        pooled over the trials: the same value for each) and ``D_hat_error`` (mean
        |D_hat_i,t - D_i,t| over the generation's steps).
        """
        done = 0
        while self.generation < generations:
            log_now = (self.generation + 1) % log_every == 0 or self.generation + 1 == generations
            metrics = self.generation_step(measure=log_now)
            done += 1
            if log_now:
                metrics["G"] = self.evaluate_champion()
                if self.members is not None:
                    metrics["approx_mse"] = torch.full((len(self.gens),), self.members.take_mse())
                elif self.approximator is not None:  # a joint model's held-out fit, per trial
                    metrics.update(self.approximator.fit_metrics())
                on_log(self.generation, {k: v.detach().cpu().double().numpy() for k, v in metrics.items()})
                if progress is not None:
                    progress.update(done)
                done = 0
            every = self.cfg.checkpoint_every
            if on_checkpoint is not None and every and self.generation % every == 0 and self.generation < generations:
                on_checkpoint(self.generation, self.state_dict())

    def state_dict(self) -> dict[str, np.ndarray]:
        state = {
            "policy/champion": self.champion.detach().cpu().numpy(),
            "policy/population": self.pop.detach().cpu().numpy(),
            "domain/poi_pos": self.pois[0].detach().cpu().numpy(),
            "domain/poi_val": self.pois[1].detach().cpu().numpy(),
            "learner/generation": np.array(self.generation),
        }
        return state

    def full_state(self) -> dict[str, np.ndarray]:
        """Everything a restarted job needs to continue exactly: populations, champion,
        POIs, the generation and every trial's RNG state (approximators save their own)."""
        return {**self.state_dict(), "learner/rng_states": np.stack([g.get_state().numpy() for g in self.gens])}

    def load_full_state(self, state: dict[str, np.ndarray]) -> None:
        """Continue from ``full_state()`` of a learner of the same config; a state of
        another shape is refused (the fused kernel would read it out of bounds)."""
        for key, mine in self.full_state().items():
            if key not in state:
                raise ValueError(f"learner state is missing {key!r}")
            if np.shape(state[key]) != np.shape(mine):
                raise ValueError(f"learner state {key!r} has shape {np.shape(state[key])}, this learner's is "
                                 f"{np.shape(mine)} (a state of another config?)")
        put = lambda a: torch.as_tensor(a, device=self.device, dtype=self.dtype)  # noqa: E731
        self.pop = put(state["policy/population"])
        self.champion = put(state["policy/champion"])
        self.pois = (put(state["domain/poi_pos"]), put(state["domain/poi_val"]))
        self.generation = int(state["learner/generation"])
        for g, st in zip(self.gens, state["learner/rng_states"]):
            g.set_state(torch.as_tensor(st, dtype=torch.uint8))

    def policy_spec(self) -> dict:
        """How to run ``policy/champion`` outside this package (for export/deploy)."""
        c = self.domain.cfg
        return rover_core.policy_spec(self.policy.hidden, c.move_limit, c.move_clip, c.delta_min,
                                      c.sensor_radius, c.world_size)
