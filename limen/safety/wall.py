"""The OS wall around the tracing process, the one process that runs candidate Python.

Two layers, both from the kernel, neither from Python:

- **bubblewrap** (``bwrap``, Debian's and Flatpak's sandbox tool) starts the tracer as
  ``nobody`` in new user, PID, mount, network, IPC, UTS and cgroup namespaces with every
  capability dropped: the root file system it sees is a few read-only binds (the system's
  libraries, Python and the installed packages, never a home directory, the repository's
  run folders or the compile cache), ``/tmp`` is a private tmpfs, ``/proc`` shows only its
  own PID namespace, and it dies with its parent. bubblewrap over our own ``unshare``
  calls: it is small, audited and does the mount set-up (pivot_root, no_new_privs) that
  is easy to get wrong.
- **seccomp**, which the tracer installs on itself (:func:`seal`) after its imports and
  before it reads any candidate: no process start (fork, vfork, execve, clone without
  CLONE_THREAD), no socket, no ptrace, no namespace or mount calls, no kernel keyring,
  BPF or io_uring. Threads are allowed: XLA's CPU client starts them. Memory is capped by
  RLIMIT_AS and threads by RLIMIT_NPROC in its own user namespace; since it can start no
  process, those limits cover everything it can run. The trusted side kills it at a
  wall-clock limit.

Where bubblewrap is missing or cannot make namespaces, :func:`status` says why and the
caller refuses to run candidates unless ``LIMEN_UNSAFE_NO_SANDBOX=1`` (``limen
--unsafe-no-sandbox``): then the tracer is an ordinary child process, still with seccomp
where the kernel has it, and still never the process that trains or scores.
"""

from __future__ import annotations

import ctypes
import os
import platform
import resource
import shutil
import struct
import subprocess
import sys
from functools import lru_cache

UNSAFE_ENV = "LIMEN_UNSAFE_NO_SANDBOX"
NOBODY = 65534

# x86_64 system call numbers the tracer may never make.
_DENIED_X86_64 = {
    "fork": 57, "vfork": 58, "execve": 59, "execveat": 322, "socket": 41, "socketpair": 53,
    "connect": 42, "bind": 49, "listen": 50, "accept": 43, "accept4": 288, "ptrace": 101,
    "process_vm_readv": 310, "process_vm_writev": 311, "mount": 165, "umount2": 166,
    "pivot_root": 155, "chroot": 161, "unshare": 272, "setns": 308, "bpf": 321,
    "perf_event_open": 298, "keyctl": 250, "add_key": 248, "request_key": 249,
    "userfaultfd": 323, "io_uring_setup": 425, "io_uring_enter": 426,
    "io_uring_register": 427, "open_by_handle_at": 304, "name_to_handle_at": 303,
    "init_module": 175, "finit_module": 313, "delete_module": 176, "kexec_load": 246,
    "reboot": 169, "swapon": 167, "swapoff": 168, "mknod": 133, "mknodat": 259,
    "personality": 135, "pidfd_open": 434, "pidfd_getfd": 438,
}
_CLONE, _CLONE3 = 56, 435
_CLONE_THREAD = 0x00010000
_AUDIT_ARCH_X86_64 = 0xC000003E
_EPERM, _ENOSYS = 1, 38
_RET_ALLOW, _RET_ERRNO, _RET_KILL = 0x7FFF0000, 0x00050000, 0x80000000  # KILL_PROCESS
_PR_SET_NO_NEW_PRIVS, _PR_SET_SECCOMP, _SECCOMP_MODE_FILTER = 38, 22, 2


def _bpf(code: int, jt: int, jf: int, k: int) -> bytes:
    return struct.pack("HBBI", code, jt, jf, k & 0xFFFFFFFF)


