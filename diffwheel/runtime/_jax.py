"""JAX as the model needs it: float64, switched on when the model is imported, and a
persistent compilation cache that the command line switches on (`enable_cache`) so that
a second process reuses the compiled programs.

Float64 is JAX's global `jax_enable_x64`, switched on by `import diffwheel`'s first model
module (the README says so): the model's inputs are float64 leaves that may be traced by
the user's own `jit`, `vmap` and `grad`, which a setting local to diffwheel's calls could
not reach. The compilation cache is left alone: importing diffwheel does not redirect the
cache of the user's own programs; `diffwheel.enable_cache()` opts in.

The cache is JAX's own (`jax_compilation_cache_dir`): an entry is keyed on the program,
its shapes, the compiler options and the JAX, jaxlib and XLA versions, so that it can
change the time of an answer, never the answer. It lives in the user's cache directory
(`platformdirs`), `DIFFWHEEL_CACHE_DIR` moves it and `DIFFWHEEL_CACHE_DIR=""` switches it
off; a cache directory the user set for JAX is left as it is. It is bounded (`CACHE_BYTES`,
the least recently used entries evicted), so that JAX locks it and processes may share it.
A directory that cannot be used costs one warning line and leaves compiling as it was; a
damaged entry is JAX's to skip (it warns and compiles).
"""

from __future__ import annotations

import os

import jax

from ._host import CACHE_ENV, cache_directory
from ._warnings import warn

jax.config.update("jax_enable_x64", True)

# The compilation cache's bound in bytes: far above what diffwheel's programs take.
CACHE_BYTES = 2 * 1024**3

# The folder of the cache `enable_cache` switched on (None if off or not usable), where
# the stored traces (`_traces`) go too.
enabled_directory: str | None = None


def _usable(path: str) -> str | None:
    """Why `path` cannot hold the cache, or None if it can (a file is written and removed)."""
    try:
        os.makedirs(path, exist_ok=True)
        probe = os.path.join(path, f".probe-{os.getpid()}")
        with open(probe, "w") as f:
            f.write("ok")
        os.remove(probe)
    except OSError as err:
        return err.strerror or str(err)
    return None


def enable_cache(path: str | None = None) -> str | None:
    """Switch on JAX's persistent compilation cache in diffwheel's folder (`path`, default
    `DIFFWHEEL_CACHE_DIR` or the user's cache directory), for every program this process
    compiles from now on, the user's own too; the command line does it for its commands.

    A cache folder already set for JAX is left as it is, and `DIFFWHEEL_CACHE_DIR=""`
    leaves the cache off. **Returns:** the folder diffwheel's stored traces use (None if
    the cache is not diffwheel's or not usable; a folder that cannot be used costs one
    warning line).
    """
    global enabled_directory
    if enabled_directory is not None or jax.config.jax_compilation_cache_dir:
        return enabled_directory
    path = cache_directory() if path is None else os.fspath(path)
    if path is None:
        return None
    why = _usable(path)
    if why is not None:
        warn(f"compilation cache {path} is not usable ({why}); compiling every time "
             f"(set {CACHE_ENV} to another folder, or to '' to switch the cache off)")
        return None
    jax.config.update("jax_compilation_cache_dir", path)
    if jax.config.jax_compilation_cache_max_size == -1:   # not the user's own choice
        # A bound makes JAX take a file lock around every read and write of an entry (and
        # evict the least recently used): processes that share the folder (the resident
        # server, a command run beside it, parallel test workers) never read an entry
        # another is writing.
        jax.config.update("jax_compilation_cache_max_size", CACHE_BYTES)
    if jax.config.jax_compilation_cache_max_size != -1:
        _stamp_unstamped(path)
    enabled_directory = path
    # Every program, however quick to compile: the command line compiles many small ones.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return path


def _stamp_unstamped(path: str) -> None:
    """Give each entry of the cache at `path` that has no access stamp one (its write
    time). A bounded cache reads every entry's stamp before it writes a new entry (to
    find the least recently used), and an unstamped one makes every write fail with a
    warning: the entries of a cache written without a bound (an earlier diffwheel, a
    program of the user's own) have none."""
    import filelock
    from jax._src import lru_cache  # the suffixes of JAX's entry files, not a copy of them

    cache, stamp = getattr(lru_cache, "_CACHE_SUFFIX", "-cache"), getattr(lru_cache, "_ATIME_SUFFIX", "-atime")
    try:
        with os.scandir(path) as folder:
            names = {entry.name for entry in folder}
    except OSError:
        return
    unstamped = [n for n in names if n.endswith(cache) and n.removesuffix(cache) + stamp not in names]
    if not unstamped:
        return
    try:
        with filelock.FileLock(os.path.join(path, ".lockfile"), timeout=10):  # JAX's own lock of the folder
            for name in unstamped:
                entry, mark = os.path.join(path, name), os.path.join(path, name.removesuffix(cache) + stamp)
                if os.path.exists(entry) and not os.path.exists(mark):
                    with open(mark, "wb") as f:
                        f.write(os.stat(entry).st_mtime_ns.to_bytes(8, "little"))
    except (OSError, filelock.Timeout):
        pass  # as before: JAX warns at a write and compiles
