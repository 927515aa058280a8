"""AgileRL 2.58 IPPO on ``coop_attitude_v0`` (ladder-1), with AgileRL's own vector env and trainer."""

import torch
from agilerl.algorithms import IPPO
from agilerl.training.train_multi_agent_on_policy import train_multi_agent_on_policy
from agilerl.vector.pz_async_vec_env import AsyncPettingZooVecEnv

from uav_attitude_env import coop_attitude_v0


def make():
    return coop_attitude_v0.parallel_env(scenario="ladder-1", max_cycles=200)


if __name__ == "__main__":
    torch.manual_seed(0)
    env = AsyncPettingZooVecEnv([make for _ in range(2)])
    env.reset(seed=0)
    ids = env.possible_agents
    agent = IPPO([env.single_observation_space(a) for a in ids],
                 [env.single_action_space(a) for a in ids],
                 agent_ids=ids, learn_step=256, batch_size=64)
    pop, fitness = train_multi_agent_on_policy(env, "coop_attitude_v0", "IPPO", [agent],
                                               max_steps=2048, evo_steps=1024, eval_steps=200,
                                               verbose=False)
    print("AgileRL IPPO trained; fitness", fitness)
    env.close()
