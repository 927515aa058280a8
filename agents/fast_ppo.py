"""The fast trainer: a compact PPO in torch that steps the batched env directly.

``TrainConfig(framework="fast", algo="ppo", method="actor", layout="shared")`` (recipe
``ppo-fast-paper2022``). One :class:`~uav_attitude_env.batched.BatchedCoopAttitude` of
``n_envs`` environments is stepped with ``(B, N, A)`` arrays; its ``B·N`` follower rows
are the rows of one shared-parameter network (no ``VecEnv``, no Python loop over envs or
agents). Rollouts of ``n_steps`` control steps, GAE(λ) with the value of the final
observation bootstrapped at time-limit ends (not at divergence), then ``n_epochs`` passes
of clipped-surrogate minibatch updates (Schulman et al. 2017; the loss as in SB3's PPO:
separate actor and critic MLPs, state-independent log-std, per-minibatch advantage
normalisation, unclipped value loss, gradient-norm clipping, Adam with ε = 1e-5).

``method="residual"`` (recipe ``ppo-fast-residual-paper2022``): the rows are
:class:`_ResidualRows`, the expert plus a learned residual as in
:mod:`~uav_attitude_env.agents.methods.residual_vec` (``residual_scale``,
``residual_gate``, ``residual_penalty``); the agent is saved as an ordinary residual agent
(no ``trainer`` field), which ``load_policy`` turns into a
:class:`~uav_attitude_env.agents.methods.residual.ResidualPolicy`.

Options beyond SB3's PPO (``TrainConfig.fast``, :data:`FAST_OPTIONS`):

* ``action_history = k``: the input is the observation followed by the follower's own last
  k actions (zeros at the start of an episode); the saved agent keeps the same history
  (:mod:`~uav_attitude_env.agents.fast_policy`).
* ``action_rate_penalty = w``: reward ``r_t − w·dt·‖a_t − a_{t−1}‖²`` (normalised
  actions, ``a_{−1} = 0``), Markov when ``action_history ≥ 1``.
* ``caps_temporal = λ_T``, ``caps_spatial = λ_S``, ``caps_sigma = σ``: the CAPS
  regularisers (Mysore et al., ICRA 2021) added to the loss, ``λ_T ‖μ(s_t) − μ(s_{t+1})‖``
  over consecutive steps of one episode and ``λ_S ‖μ(s) − μ(s̃)‖``, ``s̃ ~ N(s, σ²)`` in
  the network's (normalised) input units; μ is the actor's mean action.
* ``reward_scale = c``: the learner sees ``c·r`` (value targets of order one; the
  returns logged in ``progress.csv`` are the env's own).
* ``stagger`` (default on): spread the B episodes over the episode length before the
  first rollout (:func:`~uav_attitude_env.agents.fast_rows._stagger`), so each rollout mixes transient and steady state.
* ``torch_threads``: intra-op threads (1 measured fastest on the loaded 2-core machine).
* ``policy = "graph"``: the graph-aware actor and critic of
  :mod:`~uav_attitude_env.agents.graph_policy` (per-link encoder of width ``link_width``,
  weighted mean pooling, the head ``net_arch``) instead of MLPs; it normalises its own
  feature groups (``normalize_obs`` selects that), and takes no action history or CAPS.
* ``mix = [{overrides}, ...]``: train on several scenarios at once, one batched env of
  ``n_envs`` environments per entry, each entry's overrides applied over
  ``scenario_overrides`` (e.g. graph families and sizes, ``{"family": "star",
  "num_followers": 6}``); their rows are stacked into one batch. The entries must share
  the observation width, the action size and the control step.

Observation normalisation (``normalize_obs``) keeps running mean and variance over every
row seen (VecNormalize's update and formula), frozen during each update and saved with the
agent. Model selection (``select_every``) scores the exported agent on training seeds
(:func:`~uav_attitude_env.agents.runs.selection_round`); training runs inside
``training_context()`` and refuses seeds that are suite test seeds. ``timesteps`` counts
slot steps as SB3 does (one control step of N followers counts N times).
"""

from __future__ import annotations

