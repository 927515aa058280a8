"""The fast off-policy trainer: a compact SAC in torch that steps the batched env directly.

``TrainConfig(framework="fast", algo="sac", method="actor", layout="shared")`` (recipe
``sac-fast-paper2022``), in the style of "Learning to Fly in Seconds" (Eschmann, Albani and
Loianno, RA-L 2024: small networks, an off-policy learner, many parallel environments). The
rows are the :class:`~uav_attitude_env.agents.fast_rows._Rows` of the fast PPO trainer
(:mod:`~uav_attitude_env.agents.fast_ppo`): ``n_envs`` environments of one
:class:`~uav_attitude_env.batched.BatchedCoopAttitude` (or of several, ``fast.mix``), whose
``R = B·N`` follower rows act through one shared-parameter network. Each call of the env adds
``R`` transitions to a preallocated numpy replay buffer; every ``train_freq`` calls,
``gradient_steps`` SAC updates on minibatches of ``batch_size`` rows drawn uniformly from it.

SAC is SB3's (Haarnoja et al. 2018, with SB3's defaults and names): a tanh-squashed Gaussian
actor (the MLP ``net_arch`` → mean, a separate linear head → log-std clamped to [−20, 2]),
twin Q critics on ``[observation, action]`` with Polyak-averaged targets (``tau``, every
``target_update_interval`` gradient steps), the entropy coefficient learnt towards
``target_entropy`` (``ent_coef = "auto"`` or ``"auto_<init>"``; SB3's "auto" target is
−dim(A)) or fixed (a number), one Adam optimiser of rate ``learning_rate`` each for actor,
critics and coefficient, PyTorch's default initialisation. Before ``learning_starts`` slot
steps the actions are uniform in [−1, 1]³ and no update is made.

Episode ends as in fast PPO: a time-limit end (truncation) bootstraps through the final
observation (it is stored as the transition's next observation, not done), a divergence
(termination) does not. Why SAC rather than TD3 (the anchor's choice): the issue asks for a
compact SAC tested against SB3's, and a learnt entropy coefficient leaves no exploration noise
to tune per task; the deterministic action of both is the squashed mean.

Options (``TrainConfig.fast``, the keys of :data:`~uav_attitude_env.agents.fast_ppo.FAST_OPTIONS`
that apply, :data:`FAST_SAC_OPTIONS`): ``action_history``, ``action_rate_penalty``,
``reward_scale``, ``stagger``, ``torch_threads`` and ``mix``, with fast PPO's meanings; the
CAPS terms and the graph policy are refused. Observation normalisation (``normalize_obs``)
keeps running statistics over every row seen; the buffer holds raw inputs, normalised with
the current statistics when a minibatch is drawn (as SB3's replay buffer does under
``VecNormalize``), and the statistics are saved with the agent.

The agent is saved in the safe format (``agent.json`` + ``policy.pt``, ``"trainer":
"fast"``): the actor's mean path as an MLP with ``"output": "tanh"`` (a validated field of
the format, :data:`~uav_attitude_env.agents.constants.OUTPUTS`), so
:func:`~uav_attitude_env.agents.load_policy` gives a
:class:`~uav_attitude_env.agents.fast_policy.FastActorPolicy` acting with ``tanh(mean)``.
Snapshots (``snapshot_every``) and model selection on training seeds (``select_every``) are
those of fast PPO (:mod:`~uav_attitude_env.agents.runs`). ``timesteps``, ``learning_starts``
and ``buffer_size`` count slot steps (rows), as SB3 counts a shared policy's transitions.
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from uav_attitude_env.agents.config import TrainConfig, description_of
from uav_attitude_env.agents.fast_policy import FAST_TRAINER, history_input
from uav_attitude_env.agents.fast_ppo import Checkpoints, FastOptions, FastRun, run_fast
from uav_attitude_env.agents.saved import make_mlp_actor, save_agent
from uav_attitude_env.agents.saved.common import RunningNorm

__all__ = ["FAST_SAC_ALGO_KWARGS", "FAST_SAC_DEFAULTS", "FAST_SAC_OPTIONS",
           "check_fast_sac_config", "train_fast_sac"]

#: ``TrainConfig.algo_kwargs`` the fast SAC reads (SB3's SAC names and meanings)
FAST_SAC_ALGO_KWARGS = {"learning_starts", "buffer_size", "batch_size", "gamma", "tau",
                        "learning_rate", "train_freq", "gradient_steps", "ent_coef",
                        "target_entropy", "target_update_interval"}
#: their defaults (SB3's SAC defaults, but a larger minibatch and buffer for many rows)
FAST_SAC_DEFAULTS: dict[str, Any] = {"learning_starts": 10_000, "buffer_size": 1_000_000,
                                     "batch_size": 1024, "gamma": 0.99, "tau": 0.005,
                                     "learning_rate": 3e-4, "train_freq": 1,
                                     "gradient_steps": 1, "ent_coef": "auto",
                                     "target_entropy": "auto", "target_update_interval": 1}
#: the ``TrainConfig.fast`` keys fast SAC takes (the others must keep their defaults)
FAST_SAC_OPTIONS = ("action_history", "action_rate_penalty", "reward_scale", "stagger",
                    "torch_threads", "mix")
#: SB3's clamp of the actor's log-std
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


def check_fast_sac_config(cfg: TrainConfig) -> None:
    """What fast SAC supports (called from ``TrainConfig`` for ``framework="fast"``,
    ``algo="sac"``): method ``actor``, layout ``shared``, SB3's SAC names in
    ``algo_kwargs``, the options of :data:`FAST_SAC_OPTIONS`; ``ValueError`` naming the field."""
    if cfg.framework != "fast":
        raise ValueError("fast: options only used with framework 'fast'")
    if (cfg.method, cfg.layout) != ("actor", "shared"):
        raise ValueError(f"framework 'fast' with algo 'sac': supports method 'actor' and layout "
                         f"'shared', got {cfg.method!r}/{cfg.layout!r}")
    for name, default in (("frame_stack", 1), ("normalize_reward", False),
                          ("log_std_init", None), ("lr_schedule", "constant")):
        if getattr(cfg, name) != default:
            raise ValueError(f"{name}: not supported with framework 'fast' and algo 'sac' (got "
                             f"{getattr(cfg, name)!r})")
    bad = sorted(set(cfg.algo_kwargs) - FAST_SAC_ALGO_KWARGS)
    if bad:
        raise ValueError(f"algo_kwargs: {bad} not supported with framework 'fast' and algo "
                         f"'sac'; supported are {sorted(FAST_SAC_ALGO_KWARGS)}")
    hp = {**FAST_SAC_DEFAULTS, **cfg.algo_kwargs}
    for key in ("ent_coef", "target_entropy"):
        v = hp[key]
        if isinstance(v, str) and key == "target_entropy" and v != "auto":
            raise ValueError(f"algo_kwargs.{key}: must be a number or 'auto', got {v!r}")
    if isinstance(hp["ent_coef"], (int, float)) and not hp["ent_coef"] > 0:
        raise ValueError(f"algo_kwargs.ent_coef: must be > 0 or 'auto', got {hp['ent_coef']!r}")
    if isinstance(hp["ent_coef"], str) and hp["ent_coef"] != "auto" and not (
            float(hp["ent_coef"][5:]) > 0):
        raise ValueError(f"algo_kwargs.ent_coef: the initial value of {hp['ent_coef']!r} "
                         "must be > 0")
    if hp["gradient_steps"] == 0:
        raise ValueError("algo_kwargs.gradient_steps: must be >= 1, or -1 (as many as "
                         "transitions collected), got 0")
    opts = FastOptions.from_dict(cfg.fast)
    default = FastOptions()
    for key in sorted(set(vars(default)) - set(FAST_SAC_OPTIONS)):
        if getattr(opts, key) != getattr(default, key):
            raise ValueError(f"fast.{key}: not supported with algo 'sac' (it takes "
                             f"{', '.join(FAST_SAC_OPTIONS)})")


class _SACNets:
    """Actor (``actor.net`` the mean path ``W → net_arch → A`` of :func:`make_mlp_actor`,
    ``log_std`` a linear head on its last hidden layer), twin critics and their targets."""

    def __init__(self, torch, width: int, adim: int, cfg: TrainConfig) -> None:
        import copy

        nn = torch.nn
        self.activation = cfg.activation or "relu"  # SB3's SAC default
        self.sizes = [width, *cfg.net_arch, adim]
        self.actor = make_mlp_actor(self.sizes, self.activation, "tanh")
        self.log_std = nn.Linear(cfg.net_arch[-1], adim)
        act = nn.Tanh if self.activation == "tanh" else nn.ReLU

        def q_net():
            sizes = [width + adim, *cfg.net_arch, 1]
            layers: list[Any] = []
            for k in range(len(sizes) - 1):
                layers.append(nn.Linear(sizes[k], sizes[k + 1]))
                if k < len(sizes) - 2:
                    layers.append(act())
            return nn.Sequential(*layers)

        self.q1, self.q2 = q_net(), q_net()
        self.q1_targ, self.q2_targ = copy.deepcopy(self.q1), copy.deepcopy(self.q2)
        for p in (*self.q1_targ.parameters(), *self.q2_targ.parameters()):
            p.requires_grad_(False)
        self.actor_params = [*self.actor.parameters(), *self.log_std.parameters()]
        self.critic_params = [*self.q1.parameters(), *self.q2.parameters()]

    def sample(self, torch, x, gen):
        """``(a, log π(a|x))`` of the squashed Gaussian (SB3's tanh correction, ε = 1e-6)."""
        h = self.actor.net[:-1](x)
        mu = self.actor.net[-1](h)
        log_std = self.log_std(h).clamp(LOG_STD_MIN, LOG_STD_MAX)
        std = log_std.exp()
        u = mu + std * torch.randn(mu.shape, generator=gen)
        a = torch.tanh(u)
        logp = (-((u - mu) ** 2) / (2 * std**2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        logp = logp - torch.log(1.0 - a**2 + 1e-6).sum(-1)
        return a, logp

    def q(self, torch, x, a, target: bool = False):
        xa = torch.cat([x, a], dim=-1)
        n1, n2 = (self.q1_targ, self.q2_targ) if target else (self.q1, self.q2)
        return n1(xa)[:, 0], n2(xa)[:, 0]


class _Replay:
    """A ring buffer of ``size`` rows, preallocated: raw inputs (float32), actions, learner
    rewards, next raw inputs and whether the transition ended in a termination (no bootstrap)."""

    def __init__(self, size: int, width: int, adim: int) -> None:
        self.x = np.empty((size, width), np.float32)
        self.x2 = np.empty((size, width), np.float32)
        self.a = np.empty((size, adim), np.float32)
        self.r = np.empty(size, np.float32)
        self.term = np.empty(size, np.float32)
        self.size, self.pos, self.n = size, 0, 0

    def add(self, x, a, r, x2, term) -> None:
        R = len(x)  # <= size (checked in _train)
        idx = (self.pos + np.arange(R)) % self.size
        self.x[idx], self.a[idx], self.r[idx], self.x2[idx], self.term[idx] = x, a, r, x2, term
        self.pos = int((self.pos + R) % self.size)
        self.n = min(self.size, self.n + R)


def _export(nets: _SACNets, norm: RunningNorm | None, cfg: TrainConfig, opts: FastOptions,
            adim: int, out: Path, extra: dict[str, Any] | None = None) -> Path:
    """The deterministic actor ``tanh(mean)`` in the safe format (module docstring)."""
    desc = {**description_of(cfg), "trainer": FAST_TRAINER,
            "action_history": opts.action_history, "action_dim": adim, **(extra or {})}
    spec = {"sizes": nets.sizes, "activation": nets.activation, "output": "tanh"}
    return save_agent(out, desc, spec, dict(nets.actor.state_dict()),
                      norm.stats() if norm is not None else None)


def train_fast_sac(cfg: TrainConfig, progress: bool = True, overwrite: bool = False) -> FastRun:
    """Train ``cfg`` (``framework="fast"``, ``algo="sac"``) into ``cfg.out`` (module docstring).

    Writes what :func:`~uav_attitude_env.agents.fast_ppo.train_fast` writes: ``config.json``
    (with ``steps_per_s`` and ``wall_time_s``), the final agent, ``best/`` and
    ``selection.csv`` with ``select_every``, snapshots with ``snapshot_every``, and
    ``progress.csv`` (every 8,192 slot steps or so: steps, wall time, mean return of the
    training episodes that ended, critic and actor losses, entropy coefficient, mean Q).

    Raises:
        FileExistsError: ``cfg.out`` holds a run and not ``overwrite``.
        ValueError: a seed that is a suite test seed, or a bad config.
    """
    check_fast_sac_config(cfg)
    return run_fast(cfg, progress, overwrite, FAST_SAC_DEFAULTS, _train)


def _train(cfg, opts, hp, env, out, progress, torch, selection_round) -> FastRun:
    B, R, D, A = env.num_envs, env.R, env.D, env.A
    k = opts.action_history
    W = D + k * A
    gamma, tau = float(hp["gamma"]), float(hp["tau"])
    batch = int(hp["batch_size"])
    train_freq = int(hp["train_freq"])
    grad_steps = train_freq * R if int(hp["gradient_steps"]) < 0 else int(hp["gradient_steps"])
    target_every = int(hp["target_update_interval"])
    dt = env.dt
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    nets = _SACNets(torch, W, A, cfg)
    lr = float(hp["learning_rate"])
    actor_opt = torch.optim.Adam(nets.actor_params, lr=lr)
    critic_opt = torch.optim.Adam(nets.critic_params, lr=lr)
    ent = hp["ent_coef"]
    auto = isinstance(ent, str)
    init = float(ent[5:]) if auto and ent.startswith("auto_") else 1.0
    log_alpha = torch.tensor([math.log(init if auto else float(ent))], requires_grad=auto)
    alpha_opt = torch.optim.Adam([log_alpha], lr=lr) if auto else None
    target_ent = -float(A) if hp["target_entropy"] == "auto" else float(hp["target_entropy"])
    norm = RunningNorm(W, cfg.norm_clip) if cfg.normalize_obs else None

    def prep(x: np.ndarray) -> np.ndarray:
        return norm(x) if norm is not None else np.asarray(x, np.float32)

    if int(hp["buffer_size"]) < R:
        raise ValueError(f"algo_kwargs.buffer_size: {hp['buffer_size']} holds less than one "
                         f"env step of {R} rows")
    buf = _Replay(int(hp["buffer_size"]), W, A)
    obs = env.reset(cfg.seed)
    if opts.stagger:
        obs = env.stagger(obs)
    hist = np.zeros((R, k * A))
    prev_a = np.zeros((R, A))
    ep_ret, ep_returns = np.zeros(B), []
    calls = max(1, -(-cfg.timesteps // R))
    steps, n_updates, t0, c0 = 0, 0, time.time(), time.process_time()
    checkpoint = Checkpoints(cfg, out, selection_round)
    log_every = max(1, 8192 // R)
    stats = np.zeros(4)
    n_stats = 0
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=calls * R, unit="step", desc="sac/fast", dynamic_ncols=True)
    log = open(out / "progress.csv", "w", newline="")
    logw = csv.writer(log)
    logw.writerow(["timesteps", "wall_s", "ep_return_mean", "critic_loss", "actor_loss",
                   "ent_coef", "q_mean", "updates"])
    try:
        for call in range(calls):
            raw = history_input(obs, hist) if k else obs.astype(np.float64)
            if norm is not None:
                norm.update(raw)
            if steps < int(hp["learning_starts"]):
                a = rng.uniform(-1.0, 1.0, (R, A))
            else:
                with torch.no_grad():
                    a = nets.sample(torch, torch.from_numpy(prep(raw)), gen)[0].numpy()
                a = a.astype(np.float64)
            nobs, env_rew, done, tl, final, env_ret, env_done = env.step(a)
            rew = env_rew * opts.reward_scale
            if opts.action_rate_penalty:
                rew -= (opts.reward_scale * opts.action_rate_penalty * dt
                        * ((a - prev_a) ** 2).sum(-1))
            if k:
                hist = np.concatenate([hist[:, A:], a], axis=1)
            nxt = nobs.astype(np.float64)
            if tl.any():  # a time-limit end: bootstrap through the final observation
                nxt[tl] = final[tl]
            nraw = history_input(nxt, hist) if k else nxt
            buf.add(raw, a, rew, nraw, (done & ~tl).astype(np.float32))
            prev_a = a
            ep_ret += env_ret
            if env_done.any():
                ep_returns.extend(float(v) for v in ep_ret[env_done])
                ep_ret[env_done] = 0.0
                hist[done] = 0.0
                prev_a = np.where(done[:, None], 0.0, prev_a)
            obs = nobs
            steps += R
            if steps >= int(hp["learning_starts"]) and (call + 1) % train_freq == 0:
                for _ in range(grad_steps):
                    s = _update(torch, nets, buf, prep, rng, gen, batch, gamma, log_alpha,
                                actor_opt, critic_opt, alpha_opt, target_ent)
                    n_updates += 1
                    if n_updates % target_every == 0:
                        with torch.no_grad():
                            for net, targ in ((nets.q1, nets.q1_targ), (nets.q2, nets.q2_targ)):
                                for p, pt in zip(net.parameters(), targ.parameters()):
                                    pt.mul_(1.0 - tau).add_(p, alpha=tau)
                    stats += s
                    n_stats += 1
            wall = time.time() - t0
            if (call + 1) % log_every == 0 or call == calls - 1:
                recent = ep_returns[-B:]
                m = stats / max(n_stats, 1)
                logw.writerow([steps, round(wall, 2), np.mean(recent) if recent else "",
                               *[f"{v:.6g}" for v in m], n_updates])
                log.flush()
                stats[:], n_stats = 0.0, 0
            if bar is not None:
                bar.update(R)
            checkpoint(lambda d, s=steps: _export(nets, norm, cfg, opts, A, d, {"num_timesteps": s}),
                       steps, wall, time.process_time() - c0, call == calls - 1)
    finally:
        log.close()
        if bar is not None:
            bar.close()
    wall = time.time() - t0
    _export(nets, norm, cfg, opts, A, out, {"num_timesteps": steps})
    return FastRun(steps, wall, out, steps / wall if wall > 0 else float("nan"))


def _update(torch, nets, buf, prep, rng, gen, batch, gamma, log_alpha, actor_opt, critic_opt,
            alpha_opt, target_ent) -> np.ndarray:
    """One SAC gradient step (SB3's order: entropy coefficient, critics, actor) on a
    minibatch drawn uniformly from the buffer; ``[critic loss, actor loss, α, mean Q]``."""
    idx = rng.integers(0, buf.n, batch)
    x = torch.from_numpy(prep(buf.x[idx]))
    x2 = torch.from_numpy(prep(buf.x2[idx]))
    a = torch.from_numpy(buf.a[idx])
    r = torch.from_numpy(buf.r[idx])
    nonterm = 1.0 - torch.from_numpy(buf.term[idx])
    a_pi, logp = nets.sample(torch, x, gen)
    if alpha_opt is not None:
        alpha_loss = -(log_alpha * (logp.detach() + target_ent)).mean()
        alpha_opt.zero_grad(set_to_none=True)
        alpha_loss.backward()
        alpha_opt.step()
    alpha = log_alpha.detach().exp()
    with torch.no_grad():
        a2, logp2 = nets.sample(torch, x2, gen)
        q1t, q2t = nets.q(torch, x2, a2, target=True)
        y = r + nonterm * gamma * (torch.min(q1t, q2t) - alpha * logp2)
    q1, q2 = nets.q(torch, x, a)
    critic_loss = 0.5 * (((q1 - y) ** 2).mean() + ((q2 - y) ** 2).mean())
    critic_opt.zero_grad(set_to_none=True)
    critic_loss.backward()
    critic_opt.step()
    q1p, q2p = nets.q(torch, x, a_pi)
    actor_loss = (alpha * logp - torch.min(q1p, q2p)).mean()
    actor_opt.zero_grad(set_to_none=True)
    actor_loss.backward()
    actor_opt.step()
    return np.array([critic_loss.item(), actor_loss.item(), float(alpha), float(q1.detach().mean())])
