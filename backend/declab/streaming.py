"""Streaming (non-temporal) stores for writing a trial's table.

Why: a 60 s four-link trial writes a 30 MB table that nothing reads again
during the trial. An ordinary store first reads every cache line it writes
into ("read for ownership"), doubling the memory traffic; a non-temporal store
writes whole lines straight to memory and leaves the cache to MuJoCo and the
controller. For the loop's copy of its staging block into the table this
halved the copy's cost (about 35 ns to 14 ns per step here).

:func:`stream_store` and :func:`stream_fence` are plain Python (an ordinary
store, nothing) when called interpreted; compiled by numba, the store carries
LLVM's ``!nontemporal`` hint (each target lowers it as it can, or ignores it)
and the fence is a sequentially consistent one, which also orders streaming
stores (``mfence`` on x86) before anything that follows, e.g. another thread
reading the table.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from declab.dec.kernels import HAVE_NUMBA

__all__ = ["stream_fence", "stream_store"]


def stream_store(row: NDArray[np.float64], index: int, value: float) -> None:
    """``row[index] = value``, compiled as a non-temporal store (``row`` 1-D)."""
    row[index] = value


def stream_fence() -> None:
    """Order the streaming stores before what follows (compiled: a fence)."""


if HAVE_NUMBA:  # pragma: no branch - numba is a dependency
    import llvmlite.ir as ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic, overload

    def _store_typer(typingctx: Any, row: Any, index: Any, value: Any) -> Any:
        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            aryty = signature.args[0]
            ary = context.make_array(aryty)(context, builder, args[0])
            ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]])
            value = context.cast(builder, args[2], signature.args[2], aryty.dtype)
            store = builder.store(value, ptr)
            hint = builder.module.add_metadata([ir.Constant(ir.IntType(32), 1)])
            store.set_metadata("nontemporal", hint)
            return context.get_dummy_value()

        return types.void(row, index, value), codegen

    def _fence_typer(typingctx: Any) -> Any:
        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            builder.fence("seq_cst")
            return context.get_dummy_value()

        return types.void(), codegen

    _store: Any = intrinsic(_store_typer)
    _fence: Any = intrinsic(_fence_typer)

    @overload(stream_store)
    def _stream_store_impl(row: Any, index: Any, value: Any) -> Any:
        if isinstance(row, types.Array) and row.ndim == 1 and row.dtype == types.float64:

            def impl(row: Any, index: Any, value: Any) -> None:  # pragma: no cover - compiled
                _store(row, index, value)

            return impl
        return None

    @overload(stream_fence)
    def _stream_fence_impl() -> Any:
        def impl() -> None:  # pragma: no cover - compiled
            _fence()

        return impl