import csv
import math
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from uav_attitude_env.agents.config import TrainConfig, description_of, write_config
from uav_attitude_env.agents.fast_policy import FAST_TRAINER, MAX_ACTION_HISTORY, history_input
from uav_attitude_env.agents.fast_rows import _ResidualRows, _Rows
from uav_attitude_env.agents.saved import make_mlp_actor, save_agent
from uav_attitude_env.agents.saved.common import RunningNorm

__all__ = ["FAST_OPTIONS", "FAST_ALGO_KWARGS", "FAST_DEFAULTS", "FastOptions", "FastRun",
           "run_fast", "Checkpoints", "check_fast_config", "train_fast", "RunningNorm"]

#: ``TrainConfig.algo_kwargs`` the fast PPO reads (SB3's names and meanings)
FAST_ALGO_KWARGS = {"n_steps", "batch_size", "n_epochs", "gamma", "learning_rate",
                    "gae_lambda", "clip_range", "ent_coef", "vf_coef", "max_grad_norm",
                    "target_kl", "normalize_advantage"}
#: the defaults of those (SB3's PPO defaults, except a larger minibatch for 2 cores)
FAST_DEFAULTS: dict[str, Any] = {"n_steps": 64, "batch_size": 4096, "n_epochs": 5,
                                 "gamma": 0.99, "learning_rate": 3e-4, "gae_lambda": 0.95,
                                 "clip_range": 0.2, "ent_coef": 0.0, "vf_coef": 0.5,
                                 "max_grad_norm": 0.5, "target_kl": None,
                                 "normalize_advantage": True}
#: ``TrainConfig.fast`` keys: ``(kind, lo, hi, default)``
FAST_OPTIONS: dict[str, tuple[str, float, float, Any]] = {
    "action_history": ("int", 0, MAX_ACTION_HISTORY, 0),
    "action_rate_penalty": ("real", 0.0, 1e6, 0.0),
    "reward_scale": ("real", 1e-6, 1e6, 1.0),
    "caps_temporal": ("real", 0.0, 1e6, 0.0),
    "caps_spatial": ("real", 0.0, 1e6, 0.0),
    "caps_sigma": ("real", 0.0, 1e3, 0.05),
    "stagger": ("bool", 0, 1, True),
    "torch_threads": ("int", 1, 64, 1),
    "policy": ("choice", 0, 0, "mlp"),
    "link_width": ("int", 1, 4096, 32),
    "mix": ("list", 0, 64, ()),
}
#: the actors of ``fast.policy``
FAST_POLICIES = ("mlp", "graph")
#: ``TrainConfig.method`` values the fast trainer takes, with layout ``shared``
#: (residual: :class:`_ResidualRows`)
FAST_METHODS = ("actor", "residual")


@dataclass(frozen=True)
class FastOptions:
    """The validated ``TrainConfig.fast`` settings (module docstring)."""

    action_history: int = 0
    action_rate_penalty: float = 0.0
    reward_scale: float = 1.0
    caps_temporal: float = 0.0
    caps_spatial: float = 0.0
    caps_sigma: float = 0.05
    stagger: bool = True
    torch_threads: int = 1
    policy: str = "mlp"
    link_width: int = 32
    mix: tuple = ()

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FastOptions:
        """Validate ``d`` (``ValueError`` naming ``fast.<key>``)."""
        if not isinstance(d, dict):
            raise ValueError(f"fast: must be a JSON object, got {d!r}")
        unknown = sorted(set(d) - set(FAST_OPTIONS))
        if unknown:
            raise ValueError(f"fast: unknown key(s) {unknown}; valid are {sorted(FAST_OPTIONS)}")
        out = {}
        for key, (kind, lo, hi, default) in FAST_OPTIONS.items():
            v = d.get(key, default)
            if kind == "bool":
                if not isinstance(v, bool):
                    raise ValueError(f"fast.{key}: must be true or false, got {v!r}")
                out[key] = v
                continue
            if kind == "choice":
                if v not in FAST_POLICIES:
                    raise ValueError(f"fast.{key}: must be one of {list(FAST_POLICIES)}, got {v!r}")
                out[key] = v
                continue
            if kind == "list":
                if (not isinstance(v, (list, tuple)) or len(v) > hi
                        or not all(isinstance(e, dict) for e in v)):
                    raise ValueError(f"fast.{key}: must be a list of at most {hi:g} objects "
                                     f"(scenario overrides), got {v!r}")
                out[key] = tuple(dict(e) for e in v)
                continue
            ok = not isinstance(v, bool) and (isinstance(v, int) if kind == "int" else
                                              isinstance(v, (int, float)) and math.isfinite(v))
            if not ok or not lo <= v <= hi:
                raise ValueError(f"fast.{key}: must be {'an integer' if kind == 'int' else 'a number'}"
                                 f" in [{lo:g}, {hi:g}], got {v!r}")
            out[key] = v
        opts = cls(**out)
        if opts.policy == "graph" and (opts.action_history or opts.caps_temporal
                                       or opts.caps_spatial):
            raise ValueError("fast.policy: 'graph' takes no action_history or CAPS terms")
        return opts