def seccomp_program() -> bytes:
    """The filter as classic BPF: the architecture must be x86_64; denied calls fail with
    EPERM; ``clone`` only with CLONE_THREAD; ``clone3`` answers ENOSYS, so that libc falls
    back to ``clone``, whose flags a filter can read (clone3's are behind a pointer)."""
    ld_w, jeq, jset, ret = 0x20, 0x15, 0x45, 0x06
    denied = sorted(n for n in _DENIED_X86_64.values() if n >= 0)
    out = [_bpf(ld_w, 0, 0, 4), _bpf(jeq, 1, 0, _AUDIT_ARCH_X86_64), _bpf(ret, 0, 0, _RET_KILL),
           _bpf(ld_w, 0, 0, 0)]
    out.append(_bpf(0x35, 0, 1, 0x40000000))  # jge: the x32 ABI's numbers
    out.append(_bpf(ret, 0, 0, _RET_ERRNO | _EPERM))
    for nr in denied:
        out += [_bpf(jeq, 0, 1, nr), _bpf(ret, 0, 0, _RET_ERRNO | _EPERM)]
    out += [_bpf(jeq, 0, 1, _CLONE3), _bpf(ret, 0, 0, _RET_ERRNO | _ENOSYS)]
    out += [_bpf(jeq, 0, 3, _CLONE), _bpf(ld_w, 0, 0, 16),  # args[0], its low 32 bits
            _bpf(jset, 1, 0, _CLONE_THREAD), _bpf(ret, 0, 0, _RET_ERRNO | _EPERM)]
    out.append(_bpf(ret, 0, 0, _RET_ALLOW))
    return b"".join(out)


def _vm_size_mb() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) // 1024
    return 0


