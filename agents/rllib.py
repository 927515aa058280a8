"""RLlib training: shared-parameter PPO through RLlib's PettingZoo wrapper.

``uav-attitude train --framework rllib`` (``TrainConfig.framework = "rllib"``) trains one
policy, ``"shared"``, that every follower uses, on the PettingZoo ``ParallelEnv`` wrapped
in ``ray.rllib.env.wrappers.pettingzoo_env.ParallelPettingZooEnv``, with RLlib's default
PPO (new API stack). It uses the same scenario machinery, model selection on training
seeds and exported-agent format as the SB3 path, so ``uav-attitude evaluate OUT`` scores
the result like any other agent.

* **Scale:** ``num_env_runners`` sampling processes, each stepping ``n_envs`` env copies;
  with ``--address`` the same command runs them on a Ray cluster.
* **Settings:** ``algo_kwargs`` uses the SB3 names (:data:`RLLIB_NAMES` maps them).
  ``n_steps`` × ``n_envs`` × ``max(1, num_env_runners)`` env steps make one training batch,
  as SB3's rollout of ``n_steps`` per env copy; ``timesteps`` counts agent steps (one env
  step of N followers counts N times), as SB3's shared layout does.
* **Seeds:** ``seed`` seeds RLlib (torch, and env runner ``w``'s envs with ``seed + w``);
  every seeded reset is checked against the suites' test seeds in the env itself, so the
  guard holds in remote runners too, and the runners run inside the training context
  (``UAV_ATTITUDE_TRAINING=1`` in their ``runtime_env``).
* **Outputs** in ``cfg.out``: ``config.json``; ``agent.json`` + ``policy.pt`` (the final
  deterministic actor, safe format); ``best/`` (model selection); ``logs/progress.csv``
  (one row per iteration: agent steps, wall time, mean episode return, env steps/s);
  ``checkpoints/rllib_<steps>/``: RLlib's own checkpoint (``Algorithm.save_to_path``,
  for RLlib users) with the exported agent beside it, so
  :func:`uav_attitude_env.agents.load_policy` loads every checkpoint without unpickling.

Needs the ``[rllib]`` extra (``ray[rllib]`` pins gymnasium 1.2.2; see the README,
"Scaling out").
"""

from __future__ import annotations

import csv
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uav_attitude_env.agents.config import TrainConfig, description_of, scenario_of, write_config
from uav_attitude_env.agents.runs import check_train_seeds
from uav_attitude_env.agents.saved import save_agent

__all__ = ["train_rllib", "actor_from_rllib", "RLLIB_NAMES", "RllibRun", "ENV_NAME",
           "POLICY_ID"]

ENV_NAME = "uav_attitude_env"
POLICY_ID = "shared"
INSTALL_HINT = "RLlib training needs ray[rllib]: pip install 'uav-attitude-env[rllib]'"

#: SB3 PPO name → RLlib ``PPOConfig.training`` argument
RLLIB_NAMES = {"batch_size": "minibatch_size", "n_epochs": "num_epochs", "gamma": "gamma",
               "learning_rate": "lr", "gae_lambda": "lambda_", "clip_range": "clip_param",
               "ent_coef": "entropy_coeff", "vf_coef": "vf_loss_coeff",
               "max_grad_norm": "grad_clip"}


@dataclass
class RllibRun:
    """What :func:`train_rllib` returns."""

    out: Path
    num_timesteps: int
    iterations: int
    wall_time_s: float