def check_fast_config(cfg: TrainConfig) -> None:
    """What the fast trainer supports (called from ``TrainConfig``): PPO with a shared
    policy, its own options, SB3's PPO names in ``algo_kwargs``; no SB3 wrappers."""
    if cfg.framework != "fast":
        raise ValueError("fast: options only used with framework 'fast'")
    if cfg.algo != "ppo" or cfg.method not in FAST_METHODS or cfg.layout != "shared":
        raise ValueError(f"framework 'fast': supports algo 'ppo' with method "
                         f"{' or '.join(map(repr, FAST_METHODS))} and layout 'shared', got "
                         f"{cfg.algo!r}/{cfg.method!r}/{cfg.layout!r}")
    for name, default in (("frame_stack", 1), ("normalize_reward", False)):
        if getattr(cfg, name) != default:
            raise ValueError(f"{name}: not supported with framework 'fast' (got "
                             f"{getattr(cfg, name)!r}; use fast.action_history for memory)")
    bad = sorted(set(cfg.algo_kwargs) - FAST_ALGO_KWARGS)
    if bad:
        raise ValueError(f"algo_kwargs: {bad} not supported with framework 'fast'; "
                         f"supported are {sorted(FAST_ALGO_KWARGS)}")
    opts = FastOptions.from_dict(cfg.fast)
    if cfg.method == "residual" and (opts.policy != "mlp" or opts.mix or opts.action_history):
        raise ValueError("fast: method 'residual' takes the MLP policy on one scenario, without "
                         "mix or action_history (the saved agent is a ResidualPolicy)")


@dataclass
class FastRun:
    """What :func:`train_fast` returns: step count, wall time, the output directory."""

    num_timesteps: int
    wall_time_s: float
    out: Path
    steps_per_s: float


