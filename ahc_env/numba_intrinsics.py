"""Numba intrinsics: raw pointers, stack scratch and a monotonic clock inside compiled code.

They exist for speed in the hot loops (the plant kernel, the MPC's closed loop). Numba
reference-counts every array argument and view with atomic operations whenever a kernel also
contains a call; handing the rare paths raw pointers and stack scratch instead removed that cost,
which dominated the plant step. The clock lets a compiled loop time its own QP solves. Each is
linked by name, so functions that use them stay cacheable (``cache=True``).
"""

from __future__ import annotations

import sys
import time

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["data_ptr", "monotonic_ns", "row_ptr", "stack_f64"]


@intrinsic
def stack_f64(typingctx, n):
    """Pointer to ``n`` float64 of stack scratch (``n`` a literal int); no heap, no refcounts."""
    if not isinstance(n, types.IntegerLiteral):
        return None

    def codegen(context, builder, signature, args):
        return cgutils.alloca_once(
            builder, context.get_value_type(types.float64), size=n.literal_value
        )

    return types.CPointer(types.float64)(n), codegen


@intrinsic
def data_ptr(typingctx, arr):
    """Pointer to the data of a C-contiguous float64 array."""
    if not (isinstance(arr, types.Array) and arr.dtype == types.float64 and arr.layout == "C"):
        return None

    def codegen(context, builder, signature, args):
        return context.make_array(arr)(context, builder, value=args[0]).data

    return types.CPointer(types.float64)(arr), codegen


@intrinsic
def row_ptr(typingctx, arr, i):
    """Pointer to ``arr[i, 0]`` of a C-contiguous 2-D float64 array (no view is created)."""
    if not (isinstance(arr, types.Array) and arr.ndim == 2 and arr.dtype == types.float64
            and arr.layout == "C" and isinstance(i, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, value=args[0])
        ncols = builder.extract_value(ary.shape, 1)
        index = context.cast(builder, args[1], signature.args[1], types.intp)
        return builder.gep(ary.data, [builder.mul(index, ncols)])

    return types.CPointer(types.float64)(arr, i), codegen


_HAS_CLOCK = sys.platform != "win32" and hasattr(time, "CLOCK_MONOTONIC")
_CLOCK_ID = int(getattr(time, "CLOCK_MONOTONIC", 1))


@intrinsic
def monotonic_ns(typingctx):
    """``clock_gettime(CLOCK_MONOTONIC)`` in ns (0 where the platform has no such clock)."""
    def codegen(context, builder, signature, args):
        i64 = ir.IntType(64)
        i32 = ir.IntType(32)
        if not _HAS_CLOCK:
            return ir.Constant(i64, 0)
        ts = cgutils.alloca_once(builder, i64, size=2)  # struct timespec {time_t; long} on LP64
        fnty = ir.FunctionType(i32, [i32, i64.as_pointer()])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "clock_gettime")
        builder.call(fn, [ir.Constant(i32, _CLOCK_ID), ts])
        sec = builder.load(ts)
        nsec = builder.load(builder.gep(ts, [ir.Constant(i32, 1)]))
        return builder.add(builder.mul(sec, ir.Constant(i64, 1_000_000_000)), nsec)

    return types.int64(), codegen
