"""Where policies, agent loaders and CLI commands are found: package entry points.

The core package never imports ``uav_attitude_env.baselines`` or ``uav_attitude_env.agents``.
Those packages (and any third-party package) *declare* what they provide in their
``pyproject.toml``, and this module loads it on first use:

======================================  =============================================
entry-point group                       object the entry point names
======================================  =============================================
``uav_attitude_env.policies``           a mapping ``{policy name: factory}``; a factory is
                                        ``f(nominal=None, **options) -> Policy``
``uav_attitude_env.agent_loaders``      ``load(path, **options) -> Policy`` for saved agents;
                                        raises :class:`UnrecognizedAgent` for files it does
                                        not handle
``uav_attitude_env.commands``           ``register(subparsers)`` adding a ``uav-attitude``
                                        sub-command
======================================  =============================================

A third-party package adds its controllers to ``uav-attitude evaluate`` with, in its own
``pyproject.toml``::

    [project.entry-points."uav_attitude_env.policies"]
    my_controllers = "my_pkg.policies:POLICIES"     # {"my-ctrl": factory, ...}

:func:`register_policy` adds a factory at run time (notebooks, tests).
"""

from __future__ import annotations

import copy
import functools
import importlib
import os
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from uav_attitude_env.policy import Policy
    from uav_attitude_env.scenario import NominalModel

__all__ = ["POLICY_GROUP", "LOADER_GROUP", "COMMAND_GROUP", "UnrecognizedAgent",
           "policy_factories", "list_policies", "make_policy", "register_policy",
           "agent_loaders", "load_agent", "command_registrars", "PolicySpec", "resolve_policy",
           "import_attr"]

POLICY_GROUP = "uav_attitude_env.policies"
LOADER_GROUP = "uav_attitude_env.agent_loaders"
COMMAND_GROUP = "uav_attitude_env.commands"

PolicyFactory = Callable[..., "Policy"]

#: factories added with :func:`register_policy` (take precedence over entry points)
_RUNTIME: dict[str, PolicyFactory] = {}


class UnrecognizedAgent(ValueError):
    """An agent loader does not handle this path (the next loader is tried)."""


def _entry_points(group: str) -> list[EntryPoint]:
    """The group's entry points, deduplicated (an editable and a wheel install of the
    same distribution may both be visible), sorted by name."""
    seen: dict[tuple[str, str], EntryPoint] = {}
    for ep in entry_points(group=group):
        seen.setdefault((ep.name, ep.value), ep)
    return sorted(seen.values(), key=lambda ep: ep.name)


@functools.cache
def _declared_policies() -> dict[str, tuple[PolicyFactory, str]]:
    out: dict[str, tuple[PolicyFactory, str]] = {}
    for ep in _entry_points(POLICY_GROUP):
        table = ep.load()
        if not isinstance(table, Mapping):
            raise TypeError(f"entry point {ep.value!r} ({POLICY_GROUP}): expected a mapping "
                            f"{{name: factory}}, got {type(table).__name__}")
        for name, factory in table.items():
            if name in out:
                raise ValueError(f"policy name {name!r} is provided twice: by {out[name][1]!r} "
                                 f"and by {ep.value!r}")
            out[name] = (factory, ep.value)
    return out


def policy_factories() -> dict[str, PolicyFactory]:
    """``{name: factory}`` of every registered policy (entry points + run time)."""
    out = {k: v[0] for k, v in _declared_policies().items()}
    out.update(_RUNTIME)
    return out


def list_policies() -> list[str]:
    """Sorted names accepted by :func:`make_policy`."""
    return sorted(policy_factories())


def make_policy(name: str, nominal: NominalModel | None = None, **options: Any) -> Policy:
    """Build a registered policy by name (``options`` go to its factory).

    Raises:
        ValueError: unknown name (listing the valid ones) or a bad option.
    """
    table = policy_factories()
    if name not in table:
        raise ValueError(f"unknown policy {name!r}; registered policies are {sorted(table)}")
    return table[name](nominal, **options)


def register_policy(name: str, factory: PolicyFactory, *, replace: bool = False) -> None:
    """Add ``factory`` under ``name`` for this process.

    Raises:
        ValueError: ``name`` is already registered and ``replace`` is False.
    """
    if not replace and name in policy_factories():
        raise ValueError(f"policy name {name!r} is already registered")
    _RUNTIME[name] = factory


def agent_loaders() -> list[tuple[str, Callable[..., Policy]]]:
    """``[(name, loader)]`` of the installed agent loaders, by name."""
    return [(ep.name, ep.load()) for ep in _entry_points(LOADER_GROUP)]