class _Nets:
    """Actor and critic (MLPs of :func:`make_mlp_actor`, or graph networks of
    :func:`~uav_attitude_env.agents.graph_policy.make_graph_net`), and the log-std;
    ``mean(x)`` is the actor's raw mean, ``value(x)`` the critic's ``(R,)``."""

    def __init__(self, torch, width: int, adim: int, cfg: TrainConfig,
                 opts: FastOptions | None = None) -> None:
        act = cfg.activation or "tanh"
        self.activation = act
        self.graph = opts is not None and opts.policy == "graph"
        if self.graph:
            from uav_attitude_env.agents.graph_policy import (
                graph_spec,
                head_input_dim,
                link_features_dim,
                make_graph_net,
            )

            M, H = adim - 3, opts.link_width
            link, hin = [link_features_dim(M), H, H], head_input_dim(H)
            self.spec = graph_spec(M, link, [hin, *cfg.net_arch, adim], act, "clip")
            self.actor = make_graph_net(self.spec)
            self.critic = make_graph_net(graph_spec(M, link, [hin, *cfg.net_arch, 1], act, "none"))
            heads = ((self.actor.head, 0.01), (self.critic.head, 1.0),
                     (self.actor.link, math.sqrt(2)), (self.critic.link, math.sqrt(2)))
        else:
            self.sizes = [width, *cfg.net_arch, adim]
            self.actor = make_mlp_actor(self.sizes, act, "clip")
            self.critic = make_mlp_actor([width, *cfg.net_arch, 1], act, "clip").net
            heads = ((self.actor.net, 0.01), (self.critic, 1.0))
        ls = -0.5 if cfg.log_std_init is None else float(cfg.log_std_init)
        self.log_std = torch.nn.Parameter(torch.full((adim,), ls))
        # SB3's initialisation: orthogonal, gains √2 (hidden), 0.01 (action), 1 (value)
        for net, last in heads:
            lins = [m for m in net if isinstance(m, torch.nn.Linear)]
            for k, lin in enumerate(lins):
                torch.nn.init.orthogonal_(lin.weight, last if k == len(lins) - 1 else math.sqrt(2))
                torch.nn.init.zeros_(lin.bias)
        self.params = [*self.actor.parameters(), *self.critic.parameters(), self.log_std]

    def mean(self, x):
        return self.actor.raw(x) if self.graph else self.actor.net(x)

    def value(self, x):
        return (self.critic.raw(x) if self.graph else self.critic(x))[:, 0]


def _export(nets: _Nets, norm: RunningNorm | None, cfg: TrainConfig, opts: FastOptions,
            adim: int, out: Path, extra: dict[str, Any] | None = None) -> Path:
    if cfg.method == "residual":  # an ordinary residual agent: ResidualPolicy loads it
        desc = {**description_of(cfg), **(extra or {})}
    else:
        desc = {**description_of(cfg), "trainer": FAST_TRAINER,
                "action_history": opts.action_history, "action_dim": adim, **(extra or {})}
    if nets.graph:  # normalises its own features (the statistics are tensors of the net)
        return save_agent(out, desc, nets.spec, nets.actor.export_tensors(), None)
    tensors = {k: v for k, v in nets.actor.state_dict().items()}
    spec = {"sizes": nets.sizes, "activation": nets.activation, "output": "clip"}
    return save_agent(out, desc, spec, tensors, norm.stats() if norm is not None else None)


def train_fast(cfg: TrainConfig, progress: bool = True, overwrite: bool = False) -> FastRun:
    """Train ``cfg`` (``framework="fast"``) into ``cfg.out`` (see the module docstring).

    Writes ``config.json`` (with ``steps_per_s`` and ``wall_time_s``), the final agent
    (``agent.json`` + ``policy.pt``), ``best/`` and ``selection.csv`` with
    ``select_every``, ``progress.csv`` (one row per update: steps, wall time, mean
    training-episode return and losses) and, with ``cfg.snapshot_every``, snapshots.

    Raises:
        FileExistsError: ``cfg.out`` holds a run and not ``overwrite``.
        ValueError: a seed that is a suite test seed, or a bad config.
    """
    return run_fast(cfg, progress, overwrite, FAST_DEFAULTS, _train)


