"""AgileRL 2.58 MADDPG on ``coop_attitude_v0`` (ladder-2), with AgileRL's vector env, buffer and trainer."""

import torch
from agilerl.algorithms import MADDPG
from agilerl.components.replay_buffer import ReplayBuffer
from agilerl.training.train_multi_agent_off_policy import train_multi_agent_off_policy
from agilerl.vector.pz_async_vec_env import AsyncPettingZooVecEnv

from uav_attitude_env import coop_attitude_v0

NUM_ENVS = 2


def make():
    return coop_attitude_v0.parallel_env(scenario="ladder-2", max_cycles=200)


if __name__ == "__main__":
    torch.manual_seed(0)
    env = AsyncPettingZooVecEnv([make for _ in range(NUM_ENVS)])
    env.reset(seed=0)
    ids = env.possible_agents
    agent = MADDPG([env.single_observation_space(a) for a in ids],
                   [env.single_action_space(a) for a in ids],
                   agent_ids=ids, vect_noise_dim=NUM_ENVS, batch_size=64)
    pop, fitness = train_multi_agent_off_policy(env, "coop_attitude_v0", "MADDPG", [agent],
                                                ReplayBuffer(10_000), max_steps=1024,
                                                evo_steps=512, eval_steps=200, verbose=False)
    print("AgileRL MADDPG trained; fitness", fitness)
    env.close()
