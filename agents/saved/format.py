"""The saved-agent format: a JSON description plus tensors, loaded without unpickling.

An exported agent is a directory holding

* ``agent.json`` — format ``uav-attitude-agent/2``: how observations become actions and
  actions become torques (method, layout, the actor's layer sizes and activations, frame
  stacking, observation normalisation, residual/gain settings, the expert), plus the
  training config for the record;
* ``policy.pt`` — a flat ``{name: tensor}`` dict written with ``torch.save`` (the actor's
  weights and, if used, the observation normaliser's mean and variance), read back with
  ``torch.load(..., weights_only=True)``, which refuses any pickled object.

No code from the file runs on loading: the network is rebuilt from ``agent.json`` by
:class:`MLPActor` and only tensors are read into it. Every field is checked (type, shape,
range) and a malformed file is refused with an error naming the field. This is the
format ``uav-attitude evaluate`` reads; SB3's own ``model.zip`` (a zip holding pickles)
is loaded only with ``--trust-pickle`` (:mod:`uav_attitude_env.agents.saved.loading`).

Versions: ``uav-attitude-agent/2`` records ``method`` and ``layout``
(:data:`~uav_attitude_env.agents.constants.METHODS`, ``LAYOUTS``, ``METHOD_LAYOUTS``).
Files of format ``uav-attitude-agent/1`` (one word ``mode`` beside ``layout``, e.g. the
committed ``results/pretrained/`` agents) are read as they are: :func:`upgrade_agent_v1`
turns their description into version 2 (``mode`` → ``(method, layout)`` by
:func:`~uav_attitude_env.agents.constants.split_mode`) before any other check, and the
agent acts exactly as before. Any other version, or fields that contradict each other,
are refused.

Only torch is imported here (lazily), never stable-baselines3.
"""

from __future__ import annotations

import math
import stat
from pathlib import Path
from typing import Any

import numpy as np
from uav_attitude_env.agents.constants import (
    ACTIVATIONS,
    EXPERT_METHODS,
    LAYOUTS,
    METHOD_LAYOUTS,
    METHODS,
    OUTPUTS,
    split_mode,
)
from uav_attitude_env.agents.saved.common import AgentFileError, torch_module

from uav_attitude_env.io import read_json, write_json

__all__ = ["AGENT_FORMAT", "AGENT_FORMAT_V1", "upgrade_agent_v1", "AGENT_FILE", "WEIGHTS_FILE", "make_mlp_actor", "torch_module",
           "save_agent", "read_agent", "AgentFileError", "MAX_AGENT_PARAMS", "expected_tensors"]

#: the format this version writes
AGENT_FORMAT = "uav-attitude-agent/2"
#: the earlier format, still read (:func:`upgrade_agent_v1`)
AGENT_FORMAT_V1 = "uav-attitude-agent/1"
AGENT_FILE = "agent.json"
WEIGHTS_FILE = "policy.pt"


def make_mlp_actor(sizes: list[int], activation: str, output: str):
    """The actor network: Linear layers with ``activation`` between them, then ``output``
    (``clip`` to [−1, 1], PPO's deterministic action; ``tanh``, SAC/TD3's squashing)."""
    torch = torch_module()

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


def save_agent(out: str | Path, description: dict[str, Any], actor: dict[str, Any],
               tensors: dict[str, Any], obs_norm: dict[str, Any] | None = None) -> Path:
    """Write ``agent.json`` and ``policy.pt`` into ``out`` (atomically each).

    Args:
        description: method, layout, policy_id, frame_stack, residual/gain settings, the
            expert, the training config … (see :func:`read_agent` for the schema).
        actor: ``{"sizes", "activation", "output"}``.
        tensors: the actor's weights (``net.<k>.weight``/``bias``).
        obs_norm: ``{"mean", "var", "clip", "epsilon"}`` of VecNormalize, or None.
    """
    from uav_attitude_env.io import atomic_path

    torch = torch_module()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for name in (AGENT_FILE, WEIGHTS_FILE):  # temporaries of a writer killed mid-way
        for stale in out.glob(f".{name}.*.tmp"):
            stale.unlink(missing_ok=True)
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