def load_agent(path: str, **options: Any) -> Policy:
    """Load a saved agent with the first loader that recognises ``path``.

    Raises:
        RuntimeError: no loader is installed.
        ValueError: no loader recognises the file (their reasons are listed).
    """
    loaders = agent_loaders()
    if not loaders:
        raise RuntimeError(f"agent {path!r}: no agent loader is installed (entry-point group "
                           f"{LOADER_GROUP!r}; reinstall uav-attitude-env)")
    reasons = []
    for name, load in loaders:
        try:
            return load(path, **options)
        except UnrecognizedAgent as e:
            reasons.append(f"{name}: {e}")
    raise ValueError(f"agent {path!r}: not recognised by any loader ({'; '.join(reasons)})")


def command_registrars() -> list[tuple[str, Callable[[Any], None]]]:
    """``[(name, register)]`` of the sub-commands declared by installed packages."""
    return [(ep.name, ep.load()) for ep in _entry_points(COMMAND_GROUP)]


# ======================================================================================
# POLICY arguments: a registered name, an import path or a saved agent
# ======================================================================================

_IMPORT_PATH = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")


@dataclass(frozen=True)
class PolicySpec:
    """Picklable recipe for fresh policies: ``spec()`` builds a new :class:`Policy`.

    Attributes:
        spec: what the user gave (policy name, import path or agent path).
        kind: ``"registered"``, ``"import"``, ``"agent"`` or ``"object"``.
        obj: for ``kind="object"``, a :class:`Policy` instance (deep-copied per call) or a
            zero-argument callable returning one.
        options: keyword options for the agent loader (e.g. ``trust_pickle``).
    """

    spec: str
    kind: str
    obj: Any = None
    options: tuple[tuple[str, Any], ...] = ()

    def __call__(self) -> Policy:
        if self.kind == "registered":
            return make_policy(self.spec)
        if self.kind == "agent":
            return load_agent(self.spec, **dict(self.options))
        target = self.obj if self.kind == "object" else import_attr(self.spec)
        return _instantiate(target, self.spec)

    def describe(self) -> dict[str, Any]:
        """``{"spec", "kind", "policy_id", "config"}`` of a freshly built policy."""
        from uav_attitude_env.io import to_jsonable

        p = self()
        return {"spec": self.spec, "kind": self.kind, "policy_id": str(p.policy_id),
                "config": to_jsonable(p.config())}


def import_attr(spec: str) -> Any:
    """The object an import path ``package.module:attribute`` names (``ValueError`` naming
    the path if it is malformed or does not resolve)."""
    if not _IMPORT_PATH.match(spec):
        raise ValueError(
            f"malformed import path {spec!r}: expected 'package.module:attribute' "
            "(one colon, Python identifiers separated by dots)")
    mod_name, attr = spec.split(":")
    try:
        obj: Any = importlib.import_module(mod_name)
    except ModuleNotFoundError as e:
        raise ValueError(f"import path {spec!r}: cannot import module {mod_name!r} ({e})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"import path {spec!r}: module {mod_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def _instantiate(target: Any, spec: str) -> Policy:
    from uav_attitude_env.policy import Policy

    if isinstance(target, Policy):
        return copy.deepcopy(target)
    if isinstance(target, type) and issubclass(target, Policy):
        return target()
    if callable(target):
        p = target()
        if not isinstance(p, Policy):
            raise TypeError(f"policy {spec!r}: the factory returned {type(p).__name__}, "
                            "not a uav_attitude_env.policy.Policy")
        return p
    raise TypeError(f"policy {spec!r}: {type(target).__name__} is not a Policy class, "
                    "instance or factory")


def resolve_policy(policy: Any, **agent_options: Any) -> PolicySpec:
    """Turn a POLICY argument into a :class:`PolicySpec`, built once to fail early.

    ``policy`` is a registered name (``fntsmc``, ``zero`` …), an import path
    ``package.module:attr`` (a Policy class, instance or zero-argument factory), a saved
    agent path, a :class:`Policy` instance or a factory.

    Raises:
        ValueError: unknown name, malformed or unresolvable import path, missing file.
        TypeError: an object that is not a policy.
    """
    from uav_attitude_env.policy import Policy

    if isinstance(policy, PolicySpec):
        return policy
    if not isinstance(policy, str):
        if not (isinstance(policy, Policy) or callable(policy)):
            raise TypeError(f"policy: expected a name, import path, Policy or factory, "
                            f"got {type(policy).__name__}")
        spec = getattr(policy, "policy_id", None) or getattr(policy, "__name__", "object")
        fac = PolicySpec(str(spec), "object", policy)
    elif ":" in policy and not os.path.exists(policy):
        fac = PolicySpec(policy, "import")
    elif policy.endswith(".zip") or os.path.sep in policy or os.path.exists(policy):
        if not os.path.exists(policy):
            raise ValueError(f"policy file {policy!r} does not exist")
        fac = PolicySpec(policy, "agent", options=tuple(sorted(agent_options.items())))
    else:
        names = list_policies()
        if policy not in names:
            raise ValueError(
                f"unknown policy {policy!r}: not a registered name (valid: {names}), not an "
                "import path 'module:attr' and not an existing agent file")
        fac = PolicySpec(policy, "registered")
    fac()  # fail early, in the parent process, with the messages above
    return fac
