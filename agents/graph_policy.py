"""A graph-aware shared policy: per-link encoder, weighted mean pooling, any N and in-degree.

Each follower runs the same network on its own observation row (docs/communication.md §4):

* the 21 compiled entries, with the neighbour sums (entries 13–18,
  ``Σ_j a_ij vec(Q_j*⊙Q_i)`` and ``Σ_j a_ij(ω_i − R ω_j)``) divided by the in-degree
  ``Σ_j a_ij`` (entry 20): the **weighted mean** over in-neighbours, which does not change
  when every weight is scaled or when more neighbours agree; the pinning and the in-degree
  themselves enter only as indicators ``b_i > 0`` and ``Σ_j a_ij > 0``;
* if the scenario has a communication block: ``own_attitude4, own_rate3, leader_mask,
  leader_age, leader_packet10`` (19 entries) and K per-link slots
  ``[mask, a_ij, age, relatt3, relrate3, msg M]``; each slot's ``[relatt3, relrate3, age,
  msg]`` goes through one link encoder (an MLP, the same for every link), and the
  encodings are averaged with weights ``mask·a_ij`` (a GNN's mean aggregation, Hamilton
  et al. 2017; with no link in force the pooled vector is 0);
* without a communication block (the 21 entries alone) the own/leader part and the pooled
  vector are 0 and a presence flag says so.

The head MLP maps ``[core 21, own/leader 19 · present, present, pooled H, any-link]`` to
the ``3 + M`` actions (torque fractions, then the message). Nothing depends on N or K, so
one set of weights runs on any graph. Every feature group is normalised with running mean
and variance (VecNormalize's formula, clip 10) held as tensors of the network.

Saved in the safe agent format (``agent.json`` + ``policy.pt``, docs/agents.md): the
actor description is ``{"kind": "graph", "message_dim", "link", "head", "activation",
"output"}`` and the tensors (``link.<2k>.weight`` …, ``head.<2k>.weight`` …,
``norm.<group>.mean``/``var``) are computed from it alone and checked exactly as an MLP
actor's are (:func:`~uav_attitude_env.agents.saved.format.read_agent`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from uav_attitude_env.agents.saved.common import AgentFileError, RunningNorm, run_one_thread

__all__ = ["GRAPH_KIND", "CORE_DIM", "OWN_LEADER_DIM", "SLOT_BASE", "link_features_dim",
           "head_input_dim", "slots_of", "make_graph_net", "graph_spec", "expected_graph_tensors",
           "check_graph_spec", "GraphNorm", "GraphPredictor"]

GRAPH_KIND = "graph"
#: compiled entries (docs/environment.md) and the communication block's fixed part
CORE_DIM = 21
OWN_LEADER_DIM = 19
#: entries of a link slot before its message: mask, a_ij, age, relatt3, relrate3
SLOT_BASE = 9
NORM_CLIP = 10.0
NORM_EPS = 1e-8
_GROUPS = ("core", "ol", "link")


def link_features_dim(message_dim: int) -> int:
    """Inputs of the link encoder: ``relatt3, relrate3, age, msg M``."""
    return 7 + int(message_dim)


def head_input_dim(link_width: int) -> int:
    """Inputs of the head: core 21, own/leader 19, present, pooled H, any-link."""
    return CORE_DIM + OWN_LEADER_DIM + 1 + int(link_width) + 1


def slots_of(width: int, message_dim: int) -> int | None:
    """K, the link slots of an observation row of ``width`` entries (None: no
    communication block, the 21 compiled entries alone).

    Raises:
        ValueError: ``width`` fits neither layout.
    """
    if width == CORE_DIM:
        return None
    per = SLOT_BASE + int(message_dim)
    rest = width - CORE_DIM - OWN_LEADER_DIM
    if rest < 0 or rest % per:
        raise ValueError(f"observation: {width} entries per follower is not 21 + 19 + K·{per} "
                         f"(a communication block with message_dim {message_dim})")
    return rest // per


def _features(torch, x, message_dim: int):
    """``(core (R,21), ol (R,19), present (R,1), links (R,K,7+M), w (R,K))`` of rows ``x``."""
    R, D = x.shape
    K = slots_of(D, message_dim)
    deg = x[:, 20:21]
    has_nb = (deg > 0).to(x.dtype)
    inv = has_nb / torch.where(deg > 0, deg, torch.ones_like(deg))
    core = torch.cat([x[:, :13], x[:, 13:19] * inv, (x[:, 19:20] > 0).to(x.dtype), has_nb], 1)
    if K is None:
        z = x.new_zeros
        return (core, z((R, OWN_LEADER_DIM)), z((R, 1)),
                z((R, 0, link_features_dim(message_dim))), z((R, 0)))
    ol = x[:, CORE_DIM:CORE_DIM + OWN_LEADER_DIM]
    s = x[:, CORE_DIM + OWN_LEADER_DIM:].reshape(R, K, SLOT_BASE + message_dim)
    links = torch.cat([s[..., 3:9], s[..., 2:3], s[..., 9:]], -1)
    return core, ol, x.new_ones((R, 1)), links, s[..., 0] * s[..., 1]


def graph_spec(message_dim: int, link: list[int], head: list[int], activation: str = "tanh",
               output: str = "clip") -> dict[str, Any]:
    """The actor description of ``agent.json`` for a graph network."""
    return {"kind": GRAPH_KIND, "message_dim": int(message_dim), "link": list(link),
            "head": list(head), "activation": activation, "output": output}


def check_graph_spec(spec: dict[str, Any], where: str) -> None:
    """Refuse a malformed graph actor description (``AgentFileError`` naming the field)."""
    M = spec.get("message_dim")
    if isinstance(M, bool) or not isinstance(M, int) or not 0 <= M <= 4096:
        raise AgentFileError(f"{where}: field 'actor.message_dim' must be an integer in "
                             f"[0, 4096], got {M!r}")
    for name in ("link", "head"):
        sz = spec.get(name)
        if (not isinstance(sz, list) or not 2 <= len(sz) <= 16 or
                not all(isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 65536
                        for n in sz)):
            raise AgentFileError(f"{where}: field 'actor.{name}' must be 2-16 integers in "
                                 "[1, 65536]")
    if spec["link"][0] != link_features_dim(M):
        raise AgentFileError(f"{where}: field 'actor.link' starts with {spec['link'][0]}, "
                             f"the link features of message_dim {M} are {link_features_dim(M)}")
    if spec["head"][0] != head_input_dim(spec["link"][-1]):
        raise AgentFileError(f"{where}: field 'actor.head' starts with {spec['head'][0]}, "
                             f"expected {head_input_dim(spec['link'][-1])}")
    if spec.get("activation") not in ("tanh", "relu") or spec.get("output") not in ("clip",
                                                                                  "tanh", "none"):
        raise AgentFileError(f"{where}: field 'actor.activation'/'actor.output' must be in "
                             "['tanh', 'relu'] / ['clip', 'tanh', 'none']")


def expected_graph_tensors(spec: dict[str, Any]) -> dict[str, tuple[tuple[int, ...], tuple]]:
    """``{name: (shape, dtypes)}`` of a graph actor's tensors, from its description alone."""
    import torch

    out: dict[str, tuple[tuple[int, ...], tuple]] = {}
    for name in ("link", "head"):
        sz = spec[name]
        for k in range(len(sz) - 1):
            out[f"{name}.{2 * k}.weight"] = ((sz[k + 1], sz[k]), (torch.float32,))
            out[f"{name}.{2 * k}.bias"] = ((sz[k + 1],), (torch.float32,))
    for g, w in zip(_GROUPS, (CORE_DIM, OWN_LEADER_DIM, spec["link"][0])):
        for s in ("mean", "var"):
            out[f"norm.{g}.{s}"] = ((w,), (torch.float32,))
    return out


