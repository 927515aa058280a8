"""The env with the libraries RL users already use, as they are: Gymnasium's vector
wrappers, TorchRL, BenchMARL, SuperSuit + SB3 (PettingZoo's and SB3's checkers are in
test_env_api.py; RLlib in test_ray.py)."""

from __future__ import annotations

import tempfile
import warnings

import gymnasium as gym
import numpy as np
import pytest

import uav_attitude_env as U


@pytest.mark.parametrize("wrapper", ["NormalizeObservation", "FlattenObservation",
                                     "DtypeObservation"])
def test_gymnasium_vector_observation_wrappers(wrapper):
    venv = gym.make_vec("uav_attitude_env/CoopAttitude-v0", num_envs=3,
                        vectorization_mode="vector_entry_point", max_cycles=5)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    W = getattr(gym.wrappers.vector, wrapper)
    w = W(venv, dtype=np.float64) if wrapper == "DtypeObservation" else W(venv)
    obs, _ = w.reset(seed=0)
    for _ in range(12):  # across two episode ends
        obs, rew, term, trunc, info = w.step(np.zeros((3, 12), np.float32))
        assert obs.shape == (3, 84) and np.all(np.isfinite(obs))
    if wrapper == "DtypeObservation":
        assert obs.dtype == np.float64


def test_same_step_autoreset_is_an_option():
    venv = gym.make_vec("uav_attitude_env/CoopAttitude-v0", num_envs=2,
                        vectorization_mode="vector_entry_point", max_cycles=2,
                        autoreset_mode="SameStep")
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    venv.reset(seed=0)
    venv.step(np.zeros((2, 12), np.float32))
    *_, info = venv.step(np.zeros((2, 12), np.float32))
    assert info["_final_obs"].all()


def test_torchrl_pettingzoo_wrapper_specs_and_rollout():
    pytest.importorskip("torchrl", reason="install the [marl] extra")
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    env = PettingZooWrapper(U.parallel_env("paper2022", max_cycles=40), use_mask=False)
    assert env.group_map == {"follower": [f"follower_{i}" for i in range(4)]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env_specs(env)
        td = env.rollout(100, break_when_any_done=False)
    assert td.batch_size[0] == 100
    info = td["next", "follower", "info"]
    assert set(info.keys()) >= {"attitude", "reward/attitude", "reward/divergence", "t"}


def test_benchmarl_tasks_are_the_catalogue():
    pytest.importorskip("benchmarl", reason="install the [marl] extra")
    from uav_attitude_env.agents.benchmarl import CoopAttitudeTask, member_name

    from uav_attitude_env.catalogue import SCENARIOS

    assert [m.name for m in CoopAttitudeTask] == [member_name(s) for s in SCENARIOS]
    for scen in ("quadrotor", "paper2022-tv", "realistic-quadrotor"):
        task = CoopAttitudeTask[member_name(scen)].get_task(config={"max_cycles": 7})
        assert task.max_steps(None) == 7
    assert CoopAttitudeTask.QUADROTOR.get_task().max_steps(None) == \
        U.make_scenario("quadrotor").num_steps


def test_benchmarl_task_runs_an_iteration():
    pytest.importorskip("benchmarl", reason="install the [marl] extra")
    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from uav_attitude_env.agents.benchmarl import CoopAttitudeTask

    task = CoopAttitudeTask.LADDER_1.get_task(config={"max_cycles": 50})
    cfg = ExperimentConfig.get_from_yaml()
    cfg.max_n_iters = 1
    cfg.on_policy_collected_frames_per_batch = 200
    cfg.on_policy_n_envs_per_worker = 2
    cfg.on_policy_n_minibatch_iters = 1
    cfg.on_policy_minibatch_size = 100
    cfg.evaluation = False
    cfg.loggers = []
    cfg.save_folder = tempfile.mkdtemp()
    cfg.checkpoint_at_end = False
    cfg.render = False
    cfg.train_device = cfg.sampling_device = cfg.buffer_device = "cpu"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exp = Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(),
                         model_config=MlpConfig.get_from_yaml(),
                         critic_model_config=MlpConfig.get_from_yaml(), seed=0, config=cfg)
        exp.run()
    assert exp.n_iters_performed == 1 and exp.total_frames == 200


def test_supersuit_vec_env_with_sb3():
    ss = pytest.importorskip("supersuit", reason="install the [marl] extra")
    from stable_baselines3 import PPO

    venv = ss.pettingzoo_env_to_vec_env_v1(U.parallel_env("paper2022", max_cycles=20))
    venv = ss.concat_vec_envs_v1(venv, 2, num_cpus=0, base_class="stable_baselines3")
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=64, n_epochs=1, device="cpu")
    model.learn(256)
    assert model.num_timesteps >= 256


# tier: run with `pytest -m integration` (CI runs every tier, see .ci/run)
pytestmark = pytest.mark.integration
