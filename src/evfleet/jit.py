"""The kernel's jit decorator: numba dispatchers that compile one specialisation per argument type.

numba types a module-level int or a literal constant passed as an argument by its value
(`Literal[int](3)`), and a call from compiled code compiles the callee anew for each such value: the
event log writer `_log` was compiled once per event kind, `_plug` once for `in_tick=True` and once for
`False`. These dispatchers type a call by the arguments' plain types (int64, bool), so each function is
compiled once and every call site converts its constant.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from numba.core import types as nbt
from numba.core.registry import CPUDispatcher


class PlainArgsDispatcher(CPUDispatcher):
    """A CPU dispatcher that compiles calls from compiled code for the arguments' non-literal types."""

    def get_call_template(self, args: Any, kws: Any) -> Any:
        """Numba's call template for the arguments' plain types (compiling that specialisation if new)."""
        return super().get_call_template(tuple(nbt.unliteral(a) for a in args),
                                         {k: nbt.unliteral(a) for k, a in kws.items()})


def njit(**options: Any) -> Callable[[Callable[..., Any]], PlainArgsDispatcher]:
    """`numba.njit(**options)` (cache included) with a `PlainArgsDispatcher`."""
    cache = options.pop("cache", False)

    def wrap(fn: Callable[..., Any]) -> PlainArgsDispatcher:
        d = PlainArgsDispatcher(py_func=fn, locals={}, targetoptions={"nopython": True, **options})
        if cache:
            d.enable_caching()
        return d

    return wrap
