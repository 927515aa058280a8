"""Training runs: the output folder, what a run wrote (so that resuming and overwriting
touch only that), its checkpoints, and model selection on training seeds.

Every trainer (:mod:`~uav_attitude_env.agents.sb3.training`,
:mod:`~uav_attitude_env.agents.rllib`, :mod:`~uav_attitude_env.agents.fast_ppo`,
:mod:`~uav_attitude_env.agents.methods.bc`) uses this module; none imports
:mod:`~uav_attitude_env.agents.train`, the dispatcher.

* Every SB3 checkpoint and ``model.zip`` a run saves is recorded with its SHA-256 in
  ``OUT/checkpoints.json`` (:func:`save_model`). ``--resume`` unpickles a checkpoint only
  if it lies in the run's directory and its hash matches the record
  (:func:`check_resume`); any other file needs ``trust_pickle`` (``--trust-pickle``),
  because unpickling runs code from the file.
* ``--overwrite`` removes only files and folders named as a run names them
  (:func:`remove_run`), never a whole ``logs/`` or ``checkpoints/`` folder that may hold
  other things; emptied folders are removed.

Trust model (docs/agents.md): the record guards against resuming from a file that another
run or person made; it is not a signature — whoever can write ``OUT`` can rewrite it.
"""

from __future__ import annotations

import csv
import re
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from uav_attitude_env.io import file_sha256, read_json, write_json

if TYPE_CHECKING:
    from uav_attitude_env.agents.config import TrainConfig

__all__ = ["RECORD_FILE", "save_model", "check_resume", "remove_run", "sha256_of",
           "latest_checkpoint", "prepare_out", "score_agent", "selection_round",
           "SELECTION_SEED0", "check_train_seeds", "check_run_seeds", "snapshot_dir",
           "record_snapshot", "SNAPSHOTS_FILE", "snapshot_cpu_s"]

#: first training seed of the model-selection episodes (seeds selection_seed0 + k)
SELECTION_SEED0 = 50_000

RECORD_FILE = "checkpoints.json"
#: one row per exported snapshot: ``timesteps, wall_s, cpu_s`` (``snapshot_every``)
SNAPSHOTS_FILE = "snapshots.csv"
_FORMAT = "uav-attitude-checkpoints/1"
#: top-level files of a run directory
_RUN_FILES = ("model.zip", "config.json", "bc_summary.json", "agent.json", "policy.pt",
              "vecnormalize.json", "selection.csv", RECORD_FILE, SNAPSHOTS_FILE)
_AGENT_FILES = ("agent.json", "policy.pt")
_CKPT = re.compile(r"model_(\d+)_steps\.zip$")
_CKPT_FILE = re.compile(r"(model|vecnormalize)_\d+_steps\.(zip|json)")
_RLLIB_CKPT = re.compile(r"rllib_\d+")
_LOG_SEGMENT = re.compile(r"from_\d{9}")
_SNAPSHOT = re.compile(r"\d{10}")


sha256_of = file_sha256  # the one implementation is uav_attitude_env.io.file_sha256


def _records(out: Path) -> dict[str, str]:
    p = out / RECORD_FILE
    if not p.is_file():
        return {}
    try:
        d = read_json(p)
    except ValueError:
        return {}
    files = d.get("files") if isinstance(d, dict) and d.get("format") == _FORMAT else None
    return {k: v for k, v in files.items() if isinstance(v, str)} if isinstance(files, dict) \
        else {}


def save_model(model: Any, path: str | Path, out: str | Path) -> Path:
    """``model.save(path)`` and record the file's SHA-256 in ``out/checkpoints.json``."""
    path, out = Path(path), Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(path))
    rec = _records(out)
    rec[path.resolve().relative_to(out.resolve()).as_posix()] = sha256_of(path)
    write_json(out / RECORD_FILE, {"format": _FORMAT, "files": rec})
    return path


