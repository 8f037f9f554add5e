"""Compiled programs kept on disk, so that a second process neither traces nor compiles.

JAX's compilation cache (`_jax`) keeps compiled executables, but a process finds one only
by tracing the Python model again and lowering it to the program that keys it: a fraction
of a second for one point, seconds for the optimiser's solver. Here each `jit` entry point
called at concrete inputs is compiled once for its input shapes (`jit(...).lower(...)
.compile()`, placed on the default device) and the executable is stored beside the
compilation cache (`jax.experimental.serialize_executable`); a later process loads it and
calls it, with no tracing, lowering or cache lookup.

An entry's key is a hash of the function's name, the source of diffwheel and its
optimiser, the versions of the packages that shape a trace or compile it, the backend, the
device count, the processor (an executable is machine code), `XLA_FLAGS`, the compiler
options, the JAX settings that change a trace, and the input pytree's structure, paths,
shapes and dtypes: anything that could change the program changes the key, so that a
stored executable can change the time of an answer, never the answer. The stored program
is the one every process runs, cached or not: a process that finds no entry runs the
executable it has just compiled. A damaged entry costs one warning line and a new compile;
a function whose executable cannot be stored (host callbacks) runs under plain `jax.jit`.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import importlib.util
import inspect
import math
import os
import pickle
import platform
import sys
import tempfile
from pathlib import Path

import jax
import numpy as np
from jax.experimental import serialize_executable

from . import _jax

# The packages whose code a trace runs or compiles: a new version may make another program.
_TRACED_PACKAGES = ("jax", "jaxlib", "equinox", "optax", "numpy")
# JAX settings that change what a trace computes.
_TRACE_SETTINGS = ("jax_enable_x64", "jax_default_matmul_precision", "jax_numpy_dtype_promotion",
                   "jax_debug_nans", "jax_debug_infs", "jax_disable_jit")
_SUFFIX = ".executable"
# A compiler option at its default value (no other code), so that a stored program has a
# compilation-cache key of its own.
_OWN_KEY = {"xla_embed_ir_in_executable": False}


class _Entry:
    """A compiled program ready to run: `run(*leaves)` -> output leaves, the output's
    structure, and the file it was loaded from (None once it has run, or if compiled here)."""

    def __init__(self, compiled, skeleton, path: Path | None = None):
        self.run = compiled
        self.out_tree = jax.tree.structure(skeleton)
        self.path = path


@functools.cache
def code_fingerprint() -> str:
    """Hash of the source of diffwheel (with `diffwheel.optim`) and the versions of the
    packages it traces through: a result from other code, even in the last bit, is never
    taken for this code's."""
    digest = hashlib.sha256()
    for package in _TRACED_PACKAGES:
        try:
            digest.update(f"{package}={importlib.metadata.version(package)};".encode())
        except importlib.metadata.PackageNotFoundError:
            digest.update(f"{package}=none;".encode())
    folders = [Path(__file__).parent]
    optim = importlib.util.find_spec("diffwheel.optim")
    if optim is not None and optim.origin is not None:
        folders.append(Path(optim.origin).parent)
    for folder in folders:
        for source in sorted(folder.rglob("*.py")):
            digest.update(str(source.relative_to(folder)).encode())
            digest.update(source.read_bytes())
    return digest.hexdigest()


@functools.cache
def _machine() -> str:
    """The processor an executable is compiled for: its architecture and, on Linux, its
    model and instruction-set flags."""
    described = platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            lines = [line for line in f if line.startswith(("model name", "flags", "Features"))]
        described += "".join(sorted(set(lines)))
    except OSError:
        described += platform.processor()
    return described


def _directory() -> Path | None:
    """The folder of stored executables, inside diffwheel's compilation cache; None where that
    cache is off or not usable (`_jax` has said so)."""
    cache = _jax.enabled_directory
    return None if cache is None else Path(cache) / "executables"


def storable(fun) -> bool:
    """Whether `fun`'s trace is fixed by its inputs and diffwheel's source, which the key
    holds: a function of diffwheel's own, closing over no values."""
    return fun.__module__.split(".")[0] == "diffwheel" and not getattr(fun, "__closure__", None)


def _strong(leaves) -> tuple | None:
    """The input leaves with weak types made strong, and their (shape, dtype); None if a
    leaf is a tracer or not an array.

    The model computes in float64 whatever its inputs' types, and a weakly typed input
    (a Python float) would make another program to compile."""
    strong, signature = [], []
    for leaf in leaves:
        if isinstance(leaf, jax.core.Tracer):
            return None
        try:
            aval = jax.typeof(leaf)
        except TypeError:
            return None
        strong.append(np.asarray(leaf) if aval.weak_type else leaf)
        signature.append((aval.shape, aval.dtype))
    return strong, tuple(signature)


def _key(name: str, tree, paths, signature, options: str) -> str:
    settings = tuple(str(getattr(jax.config, k, None)) for k in _TRACE_SETTINGS)
    described = repr((name, repr(tree), paths, signature, jax.default_backend(), jax.device_count(), _machine(),
                      os.environ.get("XLA_FLAGS", ""), options, settings))
    return hashlib.sha256((code_fingerprint() + described).encode()).hexdigest()


def _warn(message: str) -> None:
    print(f"diffwheel: warning: {message}", file=sys.stderr)


