"""The saved-agent format: a JSON description plus tensors, loaded without unpickling.

An exported agent is a directory holding

* ``agent.json`` — format ``uav-attitude-agent/1``: how observations become actions and
  actions become torques (mode, layout, the actor's layer sizes and activations, frame
  stacking, observation normalisation, residual/gain settings, the expert), plus the
  training config for the record;
* ``policy.pt`` — a flat ``{name: tensor}`` dict written with ``torch.save`` (the actor's
  weights and, if used, the observation normaliser's mean and variance), read back with
  ``torch.load(..., weights_only=True)``, which refuses any pickled object.

No code from the file runs on loading: the network is rebuilt from ``agent.json`` by
:class:`MLPActor` and only tensors are read into it. Every field is checked (type, shape,
range) and a malformed file is refused with an error naming the field. This is the
format ``uav-attitude evaluate`` reads; SB3's own ``model.zip`` (a zip holding pickles)
is loaded only with ``--trust-pickle`` (:mod:`uav_attitude_env.agents.policies`).

Only torch is imported here (lazily), never stable-baselines3.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from uav_attitude_env.io import read_json, write_json

__all__ = ["AGENT_FORMAT", "AGENT_FILE", "WEIGHTS_FILE", "make_mlp_actor", "actor_from_sb3",
           "save_agent", "read_agent", "AgentFileError", "Predictor", "ActorPredictor",
           "as_predictor"]

AGENT_FORMAT = "uav-attitude-agent/1"
AGENT_FILE = "agent.json"
WEIGHTS_FILE = "policy.pt"
_ACTIVATIONS = ("tanh", "relu")
_OUTPUTS = ("clip", "tanh")
MODES = ("centralized", "shared", "residual", "gains", "bc")
LAYOUTS = ("centralized", "shared")


class AgentFileError(ValueError):
    """A saved agent is malformed or unsafe; the message names the file and the field."""


def _torch():
    import torch

    return torch


def make_mlp_actor(sizes: list[int], activation: str, output: str):
    """The actor network: Linear layers with ``activation`` between them, then ``output``
    (``clip`` to [−1, 1], PPO's deterministic action; ``tanh``, SAC/TD3's squashing)."""
    torch = _torch()

    class MLPActor(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            act = torch.nn.Tanh if activation == "tanh" else torch.nn.ReLU
            layers: list[Any] = []
            for k in range(len(sizes) - 1):
                layers.append(torch.nn.Linear(sizes[k], sizes[k + 1]))
                if k < len(sizes) - 2:
                    layers.append(act())
            self.net = torch.nn.Sequential(*layers)
            self.output = output

        def forward(self, x):
            y = self.net(x)
            return torch.tanh(y) if self.output == "tanh" else torch.clamp(y, -1.0, 1.0)

    return MLPActor()


def actor_from_sb3(model: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(actor spec, {name: tensor})`` of a stable-baselines3 PPO, SAC or TD3 model's
    deterministic actor, in :func:`make_mlp_actor`'s layout."""
    torch = _torch()
    pol = model.policy
    name = type(model).__name__
    if name == "PPO":
        hidden = [m for m in pol.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
        acts = {type(m).__name__ for m in pol.mlp_extractor.policy_net
                if not isinstance(m, torch.nn.Linear)}
        linears, output = hidden + [pol.action_net], "clip"
    elif name == "SAC":
        hidden = [m for m in pol.actor.latent_pi if isinstance(m, torch.nn.Linear)]
        acts = {type(m).__name__ for m in pol.actor.latent_pi if not isinstance(m, torch.nn.Linear)}
        linears, output = hidden + [pol.actor.mu], "tanh"
    elif name == "TD3":
        mods = list(pol.actor.mu)
        linears = [m for m in mods if isinstance(m, torch.nn.Linear)]
        acts = {type(m).__name__ for m in mods[:-1] if not isinstance(m, torch.nn.Linear)}
        output = "tanh"
    else:
        raise ValueError(f"cannot export a {name} model (PPO, SAC and TD3 are supported)")
    if acts - {"Tanh", "ReLU"} or len(acts) > 1:
        raise ValueError(f"cannot export activations {sorted(acts)}")
    activation = "relu" if acts == {"ReLU"} else "tanh"
    sizes = [linears[0].in_features] + [m.out_features for m in linears]
    tensors = {}
    for k, lin in enumerate(linears):
        tensors[f"net.{2 * k}.weight"] = lin.weight.detach().cpu().clone()
        tensors[f"net.{2 * k}.bias"] = lin.bias.detach().cpu().clone()
    return {"sizes": sizes, "activation": activation, "output": output}, tensors


def save_agent(out: str | Path, description: dict[str, Any], actor: dict[str, Any],
               tensors: dict[str, Any], obs_norm: dict[str, Any] | None = None) -> Path:
    """Write ``agent.json`` and ``policy.pt`` into ``out`` (atomically each).

    Args:
        description: mode, layout, policy_id, frame_stack, residual/gain settings, the
            expert, the training config … (see :func:`read_agent` for the schema).
        actor: ``{"sizes", "activation", "output"}``.
        tensors: the actor's weights (``net.<k>.weight``/``bias``).
        obs_norm: ``{"mean", "var", "clip", "epsilon"}`` of VecNormalize, or None.
    """
    from uav_attitude_env.io import atomic_path

    torch = _torch()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    payload = {k: v.detach().cpu().to(torch.float32) for k, v in tensors.items()}
    meta = {"format": AGENT_FORMAT, **description, "actor": actor, "obs_norm": None}
    if obs_norm is not None:
        payload["obs_norm.mean"] = torch.as_tensor(np.asarray(obs_norm["mean"], np.float64))
        payload["obs_norm.var"] = torch.as_tensor(np.asarray(obs_norm["var"], np.float64))
        meta["obs_norm"] = {"clip": float(obs_norm["clip"]), "epsilon": float(obs_norm["epsilon"])}
    with atomic_path(out / WEIGHTS_FILE) as tmp:
        torch.save(payload, tmp)
    write_json(out / AGENT_FILE, meta)
    return out


def _need(d: dict, key: str, types: type | tuple, where: str) -> Any:
    if key not in d:
        raise AgentFileError(f"{where}: missing field {key!r}")
    v = d[key]
    if isinstance(v, bool) and bool not in (types if isinstance(types, tuple) else (types,)):
        raise AgentFileError(f"{where}: field {key!r} has the wrong type (bool)")
    if not isinstance(v, types):
        raise AgentFileError(f"{where}: field {key!r} has the wrong type ({type(v).__name__})")
    return v


def read_agent(path: str | Path) -> tuple[dict[str, Any], Any, dict[str, Any] | None]:
    """Read an exported agent safely: ``(description, actor module, obs_norm)``.

    ``obs_norm`` is ``{"mean", "var", "clip", "epsilon"}`` (numpy arrays) or None.

    Raises:
        FileNotFoundError: no ``agent.json``/``policy.pt`` in ``path``.
        AgentFileError: a malformed field, a weights file that holds anything but tensors
            (``torch.load(weights_only=True)`` refuses pickled objects), or weights whose
            shapes do not match the description — each naming the file and the field.
    """
    torch = _torch()
    d = Path(path)
    jf, wf = d / AGENT_FILE, d / WEIGHTS_FILE
    for f in (jf, wf):
        if not f.is_file():
            raise FileNotFoundError(f"agent: {f} not found")
    try:
        meta = read_json(jf)
    except ValueError as e:
        raise AgentFileError(str(e)) from None
    where = str(jf)
    if not isinstance(meta, dict) or meta.get("format") != AGENT_FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise AgentFileError(f"{where}: format {got!r}, expected {AGENT_FORMAT!r}")
    mode = _need(meta, "mode", str, where)
    if mode not in MODES:
        raise AgentFileError(f"{where}: field 'mode': {mode!r} not in {list(MODES)}")
    layout = _need(meta, "layout", str, where)
    if layout not in LAYOUTS:
        raise AgentFileError(f"{where}: field 'layout': {layout!r} not in {list(LAYOUTS)}")
    _need(meta, "policy_id", str, where)
    fs = _need(meta, "frame_stack", int, where)
    if not 1 <= fs <= 64:
        raise AgentFileError(f"{where}: field 'frame_stack' must lie in [1, 64], got {fs}")
    actor = _need(meta, "actor", dict, where)
    sizes = _need(actor, "sizes", list, f"{where} actor")
    if (len(sizes) < 2 or len(sizes) > 16 or
            not all(isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 65536
                    for n in sizes)):
        raise AgentFileError(f"{where}: field 'actor.sizes' must be 2-16 integers in [1, 65536]")
    act = _need(actor, "activation", str, f"{where} actor")
    outp = _need(actor, "output", str, f"{where} actor")
    if act not in _ACTIVATIONS or outp not in _OUTPUTS:
        raise AgentFileError(f"{where}: field 'actor.activation'/'actor.output' must be in "
                             f"{list(_ACTIVATIONS)} / {list(_OUTPUTS)}")
    norm = meta.get("obs_norm")
    if norm is not None:
        if not isinstance(norm, dict):
            raise AgentFileError(f"{where}: field 'obs_norm' must be an object or null")
        for k in ("clip", "epsilon"):
            v = _need(norm, k, (int, float), f"{where} obs_norm")
            if not (math.isfinite(v) and v > 0):
                raise AgentFileError(f"{where}: field 'obs_norm.{k}' must be finite and > 0")
    try:
        tensors = torch.load(wf, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any failure is a refusal naming the file
        raise AgentFileError(f"{wf}: refused: not a plain tensor file "
                             f"(torch.load(weights_only=True): {type(e).__name__}: "
                             f"{str(e).splitlines()[0][:200]})") from None
    if not isinstance(tensors, dict) or not all(
            isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in tensors.items()):
        raise AgentFileError(f"{wf}: expected a dict of named tensors")
    module = make_mlp_actor(sizes, act, outp)
    expect = {k: tuple(v.shape) for k, v in module.state_dict().items()}
    extra = {"obs_norm.mean", "obs_norm.var"} if norm is not None else set()
    got = set(tensors)
    if got != set(expect) | extra:
        raise AgentFileError(f"{wf}: tensors {sorted(got)} do not match the description "
                             f"(expected {sorted(set(expect) | extra)})")
    for k, shape in expect.items():
        if tuple(tensors[k].shape) != shape:
            raise AgentFileError(f"{wf}: tensor {k!r} has shape {tuple(tensors[k].shape)}, "
                                 f"expected {shape}")
        if not torch.isfinite(tensors[k]).all():
            raise AgentFileError(f"{wf}: tensor {k!r} contains NaN or inf")
    module.load_state_dict({k: tensors[k].to(torch.float32) for k in expect})
    module.eval()
    obs_norm = None
    if norm is not None:
        width = sizes[0] // fs
        mean = tensors["obs_norm.mean"].double().numpy()
        var = tensors["obs_norm.var"].double().numpy()
        if mean.shape != (width,) or var.shape != (width,):
            raise AgentFileError(f"{wf}: obs_norm tensors must have shape ({width},), got "
                                 f"{mean.shape} and {var.shape}")
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var)) and np.all(var >= 0)):
            raise AgentFileError(f"{wf}: obs_norm mean/var must be finite, var >= 0")
        obs_norm = {"mean": mean, "var": var, "clip": float(norm["clip"]),
                    "epsilon": float(norm["epsilon"])}
    if sizes[0] % fs:
        raise AgentFileError(f"{where}: actor input {sizes[0]} is not a multiple of "
                             f"frame_stack {fs}")
    return meta, module, obs_norm