def check_resume(out: str | Path, ckpt: Path, trust_pickle: bool = False) -> None:
    """Raise ``ValueError`` unless ``ckpt`` is a checkpoint the run in ``out`` wrote
    (recorded SHA-256 matches) or ``trust_pickle`` is set."""
    if trust_pickle:
        return
    out = Path(out)
    why = "it lies outside the run directory"
    try:
        rel = ckpt.resolve().relative_to(out.resolve()).as_posix()
    except ValueError:
        rel = None
    if rel is not None:
        want = _records(out).get(rel)
        why = (f"{out / RECORD_FILE} has no record of it" if want is None else
               "its SHA-256 differs from the one the run recorded")
        if want is not None and sha256_of(ckpt) == want:
            return
    raise ValueError(f"resume: refusing to unpickle {ckpt}: {why} (unpickling runs code from "
                     "the file); resume from a checkpoint this run wrote, or pass "
                     "--trust-pickle (trust_pickle=True) for a file you made yourself")


def _remove_agent_dir(d: Path) -> None:
    for name in _AGENT_FILES:
        (d / name).unlink(missing_ok=True)
    _rmdir_if_empty(d)


def _rmdir_if_empty(d: Path) -> None:
    try:
        d.rmdir()
    except OSError:  # missing, or holds files the run did not make
        pass


def remove_run(out: str | Path) -> None:
    """Delete what a training run made in ``out`` (by the run's own file names) and
    nothing else; folders the run uses are removed only if that leaves them empty."""
    out = Path(out)
    for name in _RUN_FILES:
        (out / name).unlink(missing_ok=True)
    ck = out / "checkpoints"
    if ck.is_dir() and not ck.is_symlink():
        for p in ck.iterdir():
            if p.is_file() and _CKPT_FILE.fullmatch(p.name):
                p.unlink()
            elif p.is_dir() and not p.is_symlink() and _RLLIB_CKPT.fullmatch(p.name):
                shutil.rmtree(p)
        _rmdir_if_empty(ck)
    logs = out / "logs"
    if logs.is_dir() and not logs.is_symlink():
        for p in logs.iterdir():
            if p.is_dir() and not p.is_symlink() and _LOG_SEGMENT.fullmatch(p.name):
                shutil.rmtree(p)
        (logs / "progress.csv").unlink(missing_ok=True)
        _rmdir_if_empty(logs)
    for name in ("best", ".selection"):
        if (out / name).is_dir() and not (out / name).is_symlink():
            _remove_agent_dir(out / name)
    snaps = out / "snapshots"
    if snaps.is_dir() and not snaps.is_symlink():
        for p in snaps.iterdir():
            if p.is_dir() and not p.is_symlink() and _SNAPSHOT.fullmatch(p.name):
                _remove_agent_dir(p)
        _rmdir_if_empty(snaps)


def latest_checkpoint(out: str | Path) -> Path:
    """The checkpoint with the most steps in ``out/checkpoints``.

    Raises:
        FileNotFoundError: there is none (naming the directory).
    """
    d = Path(out) / "checkpoints"
    found = sorted(((int(m.group(1)), p) for p in d.glob("model_*_steps.zip")
                    if (m := _CKPT.search(p.name))), key=lambda t: t[0])
    if not found:
        raise FileNotFoundError(f"resume: no checkpoint found in {d}")
    return found[-1][1]


def prepare_out(cfg: TrainConfig, overwrite: bool) -> None:
    """Refuse to train into a directory that holds a run, unless ``overwrite`` (then delete
    the earlier run's own files, :func:`remove_run`)."""
    out = Path(cfg.out)
    if not (out / "config.json").exists():
        return
    if not overwrite:
        raise FileExistsError(f"{out} already holds a training run (config.json); use "
                              "resume to continue it, overwrite to replace it, or another out")
    remove_run(out)


# ======================================================================================
# Model selection on training seeds
# ======================================================================================


def check_train_seeds(seeds: list[int]) -> None:
    """Refuse env seeds that are suite test seeds (:func:`uav_attitude_env.suites.check_training_seeds`)."""
    from uav_attitude_env.suites import check_training_seeds

    check_training_seeds(seeds, "seed: env seeds", "choose a training seed (e.g. 0-99)")


