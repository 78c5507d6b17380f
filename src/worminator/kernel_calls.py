"""Call a compiled kernel through its address instead of compiling its code into the caller.

numba links the code of every jitted function a kernel calls into the kernel's own module
and optimises and emits the whole again (LLVM O3, then machine code), at each level of
nesting, and does so even when the callee itself loaded from the cache. For the closed loop
(:mod:`worminator.loop.fused`) that was the single largest compile of a first run (issue 10).
:func:`call_at` calls the callee's own compiled code through a function pointer passed in
at run time: the caller's module holds the call only, and the callee is compiled (or loaded)
once, on its own.

The callee is compiled for the caller's argument types (literals as plain types,
:func:`canonical`); the Python side names the same signature from the values it passes
(:func:`address_of`). The address travels with a tag of that signature, checked at each
call: an address for other types is an error, not a jump into the wrong code.
"""

from __future__ import annotations

import zlib

from llvmlite import ir
from numba import typeof
from numba.core import cgutils, types
from numba.extending import intrinsic


def canonical(ty: types.Type) -> types.Type:
    """The type a by-address callee takes for an argument of type ``ty``: literals as
    their plain type (a constant ``True`` in the caller, a bool on the Python side)."""
    return types.unliteral(ty)


def signature_tag(argtypes) -> int:
    """A 62-bit tag of a callee signature (stable across processes: it is cached code's)."""
    return zlib.crc32(repr(tuple(argtypes)).encode()) | (len(argtypes) << 32)


def address_of(kernel, args: tuple) -> tuple[int, int]:
    """(address, tag) of ``kernel`` compiled for ``args``: what the caller passes to
    :func:`call_at`, each as a Python value or, where the caller makes it (a strided view),
    as its numba type. Compiles ``kernel`` or loads it from the cache if needed."""
    argtypes = tuple(canonical(a if isinstance(a, types.Type) else typeof(a)) for a in args)
    kernel.compile(argtypes)
    cres = kernel.overloads[argtypes]
    return cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name), signature_tag(argtypes)


class _Callee:
    """An llvmlite value that ``builder.call`` takes as a callee (it reads function_type)."""

    def __init__(self, ptr, fnty):
        self._ptr, self.function_type = ptr, fnty
        self.type = ptr.type

    def get_reference(self):
        return self._ptr.get_reference()

    def __str__(self):
        return str(self._ptr)


@intrinsic
def call_at(typingctx, kernel, address, args):
    """``kernel(*args)`` through ``address = (pointer, tag)`` from :func:`address_of`."""
    if not isinstance(kernel, types.Dispatcher) or not isinstance(args, types.BaseTuple):
        return None
    want = tuple(canonical(t) for t in args.types)
    dispatcher = kernel.dispatcher
    dispatcher.compile(want)
    callee_sig = dispatcher.overloads[want].signature
    tag = signature_tag(want)

    def codegen(context, builder, sig, llargs):
        _, addr, tup = llargs
        ptr, got = builder.extract_value(addr, 0), builder.extract_value(addr, 1)
        bad = builder.icmp_signed("!=", got, ir.Constant(got.type, tag))
        with cgutils.if_unlikely(builder, bad):
            context.call_conv.return_user_exc(
                builder, RuntimeError, (f"{dispatcher.py_func.__qualname__}: address for another signature",))
        vals = [context.cast(builder, builder.extract_value(tup, i), args.types[i], want[i])
                for i in range(len(want))]
        fnty = context.call_conv.get_function_type(callee_sig.return_type, want)
        callee = _Callee(builder.inttoptr(ptr, fnty.as_pointer()), fnty)
        status, res = context.call_conv.call_function(builder, callee, callee_sig.return_type, want, vals)
        with cgutils.if_unlikely(builder, status.is_error):
            context.call_conv.return_status_propagate(builder, status)
        return res

    return callee_sig.return_type(kernel, address, args), codegen


@intrinsic
def call_none_at(typingctx, address, args):
    """``kernel(*args)`` for a kernel that returns None, through ``address = (pointer, tag)``
    from :func:`address_of`: :func:`call_at` without the dispatcher. The caller's compile
    then neither compiles nor loads the callee (its return type is known), so the two can
    compile at the same time, in different processes, and a callee the run never reaches
    never compiles (issue 10: the first run). Used by ``loop.fused.run_periods`` and
    ``learning.episode_kernel.run_episode``."""
    if not isinstance(args, types.BaseTuple):
        return None
    want = tuple(canonical(t) for t in args.types)
    tag = signature_tag(want)

    def codegen(context, builder, sig, llargs):
        addr, tup = llargs
        ptr, got = builder.extract_value(addr, 0), builder.extract_value(addr, 1)
        bad = builder.icmp_signed("!=", got, ir.Constant(got.type, tag))
        with cgutils.if_unlikely(builder, bad):
            context.call_conv.return_user_exc(builder, RuntimeError, ("call_none_at: address for another signature",))
        vals = [context.cast(builder, builder.extract_value(tup, i), args.types[i], want[i]) for i in range(len(want))]
        fnty = context.call_conv.get_function_type(types.none, want)
        callee = _Callee(builder.inttoptr(ptr, fnty.as_pointer()), fnty)
        status, _ = context.call_conv.call_function(builder, callee, types.none, want, vals)
        with cgutils.if_unlikely(builder, status.is_error):
            context.call_conv.return_status_propagate(builder, status)
        return context.get_dummy_value()

    return types.none(address, args), codegen
