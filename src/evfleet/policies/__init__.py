"""Charging policies and their registry: found by name, `module:Class`, or a registered prefix.

    make_policy(PolicyConfig(name="eighty-twenty"))       # built-in
    make_policy(PolicyConfig(name="mypkg.mymod:MyPolicy")) # MyPolicy.from_config(cfg, scenario) or MyPolicy()
    register_policy_prefix("ppo", factory)                 # then "ppo:PATH.zip" -> factory("PATH.zip", cfg, scenario)

Layer rule (pyproject import-linter): this package never imports `evfleet.rl`; the RL package registers its
prefix itself when imported (the runner imports it for names starting with "ppo:").
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from evfleet.config.sim import PolicyConfig
from evfleet.errors import ConfigError
from evfleet.policies.baseline import EightyTwentyPolicy, ThresholdPolicy, UncontrolledPolicy
from evfleet.policies.cap_lp import CapLPPolicy
from evfleet.policies.horizon_lp import RollingHorizonLPPolicy
from evfleet.policies.valley_lp import ValleyLPPolicy
from evfleet.sim.api import Policy

#: A prefix factory: (text after "prefix:", the policy config, the scenario or None) -> Policy.
PrefixFactory = Callable[[str, PolicyConfig, Any], Policy]

_PREFIXES: dict[str, PrefixFactory] = {}

#: Built-in names -> factory(policy config, scenario or None).
BUILTIN_POLICIES: dict[str, Callable[[PolicyConfig, Any], Policy]] = {
    "cap-lp": CapLPPolicy.from_config,
    "eighty-twenty": EightyTwentyPolicy.from_config,
    "rolling-lp": RollingHorizonLPPolicy.from_config,
    "threshold": ThresholdPolicy.from_config,
    "uncontrolled": UncontrolledPolicy.from_config,
    "valley-lp": ValleyLPPolicy.from_config,
}


def register_policy_prefix(prefix: str, factory: PrefixFactory) -> None:
    """Make names "prefix:REST" resolve to `factory(REST, cfg, scenario)` (e.g. "ppo:model.zip").

    >>> register_policy_prefix("const80", lambda rest, cfg, sc: EightyTwentyPolicy(name="const80:" + rest))
    >>> make_policy(PolicyConfig(name="const80:x")).name
    'const80:x'
    """
    if not prefix or ":" in prefix or "." in prefix:
        raise ConfigError(f"policy prefix {prefix!r} must be a plain word (no ':' or '.')")
    _PREFIXES[prefix] = factory


def registered_prefixes() -> list[str]:
    """Prefixes registered so far."""
    return sorted(_PREFIXES)


def make_policy(cfg: PolicyConfig, scenario: Any = None) -> Policy:
    """The policy named by `cfg.name` (see the module docstring).

    Raises:
        ConfigError: unknown name, module or class, naming what was tried.
    """
    name = cfg.name
    if name in BUILTIN_POLICIES:
        return BUILTIN_POLICIES[name](cfg, scenario)
    if ":" in name:
        head, rest = name.split(":", 1)
        if head in _PREFIXES:
            return _PREFIXES[head](rest, cfg, scenario)
        if "." in head or head.isidentifier():
            try:
                mod = importlib.import_module(head)
            except ImportError as exc:
                hint = f"; registered prefixes: {', '.join(registered_prefixes()) or 'none'}"
                raise ConfigError(f"policy.name = {name!r}: cannot import module {head!r} ({exc}){hint}") from None
            cls = getattr(mod, rest, None)
            if cls is None:
                raise ConfigError(f"policy.name = {name!r}: module {head!r} has no attribute {rest!r}")
            if not isinstance(cls, type):
                raise ConfigError(f"policy.name = {name!r}: {head}.{rest} is not a class (a policy is 'module:Class' "
                                  "with reset(view, seed) and decide(view))")
            try:
                pol = cls.from_config(cfg, scenario) if hasattr(cls, "from_config") else cls()
            except TypeError as exc:
                raise ConfigError(f"policy.name = {name!r}: cannot build {rest}: {exc}") from None
            if not isinstance(pol, Policy):
                raise ConfigError(
                    f"policy.name = {name!r}: {rest} does not implement reset(view, seed) and decide(view)"
                )
            return pol
    raise ConfigError(
        f"policy.name = {name!r} is unknown: choose one of {', '.join(map(repr, sorted(BUILTIN_POLICIES)))}, "
        f"'module:Class', or a registered prefix ({', '.join(registered_prefixes()) or 'none registered'})"
    )


__all__ = [
    "BUILTIN_POLICIES", "CapLPPolicy", "EightyTwentyPolicy", "PrefixFactory", "RollingHorizonLPPolicy",
    "ThresholdPolicy", "UncontrolledPolicy", "ValleyLPPolicy",
    "make_policy", "register_policy_prefix", "registered_prefixes",
]
