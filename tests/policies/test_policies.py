"""Policy registry (names, module:Class, prefixes) and the rules of the baseline policies."""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest

from evfleet.config import PolicyConfig
from evfleet.errors import ConfigError
from evfleet.fleet.status import VehicleStatus as VS
from evfleet.policies import (
    EightyTwentyPolicy,
    ThresholdPolicy,
    UncontrolledPolicy,
    make_policy,
    register_policy_prefix,
)
from evfleet.policies.baseline import _in_window
from evfleet.sim.api import OrderKind, Orders, Policy


class FakeView:
    """A plain stand-in for the few SimView fields the baseline policies read (test input, not a mock of them)."""

    def __init__(self, soc: list[float], status: list[int], station: list[int] | None = None,
                 pending: list[bool] | None = None, t_s: int = 0) -> None:
        n = len(soc)
        self.n_vehicles = n
        self.soc = np.array(soc)
        self.status = np.array(status, dtype=np.int64)
        self.station = np.array(station if station is not None else [-1] * n, dtype=np.int64)
        self.charge_pending = np.array(pending if pending is not None else [False] * n)
        self.t_s = t_s


def test_names_resolve_to_builtin_policies() -> None:
    """'eighty-twenty', 'threshold' and 'uncontrolled' resolve to the baseline classes with the config's values."""
    assert isinstance(make_policy(PolicyConfig(name="eighty-twenty")), EightyTwentyPolicy)
    th = make_policy(PolicyConfig(name="threshold", low_soc=0.3, high_soc=0.7, rate_kw=22.0))
    assert isinstance(th, ThresholdPolicy) and (th.low_soc, th.high_soc, th.rate_kw) == (0.3, 0.7, 22.0)
    un = make_policy(PolicyConfig(name="uncontrolled", high_soc=0.6))
    assert isinstance(un, UncontrolledPolicy) and un.level_soc == 0.6


def test_module_class_and_prefix() -> None:
    """'module:Class' imports a user policy (from_config when present); a registered prefix builds its policy."""
    mod = types.ModuleType("evfleet_test_userpol")

    class Mine(EightyTwentyPolicy):
        pass

    mod.Mine = Mine  # type: ignore[attr-defined]
    sys.modules["evfleet_test_userpol"] = mod
    try:
        assert isinstance(make_policy(PolicyConfig(name="evfleet_test_userpol:Mine")), Mine)
        with pytest.raises(ConfigError, match="has no attribute 'Nope'"):
            make_policy(PolicyConfig(name="evfleet_test_userpol:Nope"))
    finally:
        del sys.modules["evfleet_test_userpol"]
    seen: list[str] = []

    def factory(rest: str, cfg: PolicyConfig, scenario: object) -> Policy:
        seen.append(rest)
        return EightyTwentyPolicy(name=f"ppo-test:{rest}")

    register_policy_prefix("ppotest", factory)
    assert make_policy(PolicyConfig(name="ppotest:model.zip")).name == "ppo-test:model.zip" and seen == ["model.zip"]


def test_unknown_policy_error_lists_choices() -> None:
    """An unknown name raises ConfigError listing the built-in names and the module:Class form."""
    choices = "'cap-lp', 'eighty-twenty', 'rolling-lp', 'threshold', 'uncontrolled', 'valley-lp', 'module:Class'"
    with pytest.raises(ConfigError, match=choices):
        make_policy(PolicyConfig(name="eighty-thirty"))
    with pytest.raises(ConfigError, match="cannot import module 'no_such_mod_xyz'"):
        make_policy(PolicyConfig(name="no_such_mod_xyz:P"))


def test_eighty_twenty_rules() -> None:
    """Below 20 % SoC an in-service vehicle not already charging gets CHARGE to 0.8 at maximum rate; others KEEP."""
    view = FakeView(
        soc=[0.1, 0.5, 0.15, 0.1, 0.05, 0.19],
        status=[VS.IDLE, VS.IDLE, VS.WITH_PASSENGER, VS.CHARGING, VS.RECOVERY, VS.TO_PICKUP],
        station=[-1, -1, -1, 0, -1, -1], pending=[False, False, False, False, False, True],
    )
    o = EightyTwentyPolicy().decide(view)  # type: ignore[arg-type]
    assert o.kind.tolist() == [OrderKind.CHARGE, 0, OrderKind.CHARGE, 0, 0, 0]
    assert o.target_soc[0] == 0.8 and np.isinf(o.rate_kw[0]) and o.station[0] == -1


def test_threshold_window_and_uncontrolled() -> None:
    """The threshold window blocks new orders outside it; uncontrolled charges idle vehicles below its level."""
    pol = ThresholdPolicy(0.3, 0.9, 11.0, window_start_h=22.0, window_end_h=6.0)
    low = FakeView([0.1], [VS.IDLE], t_s=12 * 3600)
    assert pol.decide(low).kind.tolist() == [0]  # type: ignore[arg-type]
    night = FakeView([0.1], [VS.IDLE], t_s=23 * 3600)
    o = pol.decide(night)  # type: ignore[arg-type]
    assert o.kind.tolist() == [OrderKind.CHARGE] and o.rate_kw[0] == 11.0 and o.target_soc[0] == 0.9
    assert _in_window(2 * 3600, 22.0, 6.0) and not _in_window(7 * 3600, 22.0, 6.0) and _in_window(5, None, None)
    un = UncontrolledPolicy(0.7, 0.2)
    o = un.decide(FakeView([0.6, 0.6, 0.1], [VS.IDLE, VS.TO_PICKUP, VS.WITH_PASSENGER]))  # type: ignore[arg-type]
    assert o.kind.tolist() == [OrderKind.CHARGE, 0, OrderKind.CHARGE] and (o.target_soc[[0, 2]] == 1.0).all()


def test_native_specs_match_the_rules() -> None:
    """The compiled fast-path spec carries the policy's own thresholds, rate and window."""
    s = ThresholdPolicy(0.25, 0.85, 30.0, 1.0, 5.0).native_spec()
    assert s is not None and (s.kind, s.low_soc, s.high_soc, s.rate_kw, s.window_start_h) == (0, 0.25, 0.85, 30.0, 1.0)
    u = UncontrolledPolicy(0.6, 0.1).native_spec()
    assert u is not None and (u.kind, u.level_soc, u.high_soc) == (1, 0.6, 1.0)
    assert isinstance(Orders.keep(2), Orders)


def test_native_specs_of_the_price_rules() -> None:
    """The V2G example (kind 2) and the price-aware rule (kind 3) carry their own settings to the kernel."""
    from evfleet.policies.pricing import PriceAwarePolicy
    from evfleet.policies.v2g import EveningPeakV2GPolicy

    v = EveningPeakV2GPolicy(0.75, 0.45, 15.0, 0.9).native_spec()
    assert v is not None and (v.kind, v.low_soc, v.high_soc, v.rate_kw) == (2, 0.2, 0.8, np.inf)
    assert (v.discharge_above, v.floor_soc, v.discharge_kw, v.dear_rank, v.at_events) == (0.75, 0.45, 15.0, 0.9, False)
    p = PriceAwarePolicy(0.3, 0.9, 0.1, 20.0, 0.25, 0.7).native_spec()
    assert p is not None and (p.kind, p.low_soc, p.high_soc, p.critical_soc, p.rate_kw) == (3, 0.3, 0.9, 0.1, 20.0)
    assert (p.cheap_rank, p.dear_rank) == (0.25, 0.7)