def _make_env(env_config: dict[str, Any]) -> Any:
    """RLlib's env creator: the PettingZoo env in RLlib's wrapper, refusing test seeds."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    from uav_attitude_env.env import CoopAttitudeParallelEnv
    from uav_attitude_env.scenario import make_scenario

    class TrainSeedsOnly(ParallelPettingZooEnv):
        def reset(self, *, seed: int | None = None, options: dict | None = None):
            if seed is not None:
                check_train_seeds([int(seed)])
            return super().reset(seed=seed, options=options)

    scen = make_scenario(env_config["scenario"], **env_config["overrides"])
    return TrainSeedsOnly(CoopAttitudeParallelEnv(scen))


def _ppo_config(cfg: TrainConfig) -> Any:
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from uav_attitude_env.agents.config import ALGO_DEFAULTS

    kw = {**ALGO_DEFAULTS["ppo"], **cfg.algo_kwargs}
    n = scenario_of(cfg).num_followers
    env_steps = int(kw.pop("n_steps")) * cfg.n_envs * max(1, cfg.num_env_runners)
    training: dict[str, Any] = {RLLIB_NAMES[k]: v for k, v in kw.items()}
    training["minibatch_size"] = min(int(training["minibatch_size"]), env_steps * n)
    if cfg.lr_schedule == "linear":  # RLlib schedules: [[timestep, value], …], piecewise linear
        training["lr"] = [[0, float(training["lr"])], [int(cfg.timesteps), 0.0]]
    model = DefaultModelConfig(fcnet_hiddens=list(cfg.net_arch),
                               fcnet_activation=cfg.activation or "tanh", vf_share_layers=False)
    return (PPOConfig()
            .environment(ENV_NAME, env_config={"scenario": cfg.scenario,
                                               "overrides": dict(cfg.scenario_overrides)})
            .framework("torch")
            .env_runners(num_env_runners=cfg.num_env_runners,
                         num_envs_per_env_runner=cfg.n_envs, rollout_fragment_length="auto")
            .learners(num_learners=0)
            .training(train_batch_size_per_learner=env_steps, **training)
            .rl_module(model_config=model)
            .multi_agent(policies={POLICY_ID},
                         policy_mapping_fn=lambda agent_id, episode, **kw: POLICY_ID)
            .debugging(seed=cfg.seed))


def actor_from_rllib(module: Any, act_dim: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(actor spec, {name: tensor})`` of an RLlib default PPO torch RLModule's
    deterministic action (the Gaussian's mean, clipped to the action box, as RLlib's
    action unsquashing does for a [−1, 1] space), in
    :func:`~uav_attitude_env.agents.saved.format.make_mlp_actor`'s layout.

    Raises:
        ValueError: a module this exporter does not know (naming what it found).
    """
    import torch

    enc = module.encoder
    actor_enc = getattr(enc, "actor_encoder", None) or getattr(enc, "encoder", None)
    if actor_enc is None:
        raise ValueError(f"cannot export RLModule {type(module).__name__}: no actor encoder")
    mods = list(actor_enc.net.mlp) + list(module.pi.net.mlp)
    linears = [m for m in mods if isinstance(m, torch.nn.Linear)]
    acts = {type(m).__name__ for m in mods if not isinstance(m, torch.nn.Linear)}
    if acts - {"Tanh", "ReLU"} or len(acts) > 1:
        raise ValueError(f"cannot export RLModule activations {sorted(acts)}")
    if linears[-1].out_features != 2 * act_dim:
        raise ValueError(f"cannot export RLModule: pi head has {linears[-1].out_features} "
                         f"outputs, expected mean and log-std ({2 * act_dim})")
    tensors = {}
    for k, lin in enumerate(linears):
        w, b = lin.weight.detach().cpu().clone(), lin.bias.detach().cpu().clone()
        if k == len(linears) - 1:  # keep the mean rows; RLlib's deterministic action
            w, b = w[:act_dim], b[:act_dim]
        tensors[f"net.{2 * k}.weight"], tensors[f"net.{2 * k}.bias"] = w, b
    sizes = [linears[0].in_features] + [m.out_features for m in linears[:-1]] + [act_dim]
    activation = "relu" if acts == {"ReLU"} else "tanh"
    return {"sizes": sizes, "activation": activation, "output": "clip"}, tensors


def _export(algo: Any, cfg: TrainConfig, out: Path, steps: int) -> Path:
    actor, tensors = actor_from_rllib(algo.get_module(POLICY_ID), 3)
    desc = {**description_of(cfg), "num_timesteps": int(steps), "framework": "rllib"}
    return save_agent(out, desc, actor, tensors)