#: most parameters (weights + biases) a saved actor may declare: 2**24 ≈ 16.8 M, 64 MiB of
#: float32. Checked on ``agent.json`` alone, before ``policy.pt`` is read or anything is
#: allocated (the project's largest recipe actor has ~0.1 M).
MAX_AGENT_PARAMS = 2**24
#: most bytes of ``agent.json`` (the description and the training config for the record)
MAX_AGENT_JSON_BYTES = 1 << 20
#: bytes ``policy.pt`` may hold beyond its tensors' data (zip directory, the pickled index)
_WEIGHTS_SLACK = 1 << 20


def expected_tensors(sizes: list[int], norm_width: int | None = None
                     ) -> dict[str, tuple[tuple[int, ...], tuple[Any, ...]]]:
    """``{name: (shape, allowed dtypes)}`` of the tensors an actor with layer ``sizes``
    (and, with ``norm_width``, an observation normaliser of that width) must store —
    computed from the declared sizes alone, without building the network."""
    torch = torch_module()
    out: dict[str, tuple[tuple[int, ...], tuple[Any, ...]]] = {}
    for k in range(len(sizes) - 1):
        out[f"net.{2 * k}.weight"] = ((sizes[k + 1], sizes[k]), (torch.float32,))
        out[f"net.{2 * k}.bias"] = ((sizes[k + 1],), (torch.float32,))
    if norm_width is not None:
        for k in ("obs_norm.mean", "obs_norm.var"):
            out[k] = ((norm_width,), (torch.float32, torch.float64))
    return out


def _agent_file(d: Path, name: str, limit: int) -> Path:
    """``d/name`` as a regular file inside ``d`` (a symlink may point only within the
    agent directory), at most ``limit`` bytes."""
    f = d / name
    if not f.exists() and not f.is_symlink():
        raise FileNotFoundError(f"agent: {f} not found")
    try:
        real, root = f.resolve(strict=True), d.resolve(strict=True)
    except (OSError, RuntimeError):
        raise AgentFileError(f"{f}: refused: a broken or looping symlink") from None
    if real.parent != root and root not in real.parents:
        raise AgentFileError(f"{f}: refused: a symlink leading out of the agent directory "
                             f"(to {real})")
    st = real.stat()
    if not stat.S_ISREG(st.st_mode):
        raise AgentFileError(f"{f}: refused: not a regular file")
    if st.st_size > limit:
        raise AgentFileError(f"{f}: refused: {st.st_size} bytes, more than the {limit} the "
                             f"description allows")
    return real


def _check_weights_archive(wf: Path, data_bytes: int) -> None:
    """Refuse a ``policy.pt`` whose zip entries (the tensor headers' storage) hold more than
    the declared tensors need, or are compressed (a small file that inflates), before
    ``torch.load`` reads any of it."""
    import zipfile

    try:
        with zipfile.ZipFile(wf) as z:
            infos = z.infolist()
    except (zipfile.BadZipFile, OSError, ValueError) as e:
        raise AgentFileError(f"{wf}: refused: not a torch.save zip archive ({e})") from None
    total = sum(i.file_size for i in infos)
    if any(i.compress_type != zipfile.ZIP_STORED for i in infos):
        raise AgentFileError(f"{wf}: refused: compressed entries (torch.save stores them "
                             "uncompressed)")
    if len(infos) > 4096 or total > data_bytes + _WEIGHTS_SLACK:
        raise AgentFileError(f"{wf}: refused: {len(infos)} entries of {total} bytes, more "
                             f"than the declared tensors need ({data_bytes} bytes)")


def _check_description(meta: dict, where: str) -> None:
    """The method-specific fields of ``agent.json`` (residual, gains, expert)."""
    method = meta["method"]
    if method in EXPERT_METHODS:
        if not isinstance(meta.get("expert", "fntsmc"), str):
            raise AgentFileError(f"{where}: field 'expert' must be a policy name")
        if not isinstance(meta.get("expert_kwargs") or {}, dict):
            raise AgentFileError(f"{where}: field 'expert_kwargs' must be an object")
    if method == "residual":
        s = _need(meta, "residual_scale", (int, float), where)
        if not (math.isfinite(s) and s > 0):
            raise AgentFileError(f"{where}: field 'residual_scale' must be finite and > 0")
        g = meta.get("residual_gate")
        if g is not None and (isinstance(g, bool) or not isinstance(g, (int, float))
                              or not (math.isfinite(g) and g > 0)):
            raise AgentFileError(f"{where}: field 'residual_gate' must be null or finite > 0")
    if method == "gains":
        b = meta.get("gain_bounds")
        if b is not None and not (isinstance(b, dict) and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                for v in b.values())):
            raise AgentFileError(f"{where}: field 'gain_bounds' must be an object of finite "
                                 "numbers")