class StoredFunction:
    """`fun` run through stored executables at concrete inputs, and through its `jax.jit`
    under an outer transformation or where no executable can be stored.

    **Arguments:**

    - `fun`: the function.
    - `jitted`: `jitted()` -> its `jax.jit`, made at the first call that needs it.
    - `compiler_options`: `compiler_options()` -> the XLA options to compile with, asked
      for only when compiling; `options_key`: a string that fixes them (the key holds it).
    - `static_argnames`: arguments that are part of the program: their values go into the
      key by their `repr`, so they must be plain values (strings, numbers, tuples, frozen
      dataclasses); a value whose repr names an object's address runs the `jax.jit`.
    """

    def __init__(self, fun, jitted, compiler_options, options_key: str, static_argnames=()):
        self.fun, self.jitted, self.compiler_options, self.options_key = fun, jitted, compiler_options, options_key
        self.name = f"{fun.__module__}.{fun.__qualname__}"
        self.static = tuple(static_argnames)
        self.signature = inspect.signature(fun)
        self.entries: dict = {}

    @functools.cached_property
    def fallback(self):
        return self.jitted()

    def __call__(self, *args, **kwargs):
        bound = self.signature.bind(*args, **kwargs)
        bound.apply_defaults()
        static = {k: bound.arguments[k] for k in self.static}
        names = tuple(k for k in bound.arguments if k not in static)
        described = repr(sorted(static.items()))
        if " at 0x" in described:
            return self.fallback(*args, **kwargs)
        leaves_paths, tree = jax.tree_util.tree_flatten_with_path(tuple(bound.arguments[k] for k in names))
        converted = _strong([leaf for _, leaf in leaves_paths])
        if converted is None:
            return self.fallback(*args, **kwargs)
        leaves, signature = converted
        memo = (tree, signature, described)

        def make():
            paths = tuple(jax.tree_util.keystr(path) for path, _ in leaves_paths)
            entry = self.entries[memo] = self._entry(tree, paths, signature, names, static, described)
            return entry

        entry = self.entries.get(memo)
        if entry is None:
            entry = make()
        if entry is False:
            return self.fallback(*args, **kwargs)
        if entry.path is not None:  # loaded from disk: its first run shows it works
            try:
                out = jax.block_until_ready(entry.run(*leaves))
            except jax.errors.JaxRuntimeError as err:
                _warn(f"stored executable {entry.path} does not run ({str(err).splitlines()[0]}); compiling again")
                entry.path.unlink(missing_ok=True)
                entry = make()
                out = entry.run(*leaves)
            entry.path = None
            return jax.tree.unflatten(entry.out_tree, out)
        return jax.tree.unflatten(entry.out_tree, entry.run(*leaves))

    def _entry(self, tree, paths, signature, names, static, described):
        """The stored executable for these inputs, compiled and stored if there is none;
        False if `fun` cannot be compiled this way or its executable not serialised."""
        folder = _directory()
        key = _key(self.name, tree, (names, paths, described), signature, self.options_key)
        path = None if folder is None else folder / (key + _SUFFIX)
        if path is not None and path.exists():
            try:
                stored = pickle.loads(path.read_bytes())
                # On the device it was compiled for, not on all of them (several CPU devices).
                loaded = serialize_executable.deserialize_and_load(*stored["executable"],
                                                                   execution_devices=jax.devices()[:1])
                return _Entry(loaded, stored["skeleton"], path)
            except Exception as err:  # a damaged or foreign file: compile again, and replace it
                _warn(f"stored executable {path} is not usable ({type(err).__name__}); compiling again")
        fun, out_trees = self.fun, []

        def flat(*leaves):
            arguments = dict(zip(names, jax.tree.unflatten(tree, leaves)))
            out, out_tree = jax.tree.flatten(fun(**arguments, **static))
            out_trees.append(out_tree)
            return out

        flat.__name__ = self.fun.__name__  # what the compile log and the compilation cache call it
        # Every input placed on the default device, whether it comes from NumPy or is
        # already there: one executable for both.
        device = jax.sharding.SingleDeviceSharding(jax.devices()[0])
        inputs = [jax.ShapeDtypeStruct(shape, dtype, sharding=device) for shape, dtype in signature]
        try:
            compiled = (jax.jit(flat, compiler_options=self.compiler_options()).lower(*inputs).compile()
                        if path is None else _compile_afresh(flat, self.compiler_options(), inputs))
            executable = serialize_executable.serialize(compiled) if path is not None else None
        except Exception:  # not compilable ahead of time or not serialisable (a host callback): plain jit
            return False
        skeleton = out_trees[0].unflatten([0] * out_trees[0].num_leaves)
        if path is not None:
            _store(path, {"executable": executable, "skeleton": skeleton})
        return _Entry(compiled, skeleton)


def _compile_afresh(flat, compiler_options: dict, inputs: list):
    """`flat` compiled for `inputs`, never through JAX's compilation cache: XLA:CPU does
    not serialise an executable that the cache loaded whole (loaded again, it lacks
    functions). An option set to its default value (`_OWN_KEY`) keys these programs apart
    in that cache, and a minimum compile time no compile reaches keeps them out of it."""
    minimum = jax.config.jax_persistent_cache_min_compile_time_secs
    jax.config.update("jax_persistent_cache_min_compile_time_secs", math.inf)
    try:
        return jax.jit(flat, compiler_options={**compiler_options, **_OWN_KEY}).lower(*inputs).compile()
    finally:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", minimum)


def _store(path: Path, entry: dict) -> None:
    """Write `entry` to `path` atomically; a folder that cannot take it costs one warning."""
    temporary = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=".tmp-", delete=False) as f:
            temporary = f.name
            f.write(pickle.dumps(entry))
        os.replace(temporary, path)
    except OSError as err:
        _warn(f"cannot store a compiled program in {path.parent} ({err.strerror or err}); the next process compiles again")
        if temporary is not None:
            Path(temporary).unlink(missing_ok=True)