def make_graph_net(spec: dict[str, Any]):
    """The network of a graph actor description (:func:`graph_spec`).

    ``raw(x)`` maps observation rows ``(R, D)`` (any D of :func:`slots_of`) to the
    pre-output ``(R, head[-1])``; ``forward`` applies the output (``clip`` to [−1, 1],
    ``tanh``, or ``none`` for a critic)."""
    import torch

    M = int(spec["message_dim"])
    act = torch.nn.Tanh if spec["activation"] == "tanh" else torch.nn.ReLU

    def mlp(sz: list[int], last_act: bool):
        layers: list[Any] = []
        for k in range(len(sz) - 1):
            layers.append(torch.nn.Linear(sz[k], sz[k + 1]))
            if k < len(sz) - 2 or last_act:
                layers.append(act())
        return torch.nn.Sequential(*layers)

    class GraphNet(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.spec = dict(spec)
            self.message_dim = M
            self.link = mlp(spec["link"], True)
            self.head = mlp(spec["head"], False)
            for g, w in zip(_GROUPS, (CORE_DIM, OWN_LEADER_DIM, spec["link"][0])):
                self.register_buffer(f"norm_{g}_mean", torch.zeros(w))
                self.register_buffer(f"norm_{g}_var", torch.ones(w))

        def _n(self, g: str, v):
            m, s = getattr(self, f"norm_{g}_mean"), getattr(self, f"norm_{g}_var")
            return ((v - m) / torch.sqrt(s + NORM_EPS)).clamp(-NORM_CLIP, NORM_CLIP)

        def features(self, x):
            return _features(torch, x, M)

        def raw(self, x):
            core, ol, present, links, w = _features(torch, x, M)
            R = x.shape[0]
            if links.shape[1]:
                h = self.link(self._n("link", links))
                wsum = w.sum(1, keepdim=True)
                pooled = (h * w[..., None]).sum(1) / torch.where(wsum > 0, wsum,
                                                                 torch.ones_like(wsum))
                any_link = (wsum > 0).to(x.dtype)
            else:
                pooled = x.new_zeros((R, spec["link"][-1]))
                any_link = x.new_zeros((R, 1))
            z = torch.cat([self._n("core", core), self._n("ol", ol) * present, present, pooled,
                           any_link], 1)
            return self.head(z)

        def forward(self, x):
            y = self.raw(x)
            if spec["output"] == "tanh":
                return torch.tanh(y)
            return torch.clamp(y, -1.0, 1.0) if spec["output"] == "clip" else y

        def export_tensors(self) -> dict[str, Any]:
            """The tensors of :func:`expected_graph_tensors` (buffers renamed)."""
            out = {f"link.{k}": v for k, v in self.link.state_dict().items()}
            out.update({f"head.{k}": v for k, v in self.head.state_dict().items()})
            for g in _GROUPS:
                out[f"norm.{g}.mean"] = getattr(self, f"norm_{g}_mean").detach().clone()
                out[f"norm.{g}.var"] = getattr(self, f"norm_{g}_var").detach().clone()
            return out

        def load_tensors(self, t: dict[str, Any]) -> None:
            self.link.load_state_dict({k[5:]: v for k, v in t.items() if k.startswith("link.")})
            self.head.load_state_dict({k[5:]: v for k, v in t.items() if k.startswith("head.")})
            with torch.no_grad():
                for g in _GROUPS:
                    getattr(self, f"norm_{g}_mean").copy_(t[f"norm.{g}.mean"])
                    getattr(self, f"norm_{g}_var").copy_(t[f"norm.{g}.var"])

    return GraphNet()


class GraphNorm:
    """Running statistics of the three feature groups (core rows, own/leader rows where a
    communication block is present, link rows where a link is in force), copied into the
    networks between updates so that a rollout and its update see the same inputs."""

    def __init__(self, message_dim: int) -> None:
        self.M = int(message_dim)
        self.norms = {g: RunningNorm(w, NORM_CLIP, NORM_EPS) for g, w in
                      zip(_GROUPS, (CORE_DIM, OWN_LEADER_DIM, link_features_dim(message_dim)))}

    def update(self, x: NDArray) -> None:
        import torch

        core, ol, present, links, w = (t.numpy() for t in _features(
            torch, torch.from_numpy(np.asarray(x, np.float64)), self.M))
        self.norms["core"].update(core)
        if present.any():
            self.norms["ol"].update(ol[present[:, 0] > 0])
        live = links[w > 0]
        if len(live):
            self.norms["link"].update(live)

    def load_into(self, *nets: Any) -> None:
        import torch

        with torch.no_grad():
            for net in nets:
                for g, n in self.norms.items():
                    getattr(net, f"norm_{g}_mean").copy_(torch.as_tensor(n.mean))
                    getattr(net, f"norm_{g}_var").copy_(torch.as_tensor(n.var))


class GraphPredictor:
    """``x (rows, D) → actions (rows, 3 + M)`` of a loaded graph actor, for any D of
    :func:`slots_of` (one intra-op torch thread, as :class:`ActorPredictor`)."""

    def __init__(self, net: Any) -> None:
        self.net = net
        self.message_dim = int(net.message_dim)
        self.action_dim = int(net.spec["head"][-1])

    def __call__(self, x: Any) -> NDArray[np.float64]:
        import torch

        x = np.asarray(x, dtype=np.float32)
        slots_of(x.shape[1], self.message_dim)  # a clear error for a foreign layout
        return run_one_thread(self.net, torch.from_numpy(x))