def upgrade_agent_v1(meta: dict[str, Any], where: str = AGENT_FILE) -> dict[str, Any]:
    """The description of a format-1 ``agent.json`` in format 2: ``mode`` becomes
    ``method`` and ``layout`` (:func:`~uav_attitude_env.agents.constants.split_mode`), the
    recorded ``train_config`` likewise, ``format`` is the current one and
    ``upgraded_from`` names the file's own. Every other field is kept as it is, so the
    agent acts exactly as before. ``meta`` is not modified.

    Raises:
        AgentFileError: ``mode`` missing or unknown, a ``layout`` the mode does not allow,
            a ``method`` field (format 2's) in a format-1 file, or a ``train_config``
            whose mode/layout disagree with the description's.
    """
    if meta.get("format") != AGENT_FORMAT_V1:
        raise AgentFileError(f"{where}: format {meta.get('format')!r} is not "
                             f"{AGENT_FORMAT_V1!r}")
    if "method" in meta:
        raise AgentFileError(f"{where}: field 'method' belongs to format {AGENT_FORMAT!r}, "
                             f"not {AGENT_FORMAT_V1!r} (which records 'mode')")
    mode = _need(meta, "mode", str, where)
    layout = _need(meta, "layout", str, where)
    try:
        method, layout = split_mode(mode, layout)
    except ValueError as e:
        raise AgentFileError(f"{where}: field 'mode'/'layout': {e}") from None
    out = {k: v for k, v in meta.items() if k != "mode"}
    out.update(format=AGENT_FORMAT, upgraded_from=AGENT_FORMAT_V1, method=method,
               layout=layout)
    tc = meta.get("train_config")
    if isinstance(tc, dict) and "mode" in tc:
        if (tc["mode"], tc.get("layout", layout)) != (mode, layout):
            raise AgentFileError(f"{where}: field 'train_config': mode/layout "
                                 f"{tc['mode']!r}/{tc.get('layout')!r} disagree with the "
                                 f"description's {mode!r}/{layout!r}")
        out["train_config"] = {**{k: v for k, v in tc.items() if k != "mode"},
                               "method": method, "layout": layout}
    return out


def check_method_layout(meta: Any, where: str) -> dict[str, Any]:
    """``meta``'s format, method and layout checked, a format-1 description upgraded
    (:func:`upgrade_agent_v1`); returns the format-2 description."""
    if not isinstance(meta, dict) or meta.get("format") not in (AGENT_FORMAT, AGENT_FORMAT_V1):
        got = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise AgentFileError(f"{where}: format {got!r}, expected {AGENT_FORMAT!r} (or the "
                             f"earlier {AGENT_FORMAT_V1!r})")
    if meta["format"] == AGENT_FORMAT_V1:
        meta = upgrade_agent_v1(meta, where)
    elif "mode" in meta:
        raise AgentFileError(f"{where}: field 'mode' belongs to format {AGENT_FORMAT_V1!r}; "
                             f"format {AGENT_FORMAT!r} records 'method' and 'layout'")
    method = _need(meta, "method", str, where)
    if method not in METHODS:
        raise AgentFileError(f"{where}: field 'method': {method!r} not in {list(METHODS)}")
    layout = _need(meta, "layout", str, where)
    if layout not in LAYOUTS:
        raise AgentFileError(f"{where}: field 'layout': {layout!r} not in {list(LAYOUTS)}")
    if layout not in METHOD_LAYOUTS[method]:
        raise AgentFileError(f"{where}: field 'layout': method {method!r} allows "
                             f"{list(METHOD_LAYOUTS[method])}, got {layout!r}")
    tc = meta.get("train_config")
    if isinstance(tc, dict) and ("mode" in tc or any(k in tc and tc[k] != v for k, v in
                                                     (("method", method), ("layout", layout)))):
        raise AgentFileError(f"{where}: field 'train_config': method/layout "
                             f"{tc.get('method')!r}/{tc.get('layout')!r} disagree with the "
                             f"description's {method!r}/{layout!r}")
    return meta