def run_fast(cfg: TrainConfig, progress: bool, overwrite: bool, defaults: dict[str, Any],
             loop) -> FastRun:
    """The session every fast trainer shares: output folder, torch threads, training
    seeds checked inside ``training_context()``, the rows (:class:`_ResidualRows` for
    method ``residual``, else one batched env per ``mix`` entry), ``config.json`` before
    and after; ``loop(cfg, opts, hp, env, out, progress, torch, selection_round)`` trains
    (``hp``: ``defaults`` updated with ``cfg.algo_kwargs``). The config is checked by the
    caller."""
    import torch
    from uav_attitude_env.agents.config import scenario_of
    from uav_attitude_env.agents.runs import (
        SELECTION_SEED0,
        check_train_seeds,
        prepare_out,
        selection_round,
    )

    from uav_attitude_env.batched import BatchedCoopAttitude
    from uav_attitude_env.scenario import make_scenario
    from uav_attitude_env.suites import training_context

    opts = FastOptions.from_dict(cfg.fast)
    hp = {**defaults, **cfg.algo_kwargs}
    prepare_out(cfg, overwrite)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    threads = torch.get_num_threads()
    torch.set_num_threads(opts.torch_threads)
    try:
        with training_context():
            n_sub = max(1, len(opts.mix))
            check_train_seeds(list(range(cfg.seed, cfg.seed + n_sub * cfg.n_envs)))
            if cfg.select_every:
                check_train_seeds(list(range(SELECTION_SEED0, SELECTION_SEED0 + cfg.select_seeds)))
            if cfg.method == "residual":
                env = _ResidualRows(BatchedCoopAttitude(scenario_of(cfg), cfg.n_envs), cfg)
            else:
                scens = ([make_scenario(cfg.scenario, **{**cfg.scenario_overrides, **m})
                          for m in opts.mix] or [scenario_of(cfg)])
                env = _Rows([BatchedCoopAttitude(sc, cfg.n_envs) for sc in scens])
            write_config(cfg, status="training", start_timesteps=0)
            run = loop(cfg, opts, hp, env, out, progress, torch, selection_round)
    finally:
        torch.set_num_threads(threads)
    shutil.rmtree(out / ".selection", ignore_errors=True)
    write_config(cfg, status="done", start_timesteps=0, num_timesteps=run.num_timesteps,
                 wall_time_s=run.wall_time_s, steps_per_s=run.steps_per_s,
                 best=str(out / "best") if (out / "best").exists() else None,
                 torch_threads=opts.torch_threads)
    return run


