"""Training environments: the SB3 ``VecEnv`` of a :class:`~uav_attitude_env.agents.config.TrainConfig`.

================================  ====================================================
method / layout                   what SB3 sees
================================  ====================================================
``actor`` / ``centralized``       ``DummyVecEnv`` of :class:`~uav_attitude_env.gym_env.CoopAttitudeEnv`:
                                  obs ``D·N``, action ``3·N`` (normalised torques), team reward
``actor`` / ``shared``            :class:`~uav_attitude_env.agents.sb3.shared_vec_env.SharedPolicyVecEnv`:
                                  one slot per (env copy, follower), obs D, action 3, the
                                  follower's own reward
``residual`` / ``shared``         :class:`~uav_attitude_env.agents.methods.residual_vec.ResidualVecEnv`
``residual`` / ``centralized``    the centralised residual env
``gains`` / ``centralized``       ``DummyVecEnv`` of :class:`~uav_attitude_env.agents.methods.gains.GainEnv`
``bc`` / ``centralized``          the centralised env (supplies spaces; training is supervised)
================================  ====================================================

Wrappers, in this order: ``VecMonitor`` (episode returns of the env reward, as logged),
``VecNormalize`` (``normalize_obs``/``normalize_reward``), ``VecFrameStack``
(``frame_stack > 1``). The exported agent applies the same normalisation and stacking.
"""

from __future__ import annotations

from typing import Any

from uav_attitude_env.agents.config import TrainConfig, scenario_of, task_of

from uav_attitude_env.task import DEFAULT_TASK

__all__ = ["make_vec_env_for", "vecnormalize_of",
           "vecnormalize_stats", "set_vecnormalize_stats"]


def make_vec_env_for(cfg: TrainConfig) -> tuple[Any, int, int]:
    """The training VecEnv of a config (module docstring); not yet seeded.

    Returns:
        ``(vec_env, obs_dim, act_dim)`` with the per-slot dimensions the model sees
        (``obs_dim`` includes frame stacking).
    """
    from stable_baselines3.common.vec_env import (
        DummyVecEnv,
        VecFrameStack,
        VecMonitor,
        VecNormalize,
    )

    scen = scenario_of(cfg)
    n = scen.num_followers
    task = task_of(cfg)
    D = task.obs_dim
    tk: dict[str, Any] = {} if task is DEFAULT_TASK else {"task": task}  # cfg.task
    if cfg.method in ("actor", "bc") and cfg.layout == "centralized":
        from uav_attitude_env.gym_env import CoopAttitudeEnv

        venv = DummyVecEnv([lambda: CoopAttitudeEnv(scen, **tk)] * cfg.n_envs)
        dims = (D * n, 3 * n)
    elif cfg.method == "actor":  # shared
        from uav_attitude_env.agents.sb3.shared_vec_env import SharedPolicyVecEnv

        venv = SharedPolicyVecEnv(scen, cfg.n_envs, **tk)
        dims = (D, 3)
    elif cfg.method == "residual":
        from uav_attitude_env.agents.methods.residual import EXPERT_FEATURES, ResidualParallelEnv

        from uav_attitude_env.gym_env import CentralizedEnv

        d = D + EXPERT_FEATURES
        if cfg.layout == "shared":
            from uav_attitude_env.agents.methods.residual_vec import ResidualVecEnv

            venv = ResidualVecEnv(scen, cfg.n_envs, cfg.residual_scale, cfg.expert,
                                  cfg.expert_kwargs, penalty=cfg.residual_penalty,
                                  gate=cfg.residual_gate, **tk)
            dims = (d, 3)
        else:
            def make_res():
                return CentralizedEnv(ResidualParallelEnv(
                    scen, cfg.residual_scale, cfg.expert, cfg.expert_kwargs,
                    penalty=cfg.residual_penalty, gate=cfg.residual_gate, **tk))

            venv = DummyVecEnv([make_res] * cfg.n_envs)
            dims = (d * n, 3 * n)
    else:  # gains (methods and layouts are validated by TrainConfig)
        from uav_attitude_env.agents.methods.gains import GainEnv

        venv = DummyVecEnv([lambda: GainEnv(scen, cfg.gain_bounds, cfg.expert,
                                            cfg.expert_kwargs, **tk)] * cfg.n_envs)
        dims = (D * n, venv.action_space.shape[0])
    venv = VecMonitor(venv)
    if cfg.normalize_obs or cfg.normalize_reward:
        gamma = float(cfg.algo_kwargs.get("gamma", 0.99))
        venv = VecNormalize(venv, norm_obs=cfg.normalize_obs, norm_reward=cfg.normalize_reward,
                            clip_obs=cfg.norm_clip, gamma=gamma)
    if cfg.frame_stack > 1:
        venv = VecFrameStack(venv, cfg.frame_stack)
    return venv, dims[0] * cfg.frame_stack, dims[1]


def vecnormalize_of(venv: Any) -> Any | None:
    """The ``VecNormalize`` in a wrapper chain, or None."""
    from stable_baselines3.common.vec_env import VecEnvWrapper, VecNormalize

    v = venv
    while isinstance(v, VecEnvWrapper):
        if isinstance(v, VecNormalize):
            return v
        v = v.venv
    return None


def vecnormalize_stats(vn: Any) -> dict[str, Any]:
    """VecNormalize's statistics as JSON (what resuming and exporting need; no pickle)."""
    return {"obs_mean": vn.obs_rms.mean.tolist(), "obs_var": vn.obs_rms.var.tolist(),
            "obs_count": float(vn.obs_rms.count), "ret_mean": float(vn.ret_rms.mean),
            "ret_var": float(vn.ret_rms.var), "ret_count": float(vn.ret_rms.count),
            "clip_obs": float(vn.clip_obs), "clip_reward": float(vn.clip_reward),
            "epsilon": float(vn.epsilon), "norm_obs": bool(vn.norm_obs),
            "norm_reward": bool(vn.norm_reward)}


def set_vecnormalize_stats(vn: Any, d: dict[str, Any]) -> None:
    """Restore :func:`vecnormalize_stats` into a VecNormalize (resume)."""
    import numpy as np

    vn.obs_rms.mean = np.asarray(d["obs_mean"], dtype=np.float64)
    vn.obs_rms.var = np.asarray(d["obs_var"], dtype=np.float64)
    vn.obs_rms.count = float(d["obs_count"])
    vn.ret_rms.mean = np.float64(d["ret_mean"])
    vn.ret_rms.var = np.float64(d["ret_var"])
    vn.ret_rms.count = float(d["ret_count"])