def read_agent(path: str | Path) -> tuple[dict[str, Any], Any, dict[str, Any] | None]:
    """Read an exported agent safely: ``(description, actor module, obs_norm)``.

    ``obs_norm`` is ``{"mean", "var", "clip", "epsilon"}`` (numpy arrays) or None.

    Order of checks (docs/agents.md, "Trust model"): ``agent.json`` (≤ 1 MiB) is validated
    field by field; the tensor shapes are computed from its sizes and their parameter count
    is capped at :data:`MAX_AGENT_PARAMS`; ``policy.pt`` must be no larger than those
    tensors need, an uncompressed zip, loaded with ``weights_only=True``; its names, shapes
    and dtypes (float32 weights, float32/64 normaliser) must match exactly and every value
    be finite. Only then is the network built. Neither file may be a symlink leading out
    of the agent directory.

    Raises:
        FileNotFoundError: no ``agent.json``/``policy.pt`` in ``path``.
        AgentFileError: a malformed, oversized or unsafe file or field, naming the file
            and the field.
    """
    d = Path(path)
    jf = _agent_file(d, AGENT_FILE, MAX_AGENT_JSON_BYTES)
    if not (d / WEIGHTS_FILE).exists() and not (d / WEIGHTS_FILE).is_symlink():
        raise FileNotFoundError(f"agent: {d / WEIGHTS_FILE} not found")
    try:
        meta = read_json(jf)
    except (ValueError, RecursionError) as e:  # bad JSON, bad UTF-8, absurd nesting
        msg = str(e)
        raise AgentFileError(msg if msg.startswith(str(jf)) else
                             f"{jf}: not valid JSON ({type(e).__name__})") from None
    where = str(d / AGENT_FILE)
    meta = check_method_layout(meta, where)
    _need(meta, "policy_id", str, where)
    fs = _need(meta, "frame_stack", int, where)
    if not 1 <= fs <= 64:
        raise AgentFileError(f"{where}: field 'frame_stack' must lie in [1, 64], got {fs}")
    actor = _need(meta, "actor", dict, where)
    if actor.get("kind") is not None:
        return _read_graph_agent(d, meta, actor, where)
    sizes = _need(actor, "sizes", list, f"{where} actor")
    if (len(sizes) < 2 or len(sizes) > 16 or
            not all(isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 65536
                    for n in sizes)):
        raise AgentFileError(f"{where}: field 'actor.sizes' must be 2-16 integers in [1, 65536]")
    act = _need(actor, "activation", str, f"{where} actor")
    outp = _need(actor, "output", str, f"{where} actor")
    if act not in ACTIVATIONS or outp not in OUTPUTS:
        raise AgentFileError(f"{where}: field 'actor.activation'/'actor.output' must be in "
                             f"{list(ACTIVATIONS)} / {list(OUTPUTS)}")
    if sizes[0] % fs:
        raise AgentFileError(f"{where}: actor input {sizes[0]} is not a multiple of "
                             f"frame_stack {fs}")
    norm = meta.get("obs_norm")
    if norm is not None:
        if not isinstance(norm, dict):
            raise AgentFileError(f"{where}: field 'obs_norm' must be an object or null")
        for k in ("clip", "epsilon"):
            v = _need(norm, k, (int, float), f"{where} obs_norm")
            if not (math.isfinite(v) and v > 0):
                raise AgentFileError(f"{where}: field 'obs_norm.{k}' must be finite and > 0")
    _check_description(meta, where)
    width = sizes[0] // fs
    expect = expected_tensors(sizes, width if norm is not None else None)
    params = sum(math.prod(shape) for shape, _ in expect.values())
    if params > MAX_AGENT_PARAMS:
        raise AgentFileError(f"{where}: field 'actor.sizes' {sizes} declares {params:,} "
                             f"parameters, more than the {MAX_AGENT_PARAMS:,} allowed")
    tensors = _load_tensors(d, expect)
    wf = d / WEIGHTS_FILE
    obs_norm = None
    if norm is not None:
        mean = tensors["obs_norm.mean"].double().numpy().copy()
        var = tensors["obs_norm.var"].double().numpy().copy()
        if not np.all(var >= 0):
            raise AgentFileError(f"{wf}: tensor 'obs_norm.var' must be >= 0")
        obs_norm = {"mean": mean, "var": var, "clip": float(norm["clip"]),
                    "epsilon": float(norm["epsilon"])}
    module = make_mlp_actor(sizes, act, outp)
    module.load_state_dict({k: tensors[k] for k in expect if k.startswith("net.")})
    module.eval()
    return meta, module, obs_norm