def check_run_seeds(cfg: TrainConfig, env_seeds: range) -> None:
    """Refuse a run whose env seeds or model-selection seeds are suite test seeds."""
    check_train_seeds(list(env_seeds))
    if cfg.select_every:
        check_train_seeds(list(range(SELECTION_SEED0, SELECTION_SEED0 + cfg.select_seeds)))


def score_agent(path: str | Path, cfg: TrainConfig) -> dict[str, float]:
    """Success rate and mean steady-state error (deg) of an exported agent's deterministic
    policy on ``cfg.select_seeds`` training seeds of the training scenario at its default
    horizon (the suite's success definition, :mod:`uav_attitude_env.metrics`)."""
    from uav_attitude_env.agents.saved.loading import load_policy

    from uav_attitude_env.metrics import episode_metrics
    from uav_attitude_env.rollout import rollout_batched
    from uav_attitude_env.scenario import make_scenario

    pol = load_policy(path)
    ov = {k: v for k, v in cfg.scenario_overrides.items() if k != "horizon"}
    scen = make_scenario(cfg.scenario, **ov)
    seeds = list(range(SELECTION_SEED0, SELECTION_SEED0 + cfg.select_seeds))
    trajs = rollout_batched(scen, pol, seeds, record=("attitude_error_deg", "torque",
                                                      "rewards", "attitude",
                                                      "angular_velocity",
                                                      "lumped_disturbance", "saturated"))
    ms = [episode_metrics(t) for t in trajs]
    return {"success": float(np.mean([m["success"] for m in ms])),
            "steady_state_error_deg": float(np.mean([m["steady_state_error_deg"] for m in ms])),
            "itae": float(np.mean([m["itae"] for m in ms]))}


def selection_round(cfg: TrainConfig, scratch: Path, timesteps: int, wall_s: float,
                    best: tuple[float, float] | None
                    ) -> tuple[dict[str, float], tuple[float, float], bool]:
    """Score the agent exported in ``scratch``; if it beats ``best`` (success first, then
    steady-state error), copy it to ``OUT/best``; append a row to ``OUT/selection.csv``.

    Returns:
        ``(scores, new best key, improved)``.
    """
    out = Path(cfg.out)
    sc = score_agent(scratch, cfg)
    key = (sc["success"], -sc["steady_state_error_deg"])
    improved = best is None or key > best
    if improved:
        best = key
        if (out / "best").exists():
            shutil.rmtree(out / "best")
        shutil.copytree(scratch, out / "best")
    new = not (out / "selection.csv").exists()
    with open(out / "selection.csv", "a", newline="") as f:
        w = csv.writer(f)
        if new:
            w.writerow(["timesteps", "wall_s", "success", "steady_state_error_deg", "itae",
                        "best"])
        w.writerow([timesteps, round(wall_s, 1), sc["success"], sc["steady_state_error_deg"],
                    sc["itae"], int(improved)])
    return sc, best, improved


def snapshot_dir(out: str | Path, timesteps: int) -> Path:
    """``OUT/snapshots/<timesteps, 10 digits>/``: where a snapshot agent is exported."""
    return Path(out) / "snapshots" / f"{int(timesteps):010d}"


def record_snapshot(out: str | Path, timesteps: int, wall_s: float, cpu_s: float) -> None:
    """Append ``timesteps, wall_s, cpu_s`` to ``OUT/snapshots.csv`` (after the agent was
    exported to :func:`snapshot_dir`). ``cpu_s`` is this process's CPU time since training
    started: on a loaded machine it is what the run would take on a quiet one, for a
    trainer that uses one core (both the SB3 and the fast trainer do by default)."""
    path = Path(out) / SNAPSHOTS_FILE
    new = not path.exists()
    with open(path, "a", newline="") as f:
        w = csv.writer(f)
        if new:
            w.writerow(["timesteps", "wall_s", "cpu_s"])
        w.writerow([int(timesteps), round(wall_s, 2), round(cpu_s, 2)])


def snapshot_cpu_s(run: str | Path) -> float | None:
    """CPU time [s] of a run's last snapshot row (``snapshots.csv``; None: no snapshots)."""
    f = Path(run) / SNAPSHOTS_FILE
    if not f.is_file():
        return None
    with open(f, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return float(rows[-1]["cpu_s"]) if rows else None
