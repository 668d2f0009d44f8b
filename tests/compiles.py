"""Counting XLA compilations in a test (JAX's monitoring events)."""


class Compiles:
    """Counts XLA compilations and persistent-cache hits while ``on``: a graph loaded
    from the compile cache counts as much as one compiled, since either means a new one."""

    def __init__(self):
        from jax._src import dispatch, monitoring
        self.count = 0
        self.on = False
        names = {dispatch.BACKEND_COMPILE_EVENT, "/jax/compilation_cache/cache_hits"}

        def heard(event, *args, **kw):
            if self.on and event in names:
                self.count += 1
        monitoring.register_event_listener(heard)
        monitoring.register_event_duration_secs_listener(heard)
