"""``uav-attitude train``: train an RL, residual-RL, gain-tuning or BC agent.

Registration only imports argparse; torch and SB3 are imported by the handler.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

__all__ = ["register"]

_ALGOS = ("ppo", "sac", "td3")
_MODES = ("centralized", "shared", "residual", "gains", "bc")


def _json_arg(text: str) -> dict[str, Any]:
    try:
        v = json.loads(text)
    except json.JSONDecodeError as e:
        raise argparse.ArgumentTypeError(f"not valid JSON: {e}") from None
    if not isinstance(v, dict):
        raise argparse.ArgumentTypeError("expected a JSON object")
    return v


def _cli(args: argparse.Namespace) -> int:
    from uav_attitude_env.agents.train import TrainConfig, train

    overrides = dict(args.overrides or {})
    if args.horizon is not None:
        overrides["horizon"] = args.horizon
    if args.num_followers is not None:
        overrides["num_followers"] = args.num_followers
    kw: dict[str, Any] = dict(
        algo=args.algo, mode=args.mode, scenario=args.scenario, scenario_overrides=overrides,
        timesteps=args.timesteps, out=args.out, seed=args.seed, n_envs=args.n_envs,
        layout=args.layout, residual_scale=args.residual_scale,
        residual_penalty=args.residual_penalty, residual_gate=args.residual_gate,
        expert=args.expert,
        algo_kwargs=dict(args.algo_kwargs or {}), checkpoint_freq=args.checkpoint_freq,
        bc_episodes=args.bc_episodes, dataset=args.dataset, dagger_rounds=args.dagger_rounds,
        policy_id=args.policy_id,
    )
    if args.net_arch:
        kw["net_arch"] = [int(x) for x in args.net_arch.split(",")]
    if args.gain_bounds:
        kw["gain_bounds"] = args.gain_bounds
    try:
        cfg = TrainConfig(**kw)
        model = train(cfg, resume=args.resume, progress=not args.no_progress,
                      overwrite=args.overwrite)
    except (ValueError, FileNotFoundError, FileExistsError) as e:
        print(f"uav-attitude train: error: {e}", file=sys.stderr)
        return 2
    print(f"trained {cfg.algo}/{cfg.mode} for {int(model.num_timesteps)} steps -> "
          f"{cfg.out}/model.zip (config {cfg.out}/config.json)")
    return 0


def register(sub: Any) -> None:
    """Add the ``train`` sub-command."""
    p = sub.add_parser(
        "train", help="train an RL / residual / gain-tuning / BC agent",
        description="Train an agent with stable-baselines3 (or behaviour cloning). Writes "
                    "OUT/model.zip, OUT/config.json, OUT/checkpoints/, OUT/logs/ (CSV + TensorBoard).")
    p.add_argument("--algo", choices=_ALGOS, default="ppo")
    p.add_argument("--mode", choices=_MODES, default="centralized")
    p.add_argument("--scenario", default="paper2022")
    p.add_argument("--timesteps", type=int, default=100_000,
                   help="total training steps (slot steps; gradient steps for bc)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-envs", type=int, default=4, help="env copies")
    p.add_argument("--layout", choices=("centralized", "shared"), default=None,
                   help="residual mode only (default shared)")
    p.add_argument("--residual-scale", type=float, default=0.1,
                   help="residual authority, fraction of the torque limit")
    p.add_argument("--residual-penalty", type=float, default=0.0,
                   help="training cost weight on the residual magnitude, w·dt·|a|^2")
    p.add_argument("--residual-gate", type=float, default=None,
                   help="fade the residual out near the target: tanh((|q~|+|w~|)/EPS)")
    p.add_argument("--gain-bounds", type=_json_arg, default=None,
                   help='gain mode: JSON {gain: ratio}, e.g. \'{"k1": 3, "beta": 2}\'')
    p.add_argument("--expert", default="fntsmc", help="expert baseline (residual, gains, bc)")
    p.add_argument("--horizon", type=float, default=None, help="episode horizon override, s")
    p.add_argument("--num-followers", type=int, default=None)
    p.add_argument("--overrides", type=_json_arg, default=None, help="JSON scenario overrides")
    p.add_argument("--algo-kwargs", type=_json_arg, default=None,
                   help='JSON SB3 arguments, e.g. \'{"n_steps": 512}\'')
    p.add_argument("--net-arch", default=None, help="hidden sizes, e.g. 64,64")
    p.add_argument("--checkpoint-freq", type=int, default=50_000)
    p.add_argument("--bc-episodes", type=int, default=20)
    p.add_argument("--dataset", default=None, help="bc: native expert dataset directory")
    p.add_argument("--dagger-rounds", type=int, default=0)
    p.add_argument("--policy-id", default=None)
    p.add_argument("--resume", nargs="?", const="latest", default=None,
                   help="continue from OUT's latest checkpoint, or from the given one")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an earlier run in OUT (default: refuse)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cli)