class Checkpoints:
    """Snapshots (``cfg.snapshot_every``) and model-selection rounds (``cfg.select_every``)
    after an update, and the last update always; both fast trainers' schedule.
    ``export(folder)`` writes the current agent there."""

    def __init__(self, cfg: TrainConfig, out: Path, selection_round) -> None:
        self.cfg, self.out, self._round = cfg, out, selection_round
        self.best = None
        self.next_snap, self.next_sel = cfg.snapshot_every, cfg.select_every

    def __call__(self, export, steps: int, wall: float, cpu: float, last: bool) -> None:
        from uav_attitude_env.agents.runs import record_snapshot, snapshot_dir

        every = self.cfg.snapshot_every
        if every and (steps >= self.next_snap or last):
            export(snapshot_dir(self.out, steps))
            record_snapshot(self.out, steps, wall, cpu)
            self.next_snap = (steps // every + 1) * every
        every = self.cfg.select_every
        if every and (steps >= self.next_sel or last):
            export(self.out / ".selection")
            _, self.best, _ = self._round(self.cfg, self.out / ".selection", steps, wall,
                                          self.best)
            self.next_sel = (steps // every + 1) * every


def _train(cfg, opts, hp, env, out, progress, torch, selection_round) -> FastRun:
    B, R, D, A = env.num_envs, env.R, env.D, env.A
    k = opts.action_history
    W = D + k * A
    T = int(hp["n_steps"])
    gamma, lam = float(hp["gamma"]), float(hp["gae_lambda"])
    dt = env.dt
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    nets = _Nets(torch, W, A, cfg, opts)
    lr0 = float(hp["learning_rate"])
    optim = torch.optim.Adam(nets.params, lr=lr0, eps=1e-5)
    norm = RunningNorm(W, cfg.norm_clip) if cfg.normalize_obs and not nets.graph else None
    gnorm = None
    if nets.graph and cfg.normalize_obs:
        from uav_attitude_env.agents.graph_policy import GraphNorm

        gnorm = GraphNorm(A - 3)

    def prep(x64: np.ndarray) -> np.ndarray:
        return norm(x64) if norm is not None else x64.astype(np.float32)

    obs = env.reset(cfg.seed)
    if opts.stagger:
        obs = env.stagger(obs)
    if gnorm is not None:  # the first rollout sees the statistics of the first states
        gnorm.update(obs)
        gnorm.load_into(nets.actor, nets.critic)
    hist = np.zeros((R, k * A))
    prev_a = np.zeros((R, A))
    x_buf = np.empty((T, R, W), np.float32)
    a_buf = np.empty((T, R, A), np.float32)
    logp_buf = np.empty((T, R), np.float32)
    v_buf = np.empty((T + 1, R), np.float32)
    r_buf = np.empty((T, R), np.float32)
    d_buf = np.empty((T, R), bool)  # the episode ended after step t (no bootstrap through)
    ep_ret, ep_returns = np.zeros(B), []
    per_iter = T * R
    iters = max(1, -(-cfg.timesteps // per_iter))
    steps, t0, c0 = 0, time.time(), time.process_time()
    checkpoint = Checkpoints(cfg, out, selection_round)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=iters * per_iter, unit="step", desc="ppo/fast", dynamic_ncols=True)
    log = open(out / "progress.csv", "w", newline="")
    logw = csv.writer(log)
    logw.writerow(["timesteps", "wall_s", "ep_return_mean", "pg_loss", "v_loss", "caps_t",
                   "caps_s", "approx_kl", "std"])
    try:
        for it in range(iters):
            if cfg.lr_schedule == "linear":
                for g in optim.param_groups:
                    g["lr"] = lr0 * (1.0 - it / iters)
            # ---------------------------------------------------------- rollout
            for t in range(T):
                raw = history_input(obs, hist) if k else obs.astype(np.float64)
                if norm is not None:
                    norm.update(raw)
                if gnorm is not None:
                    gnorm.update(raw)
                x = prep(raw)
                xt = torch.from_numpy(x)
                with torch.no_grad():
                    mu = nets.mean(xt)
                    v = nets.value(xt)
                    std = nets.log_std.exp()
                    a = mu + std * torch.randn(mu.shape, generator=gen)
                    logp = (-((a - mu) ** 2) / (2 * std**2) - nets.log_std
                            - 0.5 * math.log(2 * math.pi)).sum(-1)
                a_np = a.numpy()
                a_exec = np.clip(a_np.astype(np.float64), -1.0, 1.0)
                nobs, env_rew, done, tl, final, env_ret, env_done = env.step(a_exec)
                rew = env_rew * opts.reward_scale
                if opts.action_rate_penalty:
                    rate = ((a_exec - prev_a) ** 2).sum(-1)
                    rew -= opts.reward_scale * opts.action_rate_penalty * dt * rate
                x_buf[t], a_buf[t], logp_buf[t], v_buf[t] = x, a_np, logp.numpy(), v.numpy()
                if k:
                    hist = np.concatenate([hist[:, A:], a_exec], axis=1)
                prev_a = a_exec
                ep_ret += env_ret
                if env_done.any():
                    if tl.any():  # bootstrap time-limit ends with V(final observation)
                        fin = final[tl].astype(np.float64)
                        if k:
                            fin = history_input(fin, hist[tl])
                        with torch.no_grad():
                            vf = nets.value(torch.from_numpy(prep(fin))).numpy()
                        rew[tl] += gamma * vf
                    for b in np.flatnonzero(env_done):
                        ep_returns.append(float(ep_ret[b]))
                    ep_ret[env_done] = 0.0
                    hist[done] = 0.0
                    prev_a[done] = 0.0
                r_buf[t], d_buf[t] = rew, done
                obs = nobs
            raw = history_input(obs, hist) if k else obs.astype(np.float64)
            with torch.no_grad():
                v_buf[T] = nets.value(torch.from_numpy(prep(raw))).numpy()
            # ---------------------------------------------------------- GAE
            adv = np.empty((T, R), np.float32)
            last = np.zeros(R, np.float32)
            for t in reversed(range(T)):
                nonterm = 1.0 - d_buf[t]
                delta = r_buf[t] + gamma * v_buf[t + 1] * nonterm - v_buf[t]
                last = delta + gamma * lam * nonterm * last
                adv[t] = last
            ret = adv + v_buf[:T]
            stats = _update(torch, nets, optim, hp, opts, x_buf, a_buf, logp_buf, adv, ret,
                            d_buf, gen)
            if gnorm is not None:  # the next rollout and its update see the new statistics
                gnorm.load_into(nets.actor, nets.critic)
            steps += per_iter
            wall = time.time() - t0
            recent = ep_returns[-B:]
            logw.writerow([steps, round(wall, 2), np.mean(recent) if recent else "",
                           *[f"{s:.6g}" for s in stats],
                           f"{float(nets.log_std.detach().exp().mean()):.4g}"])
            log.flush()
            if bar is not None:
                bar.update(per_iter)
            checkpoint(lambda d, s=steps: _export(nets, norm, cfg, opts, A, d, {"num_timesteps": s}),
                       steps, wall, time.process_time() - c0, it == iters - 1)
    finally:
        log.close()
        if bar is not None:
            bar.close()
    wall = time.time() - t0
    _export(nets, norm, cfg, opts, A, out, {"num_timesteps": steps})
    return FastRun(steps, wall, out, steps / wall if wall > 0 else float("nan"))




def _update(torch, nets, optim, hp, opts, x_buf, a_buf, logp_buf, adv, ret, d_buf, gen):
    """``n_epochs`` passes of minibatch PPO (+ CAPS) over one rollout; mean losses."""
    T, R, W = x_buf.shape
    n = T * R
    X = torch.from_numpy(x_buf.reshape(n, W))
    Acts = torch.from_numpy(a_buf.reshape(n, -1))
    LP = torch.from_numpy(logp_buf.reshape(n))
    ADV = torch.from_numpy(adv.reshape(n))
    RET = torch.from_numpy(ret.reshape(n))
    # CAPS temporal pairs: sample i = t·R + r and its successor i + R in the same episode
    has_next = torch.from_numpy(np.concatenate(
        [~d_buf[:-1], np.zeros((1, R), bool)]).reshape(n))
    mb = min(int(hp["batch_size"]), n)
    clip = float(hp["clip_range"])
    caps = opts.caps_temporal > 0 or opts.caps_spatial > 0
    sums = np.zeros(5)
    count = 0
    for _ in range(int(hp["n_epochs"])):
        perm = torch.randperm(n, generator=gen)
        kl_epoch = []
        for s in range(0, n - mb + 1, mb):
            idx = perm[s:s + mb]
            x = X[idx]
            mu = nets.mean(x)
            std = nets.log_std.exp()
            logp = (-((Acts[idx] - mu) ** 2) / (2 * std**2) - nets.log_std
                    - 0.5 * math.log(2 * math.pi)).sum(-1)
            adv_b = ADV[idx]
            if hp["normalize_advantage"] and len(idx) > 1:
                adv_b = (adv_b - adv_b.mean()) / (adv_b.std() + 1e-8)
            log_ratio = logp - LP[idx]
            ratio = log_ratio.exp()
            pg = -torch.min(adv_b * ratio, adv_b * ratio.clamp(1 - clip, 1 + clip)).mean()
            v = nets.value(x)
            vl = ((RET[idx] - v) ** 2).mean()
            entropy = (nets.log_std + 0.5 * math.log(2 * math.pi * math.e)).sum()
            loss = pg + float(hp["vf_coef"]) * vl - float(hp["ent_coef"]) * entropy
            lt = ls = torch.zeros(())
            if caps:
                if opts.caps_temporal > 0:
                    sel = idx[has_next[idx]]
                    if len(sel):
                        lt = (nets.mean(X[sel + R]) - nets.mean(X[sel])).norm(dim=-1).mean()
                        loss = loss + opts.caps_temporal * lt
                if opts.caps_spatial > 0:
                    xs = x + opts.caps_sigma * torch.randn(x.shape, generator=gen)
                    ls = (nets.mean(xs) - mu).norm(dim=-1).mean()
                    loss = loss + opts.caps_spatial * ls
            optim.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(nets.params, float(hp["max_grad_norm"]))
            optim.step()
            with torch.no_grad():
                kl = float(((ratio - 1) - log_ratio).mean())
            kl_epoch.append(kl)
            sums += [pg.item(), vl.item(), lt.item(), ls.item(), kl]
            count += 1
        if hp["target_kl"] is not None and np.mean(kl_epoch) > 1.5 * float(hp["target_kl"]):
            break
    return sums / max(count, 1)
