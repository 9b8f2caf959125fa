"""Borrowed views for the time loops: arrays (and tuples of them) without reference counting.

numba counts references to every array a compiled function touches: passing one to a helper,
unpacking it from a tuple or reading it from a bundle costs an atomic increment and decrement of
its count. In a time loop that runs a helper per step over bundles of a hundred arrays this was most
of the step's time (docs/model.md §22). :func:`borrow` gives the same arrays with no owner (a null
``meminfo``): numba skips the count for them. It is written with numba's public extension API
(``numba.extending.intrinsic``, the target context's ``make_array``), no numba internals. The arrays
must outlive the views: borrow only what the caller keeps alive for the whole call (the arguments of a
kernel, or a workspace whose owner is used again after the loop).
"""

from __future__ import annotations

from numba import types
from numba.extending import intrinsic

__all__ = ["borrow"]


def _unowned(context, builder, ty, val):
    """``val`` of type ``ty`` with the ``meminfo`` of every array in it set to null."""
    if isinstance(ty, types.Array):
        ary = context.make_array(ty)(context, builder, value=val)
        ary.meminfo = ary.meminfo.type(None)  # a null pointer constant of the meminfo's type
        return ary._getvalue()
    if isinstance(ty, types.BaseTuple):
        out = val
        for i, t in enumerate(ty.types):
            out = builder.insert_value(out, _unowned(context, builder, t, builder.extract_value(val, i)), i)
        return out
    return val


@intrinsic
def borrow(typingctx, x):
    """``x`` (an array, or a tuple or named tuple of arrays and scalars, nested) as unowned views."""
    def codegen(context, builder, sig, args):
        return _unowned(context, builder, sig.args[0], args[0])

    return x(x), codegen
