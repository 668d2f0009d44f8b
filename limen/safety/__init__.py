"""Untrusted code: what an LLM or the offline mutator writes is checked here before it runs,
and runs only in a contained worker.

    program.py      interface source in, checked JAX functions out (syntax, names, shape,
                    finiteness, jit); the rejection a candidate records names its stage
    module_refs.py  which JAX/NumPy APIs a program reaches, by what its names refer to
    sandbox.py      a child process under wall-clock, memory and process limits
    isolation.py    what that child starts with: a scrubbed environment, no network
"""
