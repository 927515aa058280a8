"""A BenchMARL task for this benchmark (BenchMARL names tasks by an enum of its own).

BenchMARL's built-in ``PettingZooTask`` lists only PettingZoo's own environments; a custom
environment needs a ``TaskClass`` that builds the TorchRL env. This is it::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from uav_attitude_env.agents.benchmarl import CoopAttitudeTask

    task = CoopAttitudeTask.PAPER2022.get_task(config={"max_cycles": 1000})
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(),
               model_config=MlpConfig.get_from_yaml(), critic_model_config=MlpConfig.get_from_yaml(),
               seed=0, config=ExperimentConfig.get_from_yaml()).run()

The TorchRL env is ``torchrl.envs.PettingZooWrapper`` around
:func:`uav_attitude_env.parallel_env` (continuous actions in [−1, 1], the global
``state()`` for centralised critics); the task ``config`` is passed to ``parallel_env``
(``max_cycles`` and any scenario override). Needs ``benchmarl`` (which caps ``torchrl<0.12``).
"""

from __future__ import annotations

import copy
import types
from collections.abc import Callable
from typing import Any

from benchmarl.environments.common import Task, TaskClass
from torchrl.data import Composite
from torchrl.envs import EnvBase, PettingZooWrapper

__all__ = ["CoopAttitudeTask", "CoopAttitudeTaskClass", "member_name"]

#: the task config when none is given: the scenario's own horizon
DEFAULT_CONFIG: dict[str, Any] = {}


def _only(spec: Composite, groups: Any, key: str) -> Composite:
    """A copy of ``spec`` keeping only ``key`` in each agent group (and no ``state``)."""
    spec = spec.clone()
    for group in groups:
        for k in list(spec[group].keys()):
            if k != key:
                del spec[group][k]
    if "state" in spec.keys():
        del spec["state"]
    return spec


class CoopAttitudeTaskClass(TaskClass):
    """Builds the TorchRL env of a :class:`CoopAttitudeTask` member."""

    def _scenario(self) -> str:
        from uav_attitude_env.catalogue import SCENARIOS

        return next(s for s in SCENARIOS if member_name(s) == self.name)

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None,
                    device: Any) -> Callable[[], EnvBase]:
        import uav_attitude_env

        config = copy.deepcopy(self.config or DEFAULT_CONFIG)
        scenario = self._scenario()

        def make() -> EnvBase:
            return PettingZooWrapper(uav_attitude_env.parallel_env(scenario, **config),
                                     use_mask=False, return_state=True, seed=seed,
                                     device=device, categorical_actions=False)

        return make

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        cfg = dict(self.config or {})
        if "max_cycles" in cfg:
            return int(cfg["max_cycles"])
        from uav_attitude_env.scenario import make_scenario

        return make_scenario(self._scenario(), **cfg).num_steps

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return env.group_map

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite({"state": env.observation_spec["state"].clone()})

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    def observation_spec(self, env: EnvBase) -> Composite:
        return _only(env.observation_spec, self.group_map(env), "observation")

    def info_spec(self, env: EnvBase) -> Composite | None:
        return _only(env.observation_spec, self.group_map(env), "info")

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec

    @staticmethod
    def env_name() -> str:
        return "uav_attitude_env"


def _task_body(ns: Any) -> None:
    """The enum's body: a member per catalogue scenario (``paper2022-tv`` → ``PAPER2022_TV``),
    then BenchMARL's two hooks."""
    from uav_attitude_env.catalogue import SCENARIOS

    for scen in SCENARIOS:
        ns[member_name(scen)] = None  # BenchMARL's tasks are members valued None
    ns["__doc__"] = ("The benchmark's scenarios as BenchMARL tasks (``get_task(config=...)``), "
                     "one member per scenario of uav_attitude_env.catalogue.SCENARIOS.")
    ns["associated_class"] = staticmethod(lambda: CoopAttitudeTaskClass)

    def get_task(self, config: dict[str, Any] | None = None) -> TaskClass:
        # no packaged YAML: an absent config means the scenario's defaults
        return self.associated_class()(name=self.name, config=dict(config or {}))

    ns["get_task"] = get_task


def member_name(scenario: str) -> str:
    """The enum member of a scenario name (``paper2022-tv`` → ``PAPER2022_TV``)."""
    return scenario.upper().replace("-", "_")


#: the catalogue's scenarios as a BenchMARL ``Task`` enum (built from the catalogue, so a
#: scenario added there is a task here)
CoopAttitudeTask = types.new_class("CoopAttitudeTask", (Task,), {}, _task_body)
CoopAttitudeTask.__module__ = __name__
