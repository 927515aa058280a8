"""The task: what each follower observes, the named reward terms and their weights, episode end.

This module is the one place where the observation layout and the reward terms are
defined. :data:`DEFAULT_TASK` lists them as data (:class:`ObsEntry`, :class:`RewardTerm`);
everything else reads it: the compiled kernels below (column offsets are module constants
taken from it), both env forms (spaces, ``infos["reward/<term>"]``), the
:class:`RewardWeights` dataclass of :class:`~uav_attitude_env.scenario.Scenario`, the
controllers' observation indices, and the manual tables (:func:`markdown_tables`).

**Adding a reward term** is one :class:`RewardTerm` in :data:`DEFAULT_TASK` plus the line
of :func:`features_rows` that writes its column (``terms[e, i, _T_<NAME>]``): its weight
becomes a field of :class:`RewardWeights` (default ``RewardTerm.weight``), and it appears
in the reward, the infos and the docs. **Adding an observation entry** is one
:class:`ObsEntry` plus the kernel line writing ``o[_O_<NAME> + k]``. Without touching the
kernels, :meth:`Task.extend` builds a task with extra entries and terms computed by
vectorised Python functions (``compute(ctx) -> array``, see :class:`TaskContext`);
``parallel_env(..., task=...)`` runs it.

Reward of follower *i* at a step: ``r_i = −control_dt · Σ_k w_k c_k`` over the per-step
terms (so returns do not depend on the control rate). On the step an episode diverges
(non-finite state or a rate component above ``max_rate``) the per-step terms are dropped
and each follower is charged ``w_divergence · π² · (horizon − t)``, ``t`` the start of that
step: a 180° error for the rest of the episode, so ending an episode early never pays and
the reward is finite whatever the state.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numba import njit
from numpy.typing import NDArray

from uav_attitude_env.quaternion import qangle, qconjmul, qrot

__all__ = [
    "ObsEntry",
    "RewardTerm",
    "Task",
    "TaskContext",
    "DEFAULT_TASK",
    "RewardWeights",
    "OBS_DIM",
    "OBS_SLICES",
    "REWARD_TERMS",
    "features",
    "markdown_tables",
]

# ======================================================================================
# Definitions
# ======================================================================================

#: how an observation bound (the float32 Box's ``high``) follows from the scenario:
#: ``degree`` = 1 + the largest in-degree (N for randomized graphs), ``rate`` = 4·max_rate
BOUNDS: dict[str, Callable[[float, float], float]] = {
    "unit": lambda deg, rate: 1.0,
    "rate": lambda deg, rate: rate,
    "degree": lambda deg, rate: deg,
    "degree*rate": lambda deg, rate: deg * rate,
    "10": lambda deg, rate: 10.0,
    "10*degree": lambda deg, rate: 10.0 * deg,
}


@dataclass(frozen=True)
class ObsEntry:
    """One named block of the per-follower observation vector.

    Attributes:
        name: identifier (``OBS_SLICES[name]``).
        size: number of float32 entries.
        meaning: formula, for the manual.
        frame: ``"body"``, ``"body rel. leader"`` or ``"–"``.
        unit: SI unit or ``"–"``.
        bound: the Box bound: a key of :data:`BOUNDS`, a number, or ``f(degree, rate)``.
        compute: ``None`` for entries a compiled kernel writes; else
            ``compute(ctx: TaskContext) -> (B, N, size)`` (extension entries).
        written_by: ``"kernel"`` (the task kernel) or ``"communication"`` (the
            communication stage, :mod:`uav_attitude_env.transmission`).
    """

    name: str
    size: int
    meaning: str
    frame: str
    unit: str
    bound: str | float | Callable[[float, float], float] = "unit"
    compute: Callable[[TaskContext], NDArray] | None = None
    written_by: Literal["kernel", "communication"] = "kernel"

    def high(self, degree: float, rate: float) -> float:
        b = self.bound
        if isinstance(b, str):
            return float(BOUNDS[b](degree, rate))
        if callable(b):
            return float(b(degree, rate))
        return float(b)


@dataclass(frozen=True)
class RewardTerm:
    """One named term (≥ 0) of the reward.

    Attributes:
        name: identifier: the :class:`RewardWeights` field and ``infos["reward/<name>"]``.
        weight: default weight ``w_k``.
        meaning: formula, for the manual.
        unit: unit of the unweighted term.
        kind: ``"step"`` (charged every step, times ``−control_dt``) or ``"terminal"``
            (the divergence charge).
        compute: ``None`` for terms the compiled kernels write; else
            ``compute(ctx: TaskContext) -> (B, N)`` evaluated on the true state after the
            step (extension terms).
    """

    name: str
    weight: float
    meaning: str
    unit: str
    kind: Literal["step", "terminal"] = "step"
    compute: Callable[[TaskContext], NDArray] | None = None


@dataclass(frozen=True)
class TaskContext:
    """What an extension term or entry may read, for B envs of N followers.

    Attributes:
        attitude: ``(B, N, 4)`` follower attitudes (measured for observations, true for
            reward terms), scalar-last.
        angular_velocity: ``(B, N, 3)`` body rates, rad/s, same convention.
        leader_attitude: ``(B, 4)``; leader_rate / leader_acceleration: ``(B, 3)`` in the
            leader frame, rad/s and rad/s².
        adjacency: ``(B, N, N)``; pinning: ``(B, N)``.
        torque: ``(B, N, 3)`` applied torque of the step, N·m (zeros at reset).
        torque_limit: ``(B, 3)`` N·m.
        obs: ``(B, N, D)`` float64 observations of the compiled entries.
    """

    attitude: NDArray
    angular_velocity: NDArray
    leader_attitude: NDArray
    leader_rate: NDArray
    leader_acceleration: NDArray
    adjacency: NDArray
    pinning: NDArray
    torque: NDArray
    torque_limit: NDArray
    obs: NDArray


@dataclass(frozen=True)
class Task:
    """Observation layout and reward terms (see the module docstring).

    Attributes:
        observation: the per-follower entries, in vector order.
        reward_terms: the named terms; exactly one is ``kind="terminal"`` (divergence).
    """

    observation: tuple[ObsEntry, ...]
    reward_terms: tuple[RewardTerm, ...]

    def __post_init__(self) -> None:
        names = [e.name for e in self.observation]
        terms = [t.name for t in self.reward_terms]
        for what, lst in (("observation entry", names), ("reward term", terms)):
            dup = sorted({n for n in lst if lst.count(n) > 1})
            if dup:
                raise ValueError(f"task: duplicate {what} name(s) {dup}")
        for e in self.observation:
            if int(e.size) != e.size or e.size < 1:
                raise ValueError(f"task: observation entry {e.name!r}: size must be >= 1")
        terminal = [t.name for t in self.reward_terms if t.kind == "terminal"]
        if terminal != ["divergence"]:
            raise ValueError(f"task: needs exactly one terminal term 'divergence', got {terminal}")
        for t in self.reward_terms:
            if t.kind not in ("step", "terminal"):
                raise ValueError(f"task: reward term {t.name!r}: kind must be 'step' or "
                                 f"'terminal', got {t.kind!r}")
            if not (np.isfinite(t.weight) and t.weight >= 0):
                raise ValueError(f"task: reward term {t.name!r}: weight must be finite >= 0")
        # derived layout, computed once (the env reads these on every step)
        slices, k = {}, 0
        for e in self.observation:
            slices[e.name] = slice(k, k + e.size)
            k += e.size
        object.__setattr__(self, "_slices", slices)
        object.__setattr__(self, "_dim", k)
        object.__setattr__(self, "_step", tuple(t for t in self.reward_terms if t.kind == "step"))
        object.__setattr__(self, "_ext", any(e.compute is not None for e in self.observation)
                           or any(t.compute is not None for t in self.reward_terms))

    # ------------------------------------------------------------------ layout
    @property
    def obs_dim(self) -> int:
        """Length of the per-follower observation vector."""
        return self._dim

    @property
    def obs_slices(self) -> dict[str, slice]:
        """``{entry name: slice}`` into the observation vector."""
        return dict(self._slices)

    @property
    def step_terms(self) -> tuple[RewardTerm, ...]:
        """The per-step terms, in column order of ``terms``."""
        return self._step

    @property
    def term_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.reward_terms)

    def weight_vector(self, weights: Any) -> NDArray[np.float64]:
        """Weights of the per-step terms (column order of ``terms``) from a :class:`RewardWeights`.

        A term that ``weights`` does not have (an extension term) uses its default.
        """
        return np.array([float(getattr(weights, t.name, t.weight)) for t in self.step_terms])

    def divergence_weight(self, weights: Any) -> float:
        t = next(t for t in self.reward_terms if t.kind == "terminal")
        return float(getattr(weights, t.name, t.weight))

    def observation_high(self, degree: float, max_rate: float) -> NDArray[np.float32]:
        """The float32 Box bound per entry, for max in-degree + 1 ``degree`` and ``max_rate``."""
        hi = np.concatenate([np.full(e.size, e.high(degree, 4.0 * max_rate))
                             for e in self.observation])
        return hi.astype(np.float32)

    # ------------------------------------------------------------------ extension
    def check_runnable(self) -> None:
        """Raise ``ValueError`` unless the compiled kernels can run this task: its first
        entries and per-step terms are :data:`DEFAULT_TASK`'s compiled ones, in order, and
        every further one has a ``compute`` function."""
        d, k = DEFAULT_TASK.observation, DEFAULT_TASK.step_terms
        if self.observation[:len(d)] != d:
            raise ValueError("task: the observation must start with DEFAULT_TASK's compiled "
                             f"entries {[e.name for e in d]}; add entries with Task.extend")
        if self.step_terms[:len(k)] != k:
            raise ValueError("task: the per-step terms must start with DEFAULT_TASK's "
                             f"{[t.name for t in k]}; add terms with Task.extend")
        rest = self.observation[len(d):]
        while rest and rest[0].written_by == "communication":
            rest = rest[1:]
        for x in (*rest, *self.step_terms[len(k):]):
            if x.compute is None:
                raise ValueError(f"task: {x.name!r} has no compute function and is not "
                                 "written by the compiled kernel")

    def extend(self, observation: tuple[ObsEntry, ...] = (),
               reward_terms: tuple[RewardTerm, ...] = ()) -> Task:
        """This task plus extension entries/terms (each with a ``compute`` function),
        appended after the compiled ones."""
        for x in (*observation, *reward_terms):
            if x.compute is None:
                raise ValueError(f"task.extend: {x.name!r} needs a compute function (entries "
                                 "without one are written by the compiled kernel)")
        return Task(self.observation + tuple(observation),
                    self.reward_terms + tuple(t for t in reward_terms))

    def with_weights(self, weights: Mapping[str, float]) -> Task:
        """This task with the default weights of the named terms replaced (the weights of
        the compiled terms are the scenario's :class:`RewardWeights`; this is how an
        extension term's weight is set).

        Raises:
            ValueError: an unknown term name or a weight that is not finite and >= 0.
        """
        unknown = sorted(set(weights) - set(self.term_names))
        if unknown:
            raise ValueError(f"reward_weights: unknown term(s) {unknown}; the task's terms "
                             f"are {list(self.term_names)}")
        for k, v in weights.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    np.isfinite(v) and 0 <= v <= 1e6):
                raise ValueError(f"reward_weights.{k}: must be a number in [0, 1e6], got {v!r}")
        terms = tuple(dataclasses.replace(t, weight=float(weights[t.name]))
                      if t.name in weights else t for t in self.reward_terms)
        return Task(self.observation, terms)

    def with_communication(self, entries: tuple[ObsEntry, ...]) -> Task:
        """This task with the communication block ``entries`` placed right after the
        compiled entries (before any extension entries); a task that already has a
        communication block gets it replaced."""
        d = len(DEFAULT_TASK.observation)
        rest = tuple(e for e in self.observation[d:] if e.written_by != "communication")
        return Task(self.observation[:d] + tuple(entries) + rest, self.reward_terms)

    def fill_extensions(self, ctx_obs: TaskContext | None, ctx_terms: TaskContext | None,
                        obs: NDArray, terms: NDArray) -> None:
        """Write the extension entries into ``obs (B,N,D)`` and terms into ``terms (B,N,K)``."""
        sl = self.obs_slices
        if ctx_obs is not None:
            for e in self.observation:
                if e.compute is not None:
                    obs[..., sl[e.name]] = np.asarray(e.compute(ctx_obs)).reshape(
                        obs.shape[:2] + (e.size,))
        if ctx_terms is not None:
            for c, t in enumerate(self.step_terms):
                if t.compute is not None:
                    terms[..., c] = np.asarray(t.compute(ctx_terms)).reshape(terms.shape[:2])

    @property
    def has_extensions(self) -> bool:
        """True if some entry or term is computed by a Python ``compute`` function."""
        return self._ext


#: The benchmark's task. Observation of follower *i*: only what it may know in the
#: paper's information structure (the leader state is broadcast; in-neighbours, a_ij > 0,
#: transmit their own attitude and rate). See docs/spec.md §B.3 for the error definitions.
DEFAULT_TASK = Task(
    observation=(
        ObsEntry("attitude_error", 4, "attitude error `Q̃_i = Q_d* ⊙ Q_i`, scalar-last "
                 "`[x, y, z, w]`", "body rel. leader", "–", "unit"),
        ObsEntry("rate_error", 3, "rate error `ω̃_i = ω_i − R(Q̃_i) ω_d`", "body", "rad/s", "rate"),
        ObsEntry("leader_rate", 3, "leader rate `R(Q̃_i) ω_d`", "body", "rad/s", "rate"),
        ObsEntry("leader_acceleration", 3, "leader acceleration `R(Q̃_i) ω̇_d`", "body",
                 "rad/s²", "rate"),
        ObsEntry("neighbour_attitude", 3, "`Σ_j a_ij vec(Q_j* ⊙ Q_i)` (scalar part ≥ 0): "
                 "attitude disagreement with in-neighbours", "body", "–", "degree"),
        ObsEntry("neighbour_rate", 3, "`Σ_j a_ij (ω_i − R(Q_j* ⊙ Q_i) ω_j)`: rate "
                 "disagreement with in-neighbours", "body", "rad/s", "degree*rate"),
        ObsEntry("pinning", 1, "leader pinning weight `b_i`", "–", "–", "10"),
        ObsEntry("in_degree", 1, "in-degree `Σ_j a_ij`", "–", "–", "10*degree"),
    ),
    reward_terms=(
        RewardTerm("attitude", 1.0, "`θ_i²`, error angle to the leader", "rad²"),
        RewardTerm("rate", 0.1, "`‖ω̃_i‖²`", "rad²/s²"),
        RewardTerm("effort", 0.01, "`‖u_i / u_max‖²`", "–"),
        RewardTerm("disagreement", 0.1, "`Σ_j a_ij θ_ij²`, relative angle to in-neighbours",
                   "rad²"),
        RewardTerm("attitude_abs", 0.0, "`θ_i`: linear in the error, so it keeps pulling "
                   "near the target where `θ_i²` flattens (off by default; RL recipes use it)",
                   "rad"),
        RewardTerm("divergence", 1.0, "`π²·(horizon − t)`, charged once on the diverging step",
                   "rad²·s", kind="terminal"),
    ),
)

OBS_DIM = DEFAULT_TASK.obs_dim
#: Named slices of the per-follower observation vector.
OBS_SLICES: dict[str, slice] = DEFAULT_TASK.obs_slices
REWARD_TERMS: tuple[str, ...] = DEFAULT_TASK.term_names

# column offsets the compiled kernels use (numba freezes module globals at compile time)
_O_ATT = OBS_SLICES["attitude_error"].start
_O_RATE = OBS_SLICES["rate_error"].start
_O_LRATE = OBS_SLICES["leader_rate"].start
_O_LACC = OBS_SLICES["leader_acceleration"].start
_O_NATT = OBS_SLICES["neighbour_attitude"].start
_O_NRATE = OBS_SLICES["neighbour_rate"].start
_O_PIN = OBS_SLICES["pinning"].start
_O_DEG = OBS_SLICES["in_degree"].start
_STEP = [t.name for t in DEFAULT_TASK.step_terms]
_T_ATT = _STEP.index("attitude")
_T_RATE = _STEP.index("rate")
_T_EFF = _STEP.index("effort")
_T_DIS = _STEP.index("disagreement")
_T_ABS = _STEP.index("attitude_abs")


def _weights_post_init(self) -> None:
    for f in dataclasses.fields(self):
        v = getattr(self, f.name)
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
            raise ValueError(f"reward_weights.{f.name}: must be a number, got {v!r}")
        if not (np.isfinite(v) and 0 <= v <= 1e6):
            raise ValueError(f"reward_weights.{f.name}: must be finite and in [0, 1e6], got {v}")
        object.__setattr__(self, f.name, float(v))


#: Weights of the named reward terms: one float field per term of :data:`DEFAULT_TASK`,
#: defaulting to ``RewardTerm.weight`` (reward = −dt·Σ w_k·term_k, plus the divergence charge).
RewardWeights = dataclasses.make_dataclass(
    "RewardWeights",
    [(t.name, float, field(default=t.weight)) for t in DEFAULT_TASK.reward_terms],
    frozen=True,
    namespace={"__post_init__": _weights_post_init,
               "__doc__": "Weights of the task's reward terms (see uav_attitude_env.task). "
                          "Fields: " + ", ".join(f"{t.name} ({t.unit}, default {t.weight:g})"
                                                 for t in DEFAULT_TASK.reward_terms) + "."},
)
RewardWeights.__module__ = __name__  # picklable as uav_attitude_env.task.RewardWeights


def markdown_tables(task: Task = DEFAULT_TASK) -> dict[str, str]:
    """The manual's observation and reward tables, generated from ``task``."""
    rows = ["| index | meaning | frame | unit |", "|---|---|---|---|"]
    for e in task.observation:
        s = task.obs_slices[e.name]
        idx = f"{s.start}" if e.size == 1 else f"{s.start}–{s.stop - 1}"
        rows.append(f"| {idx} | {e.meaning} | {e.frame} | {e.unit} |")
    terms = ["| term | weight (default) | value | unit |", "|---|---|---|---|"]
    for t in task.reward_terms:
        terms.append(f"| `{t.name}` | {t.weight:g} | {t.meaning} | {t.unit} |")
    return {"observation": "\n".join(rows), "reward": "\n".join(terms)}


# ======================================================================================
# Compiled kernels
# ======================================================================================


@njit(cache=True, error_model="numpy")
def features_rows(Q, W, Qd, wd, wdd, A, b, obs, terms):
    """Observations ``(B, N, D)`` and the state columns of ``terms (B, N, K)``.

    Q ``(B,N,4)``, W ``(B,N,3)`` body rates, Qd ``(B,4)``, wd/wdd ``(B,3)`` leader frame,
    A ``(B,N,N)``, b ``(B,N)``. Writes the compiled entries and the attitude, rate,
    disagreement and attitude_abs columns; effort is written by :func:`outputs_rows`.
    """
    _features(Q, W, Qd, wd, wdd, A, b, obs, terms, True)


@njit(cache=True, error_model="numpy")
def term_rows(Q, W, Qd, wd, A, terms):
    """The state terms columns of :func:`features_rows` alone (the same numbers), for a
    step whose observations are formed elsewhere (the communication stage)."""
    _features(Q, W, Qd, wd, wd, A, A[:, 0], terms[:, :, :0], terms, False)


@njit(inline="always", cache=True, error_model="numpy")
def _features(Q, W, Qd, wd, wdd, A, b, obs, terms, with_obs):
    """:func:`features_rows`; ``with_obs=False``: the reward terms only (``obs (B, N, 0)``)."""
    B, N = Q.shape[0], Q.shape[1]
    w = np.empty(14)  # scratch vectors, views of one allocation
    qe, qij, v, r = w[0:4], w[4:8], w[8:11], w[11:14]
    for e in range(B):
        for i in range(N):
            o = obs[e, i]
            qconjmul(Qd[e], Q[e, i], qe)  # eq. (4) corrected (erratum E9)
            qrot(qe, wd[e], v)
            for k in range(3):
                r[k] = W[e, i, k] - v[k]
            if with_obs:
                for k in range(4):
                    o[_O_ATT + k] = qe[k]
                for k in range(3):
                    o[_O_LRATE + k] = v[k]
                    o[_O_RATE + k] = r[k]
                qrot(qe, wdd[e], v)
                for k in range(3):
                    o[_O_LACC + k] = v[k]
                for k in range(3):
                    o[_O_NATT + k] = 0.0
                    o[_O_NRATE + k] = 0.0
            th = qangle(qe)
            terms[e, i, _T_ATT] = th * th
            terms[e, i, _T_ABS] = th
            terms[e, i, _T_RATE] = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
            deg = 0.0
            dis = 0.0
            for j in range(N):
                a = A[e, i, j]
                if a == 0.0:
                    continue
                deg += a
                qconjmul(Q[e, j], Q[e, i], qij)
                if with_obs:
                    sgn = 1.0 if qij[3] >= 0.0 else -1.0
                    qrot(qij, W[e, j], v)
                    for k in range(3):
                        o[_O_NATT + k] += a * sgn * qij[k]
                        o[_O_NRATE + k] += a * (W[e, i, k] - v[k])
                thij = qangle(qij)
                dis += a * thij * thij
            if with_obs:
                o[_O_PIN] = b[e, i]
                o[_O_DEG] = deg
            terms[e, i, _T_DIS] = dis


def features(Q, W, Qd, wd, wdd, A, b, task: Task = DEFAULT_TASK):
    """Observations ``(B, N, D)`` float64 and reward-term values ``(B, N, K)`` of batched states.

    The effort column is 0 here (it needs the torque); extension entries are not filled.
    """
    B, N = Q.shape[:2]
    obs = np.zeros((B, N, task.obs_dim))
    terms = np.zeros((B, N, len(task.step_terms)))
    features_rows(Q, W, Qd, wd, wdd, A, b, obs, terms)
    return obs, terms


@njit(inline="always", cache=True, error_model="numpy")
def clip32_row(o, hi, o32):
    """``o32 = float32(o)`` clipped to ``±hi``; NaN → 0 and ±inf → ±hi (one observation
    row, ``(D,)``)."""
    # selects only, no branches, so the loop vectorises: ±inf compare past ±hi and
    # are clipped like any large value, NaN fails every compare and becomes 0
    for j in range(o.shape[0]):
        v = np.float32(o[j])
        h = hi[j]
        v = h if v > h else v
        v = -h if v < -h else v
        o32[j] = v if v == v else np.float32(0.0)


@njit(cache=True, error_model="numpy")
def outputs_rows(obs, terms, w, torque, lim, Q, W, k, wdiv, dt, max_rate, num_steps, hi,
                  obs32, reward, err_deg, team, terminated, truncated, divergence,
                  obs_done=False):
    """Effort column, end flags, rewards, error angle and float32 observations of a step;
    returns the number of environments that ended.

    The one implementation of the task's step outputs, for every env form. Shapes: obs
    ``(B,N,D)`` f64, terms ``(B,N,K)`` (effort column written here), w ``(K,)``, torque
    ``(B,N,3)``, lim ``(B,3)``, Q ``(B,N,4)``, W ``(B,N,3)``, k ``(B,)`` steps done,
    hi ``(D,)`` float32.

    Termination: a non-finite state or any |ω| component above ``max_rate`` (checked
    before any reward is formed). A diverging step's per-step terms are replaced by the
    charge ``divergence = π²·(num_steps − k + 1)·dt`` (rad²·s, the rest of the horizon from
    the start of this step) times ``wdiv``; non-finite term values are reported as 0. Non-finite
    observation entries become 0 and every entry is clipped to ``±hi``
    (:func:`clip32_row`; skipped with ``obs_done``, where the caller wrote ``obs32``).
    """
    B, N, K = terms.shape[0], terms.shape[1], terms.shape[2]
    deg = 180.0 / np.pi
    ndone = 0
    for e in range(B):
        ok = True
        for i in range(N):
            for a in range(3):
                # NaN fails "<=", so this also catches non-finite rates
                if not (abs(W[e, i, a]) <= max_rate):
                    ok = False
            for a in range(4):
                if not np.isfinite(Q[e, i, a]):
                    ok = False
        terminated[e] = not ok
        truncated[e] = ok and k[e] >= num_steps
        if terminated[e] or truncated[e]:
            ndone += 1
        divergence[e] = 0.0 if ok else np.pi * np.pi * max(num_steps - k[e] + 1, 0) * dt
        s = 0.0
        for i in range(N):
            t0 = torque[e, i, 0] / lim[e, 0]
            t1 = torque[e, i, 1] / lim[e, 1]
            t2 = torque[e, i, 2] / lim[e, 2]
            terms[e, i, _T_EFF] = t0 * t0 + t1 * t1 + t2 * t2
            if ok:
                r = 0.0
                for c in range(K):
                    r += w[c] * terms[e, i, c]
                r *= -dt
            else:
                for c in range(K):
                    if not np.isfinite(terms[e, i, c]):
                        terms[e, i, c] = 0.0
                r = -wdiv * divergence[e]
            reward[e, i] = r
            s += r
            ca = terms[e, i, _T_ATT]
            err_deg[e, i] = np.sqrt(ca) * deg if np.isfinite(ca) else 180.0
            if not obs_done:
                clip32_row(obs[e, i], hi, obs32[e, i])
        team[e] = s
    return ndone


def term_info(task: Task, terms: NDArray, divergence: NDArray) -> dict[str, NDArray]:
    """``{"reward/<term>": (B, N)}`` unweighted terms of a step (divergence per env)."""
    out = {f"reward/{t.name}": terms[..., c] for c, t in enumerate(task.step_terms)}
    for t in task.reward_terms:
        if t.kind == "terminal":
            out[f"reward/{t.name}"] = np.repeat(np.asarray(divergence)[:, None],
                                                terms.shape[1], axis=1)
    return out

