"""Untrusted code: what an LLM, the offline mutator or a user's file says is checked here,
runs only in a throwaway tracing process behind an OS wall, and comes back as graphs.

    program.py      interface source in, checked JAX functions out (syntax, names, shape,
                    finiteness, jit); the rejection a candidate records names its stage
    module_refs.py  the gate's allowlist: which API surfaces a program's names reach
    tracer.py       the tracing process: the one place candidate Python runs; it exports
                    φ and R with jax.export and exits
    wall.py         its OS wall: bubblewrap's namespaces, a seccomp filter, limits
    graphs.py       the trusted side: starts tracers, reads their replies as data, checks
                    and loads the graphs the trainer calls
    sandbox.py      the worker: a child process under wall-clock, memory and process
                    limits, speaking JSON to its parent
    isolation.py    what that child starts with: a scrubbed environment, no network
"""
