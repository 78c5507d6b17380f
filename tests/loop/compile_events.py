"""Python source that records numba's compile events, for the first-run tests to prepend to
the script they run in a fresh process: after it, the list ``compiled`` holds
"module.qualname" of every worminator dispatcher numba compiles (one entry per signature,
nested compiles included)."""

RECORDER = r"""from numba.core import event

compiled = []


class Recorder(event.Listener):
    def on_start(self, ev):
        pass

    def on_end(self, ev):
        fn = getattr((ev.data or {}).get("dispatcher"), "py_func", None)
        if fn is not None and fn.__module__.startswith("worminator"):
            compiled.append(f"{fn.__module__}.{fn.__qualname__}")


event.register("numba:compile", Recorder())
"""
