"""A software prefetch for the numba kernels: `prefetch` asks the processor to bring the
cache line of one array element towards the core (LLVM's ``llvm.prefetch``, an x86
``prefetcht0``), without waiting for it and without any effect on the result.

A turn of the drop and roll is a long chain of dependent arithmetic (~400 ns), longer
than the processor's out-of-order window, so the loads of the next sphere's rows and of
its neighbours' positions start only when that turn starts; where the packing's
per-sphere arrays outgrow the second-level cache (N ~ 10^5) they then wait on the
third-level cache or memory. Issuing them one or two turns ahead overlaps that wait with
the current turn (`sim.engine.drop_and_roll`).
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def prefetch(typingctx, arr, idx):
    """Prefetch (for reading, into every cache level) the line holding ``arr[idx]`` of a
    1-D array, or ``arr[idx, 0]`` of a 2-D one. No bounds check (nothing is read: an
    address outside the array is harmless), no return value."""
    if not isinstance(arr, types.Array) or not isinstance(idx, types.Integer):
        return None

    def codegen(context, builder, sig, args):
        aryty = sig.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        index = context.cast(builder, args[1], sig.args[1], types.intp)
        zero = context.get_constant(types.intp, 0)
        inds = [index] + [zero] * (aryty.ndim - 1)
        ptr = cgutils.get_item_pointer2(
            context,
            builder,
            data=ary.data,
            shape=cgutils.unpack_tuple(builder, ary.shape),
            strides=cgutils.unpack_tuple(builder, ary.strides),
            layout=aryty.layout,
            inds=inds,
            wraparound=False,
            boundscheck=False,
        )
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
        # the intrinsic's name carries the pointer type ("llvm.prefetch.p0i8" with typed
        # pointers, "llvm.prefetch.p0" with opaque ones): llvmlite mangles it
        fn = builder.module.declare_intrinsic("llvm.prefetch", [i8p], fnty)
        # read (0), highest temporal locality (3), data cache (1)
        rw, locality, data = (ir.Constant(i32, v) for v in (0, 3, 1))
        builder.call(fn, [builder.bitcast(ptr, i8p), rw, locality, data])
        return context.get_dummy_value()

    return types.void(arr, idx), codegen
