"""The package's layers: every module imports alone, no import cycle (lazy imports
included), and importing diffwheel leaves the user's JAX compilation cache alone while
switching float64 on, as the README says."""

import ast
import json
import os
import pathlib
import subprocess
import sys
import textwrap

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "diffwheel"


def _modules() -> dict:
    """{module name: path} of every module of the package (optim through its link)."""
    out = {}
    # rglob does not follow the link diffwheel/optim -> ../optim: its modules are added.
    for path in sorted([*PACKAGE.rglob("*.py"), *(PACKAGE / "optim").glob("*.py")]):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        name = ".".join(rel.parts)
        out[name.removesuffix(".__init__")] = path
    return out


def _imports(name: str, path: pathlib.Path, names: set) -> set:
    """The package's modules that `name` imports, at any depth of its code."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([node.module] if node.module else []))
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        for target in targets:
            while target and target not in names:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def test_no_import_cycle_anywhere_in_the_package():
    modules = _modules()
    graph = {m: _imports(m, p, set(modules)) for m, p in modules.items()}
    # Tarjan's strongly connected components; a component of two or more is a cycle.
    index, low, stack, on, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while (w := stack.pop()) != v:
                on.discard(w)
                component.append(w)
            on.discard(v)
            if component:
                cycles.append(sorted([v, *component]))

    for module in graph:
        if module not in index:
            visit(module)
    assert len(graph) > 40 and "diffwheel.optim._solver" in graph
    assert not cycles, f"import cycles: {cycles}"


def test_the_import_contracts_hold():
    """The layers of pyproject.toml's import-linter contracts (as CI runs them)."""
    linter = pathlib.Path(sys.executable).parent / "lint-imports"
    if not linter.exists():
        pytest.skip("import-linter is not installed (the test extra installs it)")
    done = subprocess.run([str(linter)], cwd=PACKAGE.parent, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert "0 broken" in done.stdout


# In one interpreter, each module imported with none of the package's modules loaded. The
# third-party ones stay loaded: an import knot is the package's own, and JAX then starts
# once, not once a module.
_IMPORT_EACH_ALONE = """
import importlib, json, sys, traceback
failed = {}
for module in sys.argv[1:]:
    for loaded in [m for m in sys.modules if m.split(".")[0] in ("diffwheel", "optim")]:
        del sys.modules[loaded]
    try:
        importlib.import_module(module)
    except BaseException:
        failed[module] = traceback.format_exc()[-1000:]
print(json.dumps(failed))
"""


def test_every_module_imports_alone():
    modules = [m for m in _modules() if not m.endswith("__main__")]
    done = subprocess.run([sys.executable, "-c", _IMPORT_EACH_ALONE, *modules], capture_output=True, text=True,
                          env={**os.environ, "DIFFWHEEL_CACHE_DIR": ""})
    assert done.returncode == 0, done.stderr[-2000:]
    failed = json.loads(done.stdout.splitlines()[-1])
    assert len(modules) > 40 and not failed, failed


def _run(code: str, cache: pathlib.Path) -> str:
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          env={**os.environ, "DIFFWHEEL_CACHE_DIR": str(cache)}, check=True)
    return done.stdout.strip()


def test_importing_diffwheel_leaves_the_users_compilation_cache_alone(tmp_path):
    """After `import diffwheel` and a model call, a user's own jitted program is compiled
    without diffwheel's cache folder; `dw.enable_cache()` is the opt-in."""
    cache = tmp_path / "cache"
    out = _run("""
        import jax, jax.numpy as jnp
        import diffwheel as dw
        dw.evaluate(dw.Wheel(diameter=0.3, width=0.15), dw.soil_preset("liu2012"), 40.0, 0.2, 0.4)
        print(jax.config.jax_compilation_cache_dir)
        jax.jit(lambda x: jnp.sin(x) * 3.0 + x ** 2)(jnp.arange(5.0)).block_until_ready()
    """, cache)
    assert out == "None"
    assert not cache.exists() or not any(cache.rglob("*")), sorted(cache.rglob("*"))
    out = _run("""
        import jax, jax.numpy as jnp
        import diffwheel as dw
        print(dw.enable_cache())
        jax.jit(lambda x: jnp.cos(x) * 5.0 - x ** 3)(jnp.arange(7.0)).block_until_ready()
    """, cache)
    assert out == str(cache)
    assert any(p.is_file() for p in cache.iterdir())