def _read_graph_agent(d: Path, meta: dict, actor: dict, where: str
                      ) -> tuple[dict[str, Any], Any, None]:
    """The graph actor of ``agent.json`` (``actor.kind == "graph"``,
    :mod:`~uav_attitude_env.agents.graph_policy`), checked as :func:`read_agent` checks an
    MLP: description, declared size, then the tensors."""
    from uav_attitude_env.agents.graph_policy import (
        GRAPH_KIND,
        check_graph_spec,
        expected_graph_tensors,
        make_graph_net,
    )

    if actor["kind"] != GRAPH_KIND:
        raise AgentFileError(f"{where}: field 'actor.kind': {actor['kind']!r} is not "
                             f"{GRAPH_KIND!r}")
    if meta["frame_stack"] != 1 or meta.get("obs_norm") is not None:
        raise AgentFileError(f"{where}: a graph actor has frame_stack 1 and obs_norm null "
                             "(it normalises its own features)")
    check_graph_spec(actor, where)
    _check_description(meta, where)
    expect = expected_graph_tensors(actor)
    tensors = _load_tensors(d, expect, where, field="actor.link/actor.head")
    for k in expect:
        if k.endswith(".var") and not bool((tensors[k] >= 0).all()):
            raise AgentFileError(f"{d / WEIGHTS_FILE}: tensor {k!r} must be >= 0")
    net = make_graph_net(actor)
    net.load_tensors(tensors)
    net.eval()
    return meta, net, None


def _load_tensors(d: Path, expect: dict[str, tuple[tuple[int, ...], tuple[Any, ...]]],
                  where: str | None = None, field: str = "actor.sizes") -> dict[str, Any]:
    """``policy.pt`` of agent directory ``d``, refused unless it holds exactly the
    ``expect``-ed dense, finite tensors; the declared parameter count is capped at
    :data:`MAX_AGENT_PARAMS` before the file is opened."""
    torch = torch_module()
    params = sum(math.prod(shape) for shape, _ in expect.values())
    if where is not None and params > MAX_AGENT_PARAMS:
        raise AgentFileError(f"{where}: field {field!r} declares {params:,} parameters, more "
                             f"than the {MAX_AGENT_PARAMS:,} allowed")
    data_bytes = sum(math.prod(s) * 8 for s, _ in expect.values())  # float64 at most
    wf = _agent_file(d, WEIGHTS_FILE, data_bytes + _WEIGHTS_SLACK)
    _check_weights_archive(wf, data_bytes)
    try:
        tensors = torch.load(wf, map_location="cpu", weights_only=True, mmap=True)
    except Exception as e:  # noqa: BLE001 - any failure is a refusal naming the file
        raise AgentFileError(f"{wf}: refused: not a plain tensor file "
                             f"(torch.load(weights_only=True): {type(e).__name__}: "
                             f"{(str(e).splitlines() or [''])[0][:200]})") from None
    if not isinstance(tensors, dict) or not all(
            isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in tensors.items()):
        raise AgentFileError(f"{wf}: expected a dict of named tensors")
    if set(tensors) != set(expect):
        raise AgentFileError(f"{wf}: tensors {sorted(tensors)[:20]} do not match the "
                             f"description (expected {sorted(expect)})")
    for k, (shape, dtypes) in expect.items():
        t = tensors[k]
        if t.layout != torch.strided or t.dtype not in dtypes:
            raise AgentFileError(f"{wf}: tensor {k!r} is {t.dtype} ({t.layout}), expected "
                                 f"dense {' or '.join(str(x) for x in dtypes)}")
        if tuple(t.shape) != shape:
            raise AgentFileError(f"{wf}: tensor {k!r} has shape {tuple(t.shape)}, "
                                 f"expected {shape}")
        if not torch.isfinite(t).all():
            raise AgentFileError(f"{wf}: tensor {k!r} contains NaN or inf")
    return tensors