# ======================================================================================
# Predictors: model inputs -> actions in [-1, 1], with per-row memory for frame stacking
# ======================================================================================


class Predictor:
    """``x (rows, width) -> actions (rows, k)`` in [−1, 1]; stateless by default.

    ``reset(rows)`` starts new episodes for ``rows`` input rows (one per follower in the
    shared layout, one per env in the centralised one); ``reset_rows(idx)`` restarts
    some. Stateful predictors (frame stacking) override them.
    """

    def reset(self, rows: int) -> None:
        """Start new episodes for ``rows`` rows."""

    def reset_rows(self, idx: Any) -> None:
        """Restart the episodes of rows ``idx``."""

    def __call__(self, x: Any) -> Any:
        raise NotImplementedError


class _Callable(Predictor):
    def __init__(self, fn: Any) -> None:
        self.fn = fn

    def __call__(self, x: Any) -> Any:
        return self.fn(x)


def as_predictor(fn: Any) -> Predictor:
    """A :class:`Predictor` from a predictor or a plain (stateless) callable."""
    return fn if isinstance(fn, Predictor) else _Callable(fn)


class ActorPredictor(Predictor):
    """Deterministic actions of an exported actor: normalise each observation frame with
    the saved VecNormalize statistics, stack the last ``frame_stack`` frames (zeros before
    the first, as SB3's ``VecFrameStack``), run the network.

    Args:
        actor: the network (:func:`make_mlp_actor`).
        obs_norm: ``{"mean", "var", "clip", "epsilon"}`` or None.
        frame_stack: frames per input.
    """

    def __init__(self, actor: Any, obs_norm: dict[str, Any] | None, frame_stack: int = 1) -> None:
        self.actor = actor
        self.obs_norm = obs_norm
        self.k = int(frame_stack)
        self.width = actor.net[0].in_features // self.k
        self._hist: np.ndarray | None = None

    def reset(self, rows: int) -> None:
        self._hist = np.zeros((rows, self.k * self.width), dtype=np.float32)

    def reset_rows(self, idx: Any) -> None:
        if self._hist is not None:
            self._hist[idx] = 0.0

    def normalize(self, x: np.ndarray) -> np.ndarray:
        """VecNormalize's ``clip((x − mean) / sqrt(var + eps), ±clip)``, float32."""
        n = self.obs_norm
        if n is None:
            return x.astype(np.float32)
        y = (x - n["mean"]) / np.sqrt(n["var"] + n["epsilon"])
        return np.clip(y, -n["clip"], n["clip"]).astype(np.float32)

    def __call__(self, x: Any) -> np.ndarray:
        torch = _torch()
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.width:
            raise ValueError(f"model inputs: expected (rows, {self.width}), got {x.shape} "
                             "(trained for another number of followers or layout?)")
        f = self.normalize(x)
        if self.k > 1:
            if self._hist is None or self._hist.shape[0] != f.shape[0]:
                self.reset(f.shape[0])
            self._hist = np.concatenate([self._hist[:, self.width:], f], axis=1)
            f = self._hist
        # One intra-op thread for these small networks: with torch's default (all cores),
        # a busy machine made evaluation ~60x slower (measured: 20 s against 0.3 s for 20
        # episodes of 500 steps while a training run used the other core). The caller's
        # setting is restored afterwards.
        threads = torch.get_num_threads()
        if threads != 1:
            torch.set_num_threads(1)
        try:
            with torch.no_grad():
                return self.actor(torch.as_tensor(f)).numpy().astype(np.float64)
        finally:
            if threads != 1:
                torch.set_num_threads(threads)