def seal(memory_mb: int, threads: int = 512) -> list[str]:
    """Wall this process in from the inside, for good: no new privileges, the seccomp
    filter, no core files, small files only, ``memory_mb`` more address space than it
    holds now, capped threads. Returns what
    could not be applied (empty on an x86_64 Linux kernel with seccomp)."""
    missing = []
    # The address space the imports already hold (threads' stacks, XLA's arenas) plus the
    # candidate's budget.
    held = _vm_size_mb()
    for limit, value in ((resource.RLIMIT_CORE, 0), (resource.RLIMIT_FSIZE, 16 << 20),
                         (resource.RLIMIT_AS, (held + memory_mb) << 20),
                         (resource.RLIMIT_NPROC, threads)):
        try:
            resource.setrlimit(limit, (value, value))
        except (ValueError, OSError) as e:
            missing.append(f"rlimit {limit}: {e}")
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0) != 0:
        missing.append("no_new_privs")
    if platform.machine() != "x86_64":
        return missing + [f"seccomp: no filter for {platform.machine()}"]
    prog = seccomp_program()
    buf = ctypes.create_string_buffer(prog, len(prog))

    class SockFprog(ctypes.Structure):
        _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.c_void_p)]

    fprog = SockFprog(len(prog) // 8, ctypes.cast(buf, ctypes.c_void_p))
    if libc.prctl(_PR_SET_SECCOMP, _SECCOMP_MODE_FILTER, ctypes.byref(fprog), 0, 0) != 0:
        missing.append(f"seccomp: {os.strerror(ctypes.get_errno())}")
    return missing


def unsafe() -> bool:
    return os.environ.get(UNSAFE_ENV, "") not in ("", "0")


def _binds() -> list[str]:
    """Read-only binds: the system's libraries and binaries, Python, and the folders our
    packages and their dependencies are imported from (not the folders above them)."""
    import limen

    paths = ["/usr", "/lib", "/lib64", "/lib32", "/bin", "/sbin", "/etc/ld.so.cache",
             "/etc/ld.so.conf", "/etc/ld.so.conf.d", "/etc/localtime", "/etc/alternatives"]
    paths += [sys.prefix, sys.base_prefix, sys.exec_prefix, os.path.dirname(sys.executable)]
    paths += [p for p in sys.path if p and os.path.isdir(p)
              and os.path.basename(p.rstrip("/")) in ("site-packages", "dist-packages", "site")]
    paths.append(os.path.dirname(os.path.dirname(os.path.abspath(limen.__file__))) + "/limen")
    try:  # a state class a task file defines unpickles from there
        from limen.core.task import task_package
        paths += [os.path.abspath(p) for p in task_package().__path__]
    except ImportError:
        pass
    out, seen = [], set()
    for p in paths:
        real = os.path.realpath(p)
        if os.path.exists(p) and p not in seen:
            seen.add(p)
            out += ["--ro-bind", real, p]
    return out


def bwrap_argv() -> list[str]:
    # /tmp's tmpfs before the binds, so that packages installed under /tmp stay visible
    return [shutil.which("bwrap") or "bwrap", "--unshare-all", "--die-with-parent",
            "--new-session", "--cap-drop", "ALL", "--uid", str(NOBODY), "--gid", str(NOBODY),
            "--proc", "/proc", "--dev", "/dev", "--tmpfs", "/tmp", *_binds(),
            "--chdir", "/tmp", "--clearenv"]


def tracer_env(extra: dict | None = None) -> dict:
    """The tracer's whole environment: nothing of the user's but what Python and JAX need."""
    # The parent's import path (a checkout on PYTHONPATH, say): inside the wall only the
    # bound folders of it exist.
    path = os.pathsep.join(p for p in sys.path if os.path.isabs(p) and os.path.isdir(p))
    env = {"PATH": "/usr/bin:/bin", "HOME": "/tmp", "LANG": "C.UTF-8", "JAX_PLATFORMS": "cpu",
           "PYTHONDONTWRITEBYTECODE": "1", "PYTHONNOUSERSITE": "1", "TMPDIR": "/tmp",
           "PYTHONPATH": path}
    for name in ("_ROS_WHEELS_BOOTSTRAP_COMPLETE", "JAX_ENABLE_X64", "LD_LIBRARY_PATH",
                 "PYTHONHASHSEED", "COVERAGE_PROCESS_START"):
        if name in os.environ:
            env[name] = os.environ[name]
    env.update(extra or {})
    return env


def command(argv: list[str], walled: bool, as_nobody: bool) -> tuple[list[str], dict, dict]:
    """(argv, env, Popen keywords) that run ``argv`` inside the wall (or, with ``walled``
    False, as a plain child with the same scrubbed environment). ``as_nobody``: root
    starts bubblewrap as ``nobody``, so that outside its namespace it is nobody too."""
    env = tracer_env()
    if not walled:
        return argv, env, {}
    wrapped = bwrap_argv()
    for k, v in env.items():
        wrapped += ["--setenv", k, v]
    who = {"user": NOBODY, "group": NOBODY, "extra_groups": []} if as_nobody else {}
    return wrapped + ["--", *argv], {}, who


@lru_cache(maxsize=1)
def status() -> tuple[bool, bool, str]:
    """(walled, as_nobody, why): whether bubblewrap can wall a tracer in here, whether it
    runs as ``nobody`` outside its namespace too (as root, where nobody can read Python),
    and what is missing when it cannot."""
    if not shutil.which("bwrap"):
        return False, False, ("bubblewrap (bwrap) is not installed: apt-get install bubblewrap "
                              "(Debian/Ubuntu), dnf install bubblewrap (Fedora)")
    probe = [sys.executable, "-s", "-c", "import limen.safety.tracer"]
    tries = [True, False] if os.geteuid() == 0 else [False]
    why = ""
    for nobody in tries:
        argv, env, who = command(probe, True, nobody)
        try:
            r = subprocess.run(argv, env=env, capture_output=True, timeout=120,
                               stdin=subprocess.DEVNULL, **who)
        except (OSError, subprocess.SubprocessError) as e:
            why = str(e)
            continue
        if r.returncode == 0:
            return True, nobody, ""
        why = r.stderr.decode(errors="replace").strip().splitlines()[-1:] or [f"status {r.returncode}"]
        why = why[0]
    return False, False, f"bubblewrap could not start a walled Python: {why}"


def require() -> bool:
    """Whether tracers are walled; raises where they cannot be and the user has not said
    ``--unsafe-no-sandbox``."""
    if unsafe():
        return False
    walled, _, why = status()
    if not walled:
        raise RuntimeError(f"generated code cannot be walled in on this machine: {why}. "
                           "Fix that, or run with --unsafe-no-sandbox (LIMEN_UNSAFE_NO_SANDBOX=1) "
                           "to trace candidates in an ordinary child process")
    return True
