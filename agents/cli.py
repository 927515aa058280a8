"""``uav-attitude train``: train an RL, residual-RL, gain-tuning or BC agent.

Registration only imports argparse; torch and SB3 are imported by the handler. Every
argument is validated before training starts; user errors are one-line messages (exit 2).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from uav_attitude_env.agents.constants import ALGO_NAMES, FRAMEWORKS, LAYOUTS, LEGACY_MODES, METHODS

from uav_attitude_env.cli.args import (
    existing_path,
    fail,
    finite_float,
    guard,
    int_list,
    int_range,
    json_object,
    positive_float,
    writable_dir,
)

__all__ = ["register"]

PROG = "uav-attitude train"

#: flag → TrainConfig field, for the flags that map one to one (None = not given)
_FIELDS = ("algo", "method", "mode", "scenario", "timesteps", "seed", "n_envs", "layout",
           "residual_scale", "residual_penalty", "residual_gate", "gain_bounds", "expert",
           "checkpoint_freq", "snapshot_every", "bc_episodes", "dataset", "dagger_rounds", "policy_id",
           "frame_stack", "select_every", "log_std_init", "framework", "num_env_runners")


def _config(args: argparse.Namespace):
    from uav_attitude_env.agents.config import TrainConfig, recipe

    kw: dict[str, Any] = {f: getattr(args, f) for f in _FIELDS if getattr(args, f) is not None}
    overrides = dict(args.overrides or {})
    if args.horizon is not None:
        overrides["horizon"] = args.horizon
    if args.num_followers is not None:
        overrides["num_followers"] = args.num_followers
    if overrides:
        kw["scenario_overrides"] = overrides
    if args.algo_kwargs:
        kw["algo_kwargs"] = args.algo_kwargs
    if args.net_arch:
        kw["net_arch"] = args.net_arch
    if args.fast:
        kw["fast"] = args.fast
    if args.normalize:
        kw["normalize_obs"] = True
    kw["out"] = str(args.out)
    if args.recipe:  # a deprecated --mode is mapped by upgrade_settings (agents/constants.py)
        return recipe(args.recipe, **kw)
    return TrainConfig.from_dict(kw)


def _cli(args: argparse.Namespace) -> int:
    if args.list_recipes:
        from uav_attitude_env.agents.config import TrainConfig, load_recipes

        for name, r in load_recipes().items():
            cfg = TrainConfig.from_dict(r)
            print(f"{name:32s} {cfg.algo}/{cfg.method}/{cfg.layout} on {cfg.scenario}, "
                  f"{cfg.timesteps:,} steps")
        return 0
    if args.out is None:
        fail(PROG, "the following arguments are required: --out")
    if args.dataset is not None:
        existing_path(PROG, args.dataset, "--dataset", "dir")
    if args.resume not in (None, "latest"):
        existing_path(PROG, args.resume, "--resume", "file")
    cfg = _config(args)  # validated (ValueError → one line via guard)
    if args.mode is not None:  # DeprecationWarnings are hidden outside __main__: say it
        print(f"{PROG}: --mode is deprecated; use --method {cfg.method} --layout "
              f"{cfg.layout}", file=sys.stderr)
    if args.address is not None:
        if cfg.framework != "rllib":
            fail(PROG, "--address needs --framework rllib")
        from uav_attitude_env.ray_backend import check_address

        check_address(args.address)
    from uav_attitude_env.scenario import make_scenario

    make_scenario(cfg.scenario, **cfg.scenario_overrides)  # the scenario must build
    writable_dir(PROG, args.out)
    from uav_attitude_env.agents.train import train

    model = train(cfg, resume=args.resume, progress=not args.no_progress,
                  overwrite=args.overwrite, address=args.address,
                  trust_pickle=args.trust_pickle)
    print(f"trained {cfg.algo}/{cfg.method}/{cfg.layout} ({cfg.framework}) for {int(model.num_timesteps)} steps -> {cfg.out} "
          f"(agent.json + policy.pt; evaluate with 'uav-attitude evaluate {cfg.out}')")
    return 0


def register(sub: Any) -> None:
    """Add the ``train`` sub-command."""
    p = sub.add_parser(
        "train", help="train an RL / residual / gain-tuning / BC agent",
        description="Train an agent with stable-baselines3 (or behaviour cloning; or RLlib "
                    "with --framework rllib), from a "
                    "recipe (--recipe, see --list-recipes) or from flags; flags override the "
                    "recipe. Writes OUT/agent.json + OUT/policy.pt (the agent), OUT/config.json, "
                    "OUT/best/ (model selection on train seeds), OUT/checkpoints/, OUT/logs/.")
    p.add_argument("--recipe", default=None, help="start from this recipe (agents/recipes.toml)")
    p.add_argument("--list-recipes", action="store_true", help="list the recipes and exit")
    p.add_argument("--framework", choices=FRAMEWORKS, default=None,
                   help="sb3 (default, every method), rllib (shared-policy PPO on Ray) or fast "
                        "(shared-policy PPO on the batched env, agents/fast_ppo.py)")
    p.add_argument("--fast", type=json_object, default=None,
                   help='fast trainer options, JSON, e.g. \'{"caps_temporal": 0.1}\'')
    p.add_argument("--num-env-runners", type=int_range(0, 4096), default=None,
                   help="rllib: sampling processes (0: sample in the driver)")
    p.add_argument("--address", default=None,
                   help="rllib: Ray cluster HOST:PORT (default: a private local instance)")
    p.add_argument("--algo", choices=ALGO_NAMES, default=None)
    p.add_argument("--method", choices=METHODS, default=None,
                   help="what is learned: actor (a network acting directly, RL), residual "
                        "(a residual on the expert), gains (the expert's gains) or bc "
                        "(behaviour cloning of the expert)")
    p.add_argument("--mode", choices=tuple(LEGACY_MODES), default=None,
                   help="deprecated: the old single word, mapped to --method/--layout "
                        "(centralized/shared: actor with that layout)")
    p.add_argument("--scenario", default=None)
    p.add_argument("--timesteps", type=int_range(1, 10**10), default=None,
                   help="total training steps (slot steps; gradient steps for bc)")
    p.add_argument("--out", default=None, help="output directory (required)")
    p.add_argument("--seed", type=int_range(0, 2**31 - 1), default=None)
    p.add_argument("--n-envs", type=int_range(1, 4096), default=None, help="env copies")
    p.add_argument("--layout", choices=LAYOUTS, default=None,
                   help="centralized (one network for the team) or shared (one per "
                        "follower); actor: either (default centralized), residual: either "
                        "(default shared), gains and bc: centralized")
    p.add_argument("--residual-scale", type=positive_float, default=None,
                   help="residual authority, fraction of the torque limit")
    p.add_argument("--residual-penalty", type=finite_float, default=None,
                   help="training cost weight on the residual magnitude, w·dt·|a|^2")
    p.add_argument("--residual-gate", type=positive_float, default=None,
                   help="fade the residual out near the target: tanh((|q~|+|w~|)/EPS)")
    p.add_argument("--gain-bounds", type=json_object, default=None,
                   help='gains: JSON {gain: ratio}, e.g. \'{"k1": 3, "beta": 2}\'')
    p.add_argument("--expert", default=None, help="expert policy (residual, gains, bc)")
    p.add_argument("--horizon", type=positive_float, default=None,
                   help="training episode horizon override, s")
    p.add_argument("--num-followers", type=int_range(1, 1024), default=None)
    p.add_argument("--overrides", type=json_object, default=None, help="JSON scenario overrides")
    p.add_argument("--algo-kwargs", type=json_object, default=None,
                   help='JSON SB3 arguments, e.g. \'{"n_steps": 512}\'')
    p.add_argument("--net-arch", type=int_list(1, 4096), default=None, help="hidden sizes, e.g. 64,64")
    p.add_argument("--log-std-init", type=finite_float, default=None)
    p.add_argument("--frame-stack", type=int_range(1, 64), default=None,
                   help="observations stacked per input (memory)")
    p.add_argument("--normalize", action="store_true", help="VecNormalize observations")
    p.add_argument("--select-every", type=int_range(0), default=None,
                   help="model selection on train seeds every N steps (0: off)")
    p.add_argument("--checkpoint-freq", type=int_range(1), default=None)
    p.add_argument("--snapshot-every", type=int_range(0), default=None,
                   help="export the agent to OUT/snapshots/<steps>/ every so many steps "
                        "(wall and CPU time in OUT/snapshots.csv)")
    p.add_argument("--bc-episodes", type=int_range(1, 100_000), default=None)
    p.add_argument("--dataset", default=None, help="bc: native expert dataset directory")
    p.add_argument("--dagger-rounds", type=int_range(0, 1000), default=None)
    p.add_argument("--policy-id", default=None)
    p.add_argument("--resume", nargs="?", const="latest", default=None,
                   help="continue from OUT's latest checkpoint, or from the given one")
    p.add_argument("--trust-pickle", action="store_true",
                   help="--resume from a checkpoint this run did not write (unpickles it: "
                        "runs code from the file; your own files only)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an earlier run in OUT, deleting only that run's own files "
                        "(default: refuse)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=guard(PROG, _cli))