def train_rllib(cfg: TrainConfig, progress: bool = True, overwrite: bool = False,
                address: str | None = None) -> RllibRun:
    """Train shared-policy PPO with RLlib (module docstring).

    Args:
        cfg: the run (``framework="rllib"``).
        progress: tqdm bar over agent steps.
        overwrite: replace an earlier run in ``cfg.out``.
        address: a Ray cluster to run on (``HOST:PORT``); None starts a private local
            instance with ``num_env_runners + 1`` CPUs.

    Raises:
        RuntimeError: ray[rllib] is not installed (with the pip command).
        ValueError: a test seed, a bad config, an unreachable address.
        FileExistsError: ``cfg.out`` holds a run and ``overwrite`` is False.
    """
    from uav_attitude_env.agents.runs import check_run_seeds, prepare_out, selection_round

    from uav_attitude_env.ray_backend import start_ray, stop_ray
    from uav_attitude_env.suites import TRAINING_ENV_VAR, training_context

    if cfg.framework != "rllib":
        raise ValueError(f"train_rllib: cfg.framework is {cfg.framework!r}, not 'rllib'")
    try:
        import ray
        from ray.tune.registry import register_env
    except ImportError:
        raise RuntimeError(INSTALL_HINT) from None
    prepare_out(cfg, overwrite)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    n = scenario_of(cfg).num_followers
    with training_context():
        check_run_seeds(cfg, range(cfg.seed, cfg.seed + max(1, cfg.num_env_runners) + 1))
        owned = start_ray(cfg.num_env_runners + 1, address, {TRAINING_ENV_VAR: "1"})
        algo = None
        try:
            register_env(ENV_NAME, _make_env)
            algo = _ppo_config(cfg).build_algo()
            write_config(cfg, status="training", start_timesteps=0)
            (out / "logs").mkdir(exist_ok=True)
            bar = None
            if progress:
                from tqdm.auto import tqdm

                bar = tqdm(total=cfg.timesteps, unit="step", desc="rllib ppo/shared",
                           dynamic_ncols=True)
            t0, steps, it, best = time.time(), 0, 0, None
            next_sel, next_ckpt = cfg.select_every or None, cfg.checkpoint_freq
            with open(out / "logs" / "progress.csv", "w", newline="") as f:
                log = csv.writer(f)
                log.writerow(["iteration", "timesteps", "wall_s", "episode_return_mean",
                              "env_steps_per_s"])
                while steps < cfg.timesteps:
                    r = algo.train()
                    it += 1
                    env_steps = int(r["num_env_steps_sampled_lifetime"])
                    steps = env_steps * n
                    runners = r.get("env_runners", {})
                    ret = runners.get("episode_return_mean", float("nan"))
                    log.writerow([it, steps, round(time.time() - t0, 2), float(ret),
                                  round(env_steps / max(time.time() - t0, 1e-9), 1)])
                    f.flush()
                    if bar is not None:
                        bar.update(min(steps, cfg.timesteps) - bar.n)
                    if next_sel is not None and steps >= next_sel:
                        _export(algo, cfg, out / ".selection", steps)
                        _, best, _ = selection_round(cfg, out / ".selection", steps,
                                                     time.time() - t0, best)
                        next_sel = (steps // cfg.select_every + 1) * cfg.select_every
                    if steps >= next_ckpt:
                        ck = out / "checkpoints" / f"rllib_{steps}"
                        algo.save_to_path(str(ck.resolve()))
                        _export(algo, cfg, ck, steps)
                        next_ckpt = (steps // cfg.checkpoint_freq + 1) * cfg.checkpoint_freq
            if bar is not None:
                bar.close()
            wall = time.time() - t0
            _export(algo, cfg, out, steps)
            shutil.rmtree(out / ".selection", ignore_errors=True)
            write_config(cfg, status="done", start_timesteps=0, num_timesteps=steps,
                         iterations=it, wall_time_s=wall,
                         steps_per_s=steps / wall if wall > 0 else None,
                         best=str(out / "best") if (out / "best").exists() else None,
                         ray_version=ray.__version__)
            return RllibRun(out, steps, it, wall)
        finally:
            if algo is not None:
                algo.stop()
            if owned:
                stop_ray()