def test_the_cache_is_locked_for_processes_that_share_it(tmp_path):
    """`enable_cache` bounds the cache, so that JAX takes its file lock around each entry's
    read and write (processes sharing the folder never read a half-written entry), and a
    second process reads the first one's entry instead of compiling; a bound the user set
    is kept."""
    cache = tmp_path / "cache"
    program = """
        import jax, jax.numpy as jnp
        import diffwheel as dw
        {before}
        dw.enable_cache()
        print(jax.config.jax_compilation_cache_max_size)
        jax.jit(lambda x: jnp.tanh(x) * 7.0 + x ** 5)(jnp.arange(3.0)).block_until_ready()
    """
    first = _run(program.format(before=""), cache)
    from diffwheel.runtime._jax import CACHE_BYTES
    assert first == str(CACHE_BYTES)
    assert (cache / ".lockfile").exists()
    entries = sorted(p.name for p in cache.iterdir() if p.name.endswith("-cache"))
    assert entries, sorted(cache.iterdir())
    # A read of an entry stamps its access time (the bound's LRU record).
    stamps = {p.name: p.read_bytes() for p in cache.iterdir() if p.name.endswith("-atime")}
    assert _run(program.format(before=""), cache) == first
    read = [n for n, b in stamps.items() if (cache / n).read_bytes() != b]
    assert read, "the second process compiled instead of reading the cache"
    assert sorted(p.name for p in cache.iterdir() if p.name.endswith("-cache")) == entries
    own = _run(program.format(before='jax.config.update("jax_compilation_cache_max_size", 12345678)'), cache)
    assert own == "12345678"


def test_a_cache_written_without_a_bound_is_used_with_it(tmp_path):
    """Entries written without a bound (an earlier diffwheel, a program of the user's own)
    have no access stamp, and a bounded cache reads every entry's stamp before it writes:
    `enable_cache` stamps them, so that the cache keeps working, without warnings."""
    cache = tmp_path / "cache"
    unbounded = """
        import jax, jax.numpy as jnp
        jax.config.update("jax_compilation_cache_dir", {cache!r})
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.jit(lambda x: jnp.sin(x) * 3.0 + x ** 3)(jnp.arange(3.0)).block_until_ready()
    """.format(cache=str(cache))
    _run(unbounded, cache)
    old = sorted(p.name for p in cache.iterdir() if p.name.endswith("-cache"))
    assert old and not [p for p in cache.iterdir() if p.name.endswith("-atime")]
    bounded = """
        import warnings
        import jax, jax.numpy as jnp
        import diffwheel as dw
        dw.enable_cache()
        with warnings.catch_warnings(record=True) as said:
            warnings.simplefilter("always")
            jax.jit(lambda x: jnp.tanh(x) * 7.0 + x ** 5)(jnp.arange(3.0)).block_until_ready()
        print([str(w.message) for w in said if "cache" in str(w.message)])
    """
    assert _run(bounded, cache) == "[]"
    entries = sorted(p.name for p in cache.iterdir() if p.name.endswith("-cache"))
    assert set(old) < set(entries)  # the new program's entry was written
    stamps = {p.name.removesuffix("-atime") for p in cache.iterdir() if p.name.endswith("-atime")}
    assert {e.removesuffix("-cache") for e in entries} == stamps


def test_float64_is_switched_on_by_the_model_as_documented():
    """The README's promise: diffwheel computes in float64 and switches JAX's x64 on when
    the model is first used; `import diffwheel` alone changes nothing."""
    out = subprocess.run([sys.executable, "-c", textwrap.dedent("""
        import jax, jax.numpy as jnp
        import diffwheel as dw
        before = jax.config.jax_enable_x64
        p = dw.evaluate(dw.Wheel(diameter=0.3, width=0.15), dw.soil_preset("liu2012"), 40.0, 0.2, 0.4)
        print(before, jax.config.jax_enable_x64, jnp.asarray(p.chi).dtype, jnp.zeros(1).dtype)
    """)], capture_output=True, text=True, check=True, env={**os.environ, "DIFFWHEEL_CACHE_DIR": ""}).stdout.split()
    assert out == ["False", "True", "float64", "float64"]
    readme = (PACKAGE.parent / "README.md").read_text()
    assert "jax_enable_x64" in readme
