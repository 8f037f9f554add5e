"""The command line's resident server: a served command prints byte for byte what it
prints in a process of its own, a second command is answered by the same server, and
an interrupted command, a killed server and a removed cache folder each leave a state
from which the next command answers."""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

from diffwheel.cli import _client

POINT = ["evaluate", "--diameter", "0.3", "--width", "0.15", "--load", "49", "--slip", "0.3"]
# A first `optimise` compiles its solver for many seconds: a command to interrupt.
DESIGN = ["optimise", "--load", "32.7", "--diameter-range", "0.2", "0.4", "--width-range", "0.1", "0.2",
          "--slip-range", "0.05", "0.6", "--max-torque", "1.5", "--json"]


def environment(cache, served=True):
    env = dict(os.environ, DIFFWHEEL_CACHE_DIR=str(cache))
    env["DIFFWHEEL_SERVER"] = "on" if served else "off"
    return env


def run(args, env, **kw):
    return subprocess.run([sys.executable, "-m", "diffwheel", *args], capture_output=True, text=True, env=env, **kw)


def run_python(code, env):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)


def alive(pid: int) -> bool:
    """Whether process `pid` runs (a zombie, exited but not yet reaped, does not)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def status(env, timeout=30):
    out = run(["server", "status", "--json"], env, timeout=timeout)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """A cache folder whose server the tests start; every server of it stopped at the end."""
    cache = tmp_path_factory.mktemp("served")
    env = environment(cache)
    yield cache, env
    run(["server", "stop"], env, timeout=60)


def test_a_served_command_prints_what_it_prints_in_its_own_process(served, tmp_path):
    cache, env = served
    own = environment(tmp_path, served=False)
    for args in (POINT + ["--json"], POINT, POINT[:-2] + ["--slip", "1.5"], ["soils", "--json"],
                 ["evaluate", "--help"]):
        here, there = run(args, own), run(args, env)
        assert (there.returncode, there.stdout, there.stderr) == (here.returncode, here.stdout, here.stderr), args
    assert run(POINT[:-2] + ["--slip", "1.5"], env).returncode == 2
    assert status(own) == []  # DIFFWHEEL_SERVER=off starts none
    # Relative paths are the caller's: the server works in the caller's directory.
    (tmp_path / "soft.toml").write_text('preset = "liu2012"\nK = 0.02\n')
    soft = POINT + ["--json", "--soil", "soft.toml"]
    here, there = run(soft, own, cwd=tmp_path), run(soft, env, cwd=tmp_path)
    assert there.returncode == 0 and there.stdout == here.stdout


def test_a_served_fit_writes_what_it_writes_in_its_own_process(served, tmp_path):
    import fit_data as fd

    cache, env = served
    args = ["fit", "tests.csv", "--fit", "n,K", "--starts", "4", "--json", "--out", "calibrated"]
    runs = {}
    for name, where in (("own", environment(cache, served=False)), ("served", env)):  # the cache, compiled once
        (tmp_path / name).mkdir()
        measured = fd.noisy(fd.series(wheels=fd.WHEELS[:1], loads=fd.LOADS[:1]), 3, with_sd=True)
        fd.write_csv(tmp_path / name / "tests.csv", measured)
        out = run(args, where, cwd=tmp_path / name)
        runs[name] = (out.returncode, out.stdout, out.stderr,
                      {f.name: f.read_bytes() for f in (tmp_path / name / "calibrated").iterdir()})
    assert runs["served"][0] == 0, runs["served"][2]
    assert runs["served"] == runs["own"]
    assert {"soil.toml", "fit.json", "REPORT.md", "fit.png"} <= set(runs["served"][3])


def test_later_commands_are_answered_by_the_same_server(served):
    _, env = served
    run(POINT, env)
    before = status(env)
    assert len(before) == 1
    run(POINT[:-2] + ["--slip", "0.2"], env)
    after = status(env)
    assert [s["pid"] for s in after] == [before[0]["pid"]]
    assert after[0]["served"] == before[0]["served"] + 1


def test_commands_started_together_start_one_server(tmp_path):
    env = environment(tmp_path)
    callers = [subprocess.Popen([sys.executable, "-m", "diffwheel", *POINT, "--json"], env=env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(3)]
    outputs = [caller.communicate(timeout=120) for caller in callers]
    try:
        assert [caller.returncode for caller in callers] == [0, 0, 0]
        assert len({out for out, _ in outputs}) == 1 and all("warning: the background" not in e for _, e in outputs)
        (server,) = status(env)
        assert server["served"] == 3
    finally:
        run(["server", "stop"], env, timeout=60)


def test_a_killed_server_is_replaced_and_the_answer_is_the_same(served):
    _, env = served
    first = run(POINT + ["--json"], env)
    (old,) = status(env)
    os.kill(old["pid"], signal.SIGKILL)
    again = run(POINT + ["--json"], env)
    assert again.returncode == 0 and again.stdout == first.stdout and again.stderr == first.stderr
    (new,) = status(env)
    assert new["pid"] != old["pid"]


def test_a_server_that_hangs_up_unanswered_is_replaced(served):
    """As a server just killed (or exiting at its idle time) does: it takes the
    connection, then drops it. The command goes to a new server, not to this process."""
    _, env = served
    first = run(POINT + ["--json"], env)
    where = run_python("from diffwheel.cli import _client; print(_client.socket_path())", env)
    path = where.stdout.strip()
    run(["server", "stop"], env, timeout=60)
    dying = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    dying.bind(path)
    dying.listen(1)

    def hang_up():
        connection, _ = dying.accept()
        connection.close()
        dying.close()
        os.unlink(path)

    thread = threading.Thread(target=hang_up, daemon=True)
    thread.start()
    again = run(POINT + ["--json"], env, timeout=180)
    thread.join(timeout=1)
    assert not thread.is_alive()  # the client did connect to the dying server
    assert again.returncode == 0 and again.stdout == first.stdout and again.stderr == first.stderr
    (new,) = status(env)
    assert new["served"] == 1


def test_an_interrupted_command_exits_130_and_the_next_one_is_answered(served):
    _, env = served
    run(POINT, env)
    # SIGINT handled as in a terminal's command (a test run from a background job ignores it).
    as_in_a_terminal = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
                        "sys.argv[0] = 'diffwheel'; runpy.run_module('diffwheel', run_name='__main__')")
    caller = subprocess.Popen([sys.executable, "-c", as_in_a_terminal, *DESIGN], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    time.sleep(3.0)  # the server is compiling the solver
    caller.send_signal(signal.SIGINT)
    out, err = caller.communicate(timeout=30)
    assert caller.returncode == 130 and err.splitlines()[-1] == "diffwheel: interrupted"
    # The interrupted command is ended, and its server with it, within seconds: long
    # before the solver would have compiled. The next command starts a new server.
    assert status(env, timeout=10) == []
    assert run(POINT + ["--json"], env, timeout=60).returncode == 0
    assert len(status(env)) == 1


def test_a_server_whose_cache_directory_is_removed_exits(tmp_path):
    cache = tmp_path / "cache"
    env = environment(cache)
    assert run(POINT, env).returncode == 0
    (server,) = status(env)
    shutil.rmtree(cache)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if not alive(server["pid"]):
            assert not os.path.exists(server["socket"])
            return
        time.sleep(0.2)
    os.kill(server["pid"], signal.SIGKILL)
    pytest.fail("the server outlived its cache directory by 30 s")


# Commands that never end: in Python code, which an interrupt reaches, and inside one call
# of C code that has let go of the interpreter (as XLA does compiling), which it does not.
ENDLESS = {"python": "lambda argv: [0 for _ in iter(int, 1)]", "c": "lambda argv: __import__('time').sleep(1e6)"}


@pytest.mark.parametrize("where", ENDLESS)
def test_a_command_whose_caller_goes_is_ended(tmp_path, where):
    path = tmp_path / "test.sock"
    code = f"import sys, pathlib; from diffwheel.cli import _server; _server.serve(pathlib.Path(sys.argv[1]), command={ENDLESS[where]})"
    server = start_server(tmp_path, path, code)
    try:
        caller = socket.socket(socket.AF_UNIX)
        caller.connect(str(path))
        _client.send_message(caller, {"argv": ["evaluate"], "cwd": str(tmp_path), "env": dict(os.environ)})
        time.sleep(0.5)
        caller.close()  # as a client interrupted by Ctrl-C
        # Interrupted, the command ends and the server after it; beyond an interrupt's
        # reach, the server ends with it.
        assert server.wait(timeout=10) == (0 if where == "python" else 130)
        if where == "python":
            assert not path.exists()
    finally:
        server.kill()
        server.wait()


# --- What a hostile run found (issue 29): the server is not the command. ---------------

# Pulls near those of the default soil with n = 1 (rounded): a series the fit of n follows.
GOOD_CSV = "diameter,width,load,slip,drawbar_pull\n" + "".join(
    f"0.3,0.15,49,{i},{p}\n" for i, p in ((0.1, -5.3), (0.2, -1.1), (0.3, 1.7), (0.4, 3.4)))
FIT = ["fit", "--fit", "n", "--starts", "2", "--json"]


def shell(command, env, **kw):
    """`command` in bash (for pipes, process substitution and closed descriptors)."""
    return subprocess.run(["bash", "-c", command], capture_output=True, text=True, env=env, **kw)


def test_a_served_command_reads_the_callers_stdin_and_descriptors(served, tmp_path):
    _, env = served
    (tmp_path / "good.csv").write_text(GOOD_CSV)
    own = run([*FIT[:1], str(tmp_path / "good.csv"), *FIT[1:]], environment(tmp_path / "own", served=False))
    assert own.returncode == 0, own.stderr
    want = json.loads(own.stdout)["parameters"]
    dw = f"{sys.executable} -m diffwheel"
    for command in (f"cat good.csv | {dw} fit /dev/stdin {' '.join(FIT[1:])}",
                    f"{dw} fit <(cat good.csv) {' '.join(FIT[1:])}",
                    f"{dw} fit /dev/stdin {' '.join(FIT[1:])} < good.csv"):
        out = shell(command, env, cwd=tmp_path, timeout=300)
        assert out.returncode == 0 and json.loads(out.stdout)["parameters"] == want, (command, out.stderr)


def test_a_closed_or_full_stdout_is_one_line(served):
    _, env = served
    point = " ".join([sys.executable, "-m", "diffwheel", *POINT, "--json"])
    for where in (env, environment(env["DIFFWHEEL_CACHE_DIR"], served=False)):
        closed = shell(f"{point} >&-", where, timeout=120)
        assert closed.returncode == 2 and "Traceback" not in closed.stderr
        assert closed.stderr.strip().splitlines()[-1].startswith("diffwheel: error: the standard output is closed")
        full = shell(f"{point} > /dev/full", where, timeout=120)
        lines = full.stderr.strip().splitlines()
        assert full.returncode == 1 and "Traceback" not in full.stderr and "server" not in full.stderr, full.stderr
        assert lines[-1] == "diffwheel: error: cannot write to the standard output (No space left on device)"


def test_an_unusable_cache_folder_is_said_to_the_user_and_starts_no_server(tmp_path):
    env = environment("/proc/diffwheel-cache")  # no folder can be made there
    for _ in range(2):
        out = run(POINT, env, timeout=120)
        assert out.returncode == 0
        assert [line for line in out.stderr.splitlines() if "compilation cache" in line] == [
            "diffwheel: warning: compilation cache /proc/diffwheel-cache is not usable (No such file or directory); "
            "compiling every time (set DIFFWHEEL_CACHE_DIR to another folder, or to '' to switch the cache off)"]
    assert not any(p.name.startswith(_client._cache_prefix("/proc/diffwheel-cache"))
                   for p in (_client._folder() or tmp_path).iterdir())


@pytest.mark.parametrize("hostile", ["open", "symlink", "foreign"])
def test_a_socket_folder_others_could_use_is_said_in_one_line(tmp_path, hostile):
    temp = tmp_path / "tmp"
    temp.mkdir()
    folder = temp / f"diffwheel-{os.getuid()}"
    if hostile == "open":
        folder.mkdir()
        folder.chmod(0o777)
    elif hostile == "symlink":
        (tmp_path / "elsewhere").mkdir(mode=0o700)
        folder.symlink_to(tmp_path / "elsewhere")
    else:
        folder.mkdir(mode=0o700)
        os.chown(folder, 12345, 12345) if os.getuid() == 0 else pytest.skip("chown needs root")
    env = dict(environment(tmp_path / "cache"), TMPDIR=str(temp))
    out = run(POINT, env, timeout=120)
    assert out.returncode == 0
    said = [line for line in out.stderr.splitlines() if str(folder) in line]
    assert len(said) == 1 and said[0].startswith("diffwheel: warning:") and "running every command here" in said[0]
    assert not list((tmp_path / "elsewhere").glob("*.sock")) if hostile == "symlink" else True


def start_server(tmp_path, path, code):
    server = subprocess.Popen([sys.executable, "-c", code, str(path)], stdout=subprocess.PIPE, text=True)
    # Until it accepts a connection, not until its socket exists: the socket's file appears
    # at bind, before the server listens, and a connection then is refused.
    deadline = time.monotonic() + 60
    while (probe := _client._connect(path)) is None and server.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    if probe is not None:
        probe.close()   # a connection that sends nothing: the server reads no request and goes on
    return server


def ask(path, argv, tmp_path):
    with socket.socket(socket.AF_UNIX) as caller:
        caller.connect(str(path))
        _client.send_message(caller, {"argv": argv, "cwd": str(tmp_path), "env": dict(os.environ)})
        while (message := _client.receive_message(caller)) is not None:
            if "exit" in message:
                return message["exit"]


def test_a_server_past_its_memory_ceiling_exits_after_the_command(tmp_path):
    path = tmp_path / "test.sock"
    # Each command keeps 64 MB; the ceiling is 100 MB above the server's start.
    code = ("import sys, pathlib; from diffwheel.cli import _server; kept = []; "
            "limit = _server.resident_bytes() + 100 * 2**20; "
            "_server.serve(pathlib.Path(sys.argv[1]), max_rss=limit, "
            "command=lambda argv: kept.append(bytearray(64 * 2**20)) or 0)")
    server = start_server(tmp_path, path, code)
    try:
        assert ask(path, ["evaluate"], tmp_path) == 0
        assert server.poll() is None  # 64 MB: below the ceiling
        assert ask(path, ["evaluate"], tmp_path) == 0
        assert server.wait(timeout=30) == 0  # 128 MB: past it
        assert "MB resident after command 2" in server.stdout.read()
        assert not path.exists()
    finally:
        server.kill()
        server.wait()


def test_a_new_server_stops_the_stale_servers_of_its_cache_directory(tmp_path):
    code = ("import sys, pathlib; from diffwheel.cli import _server; "
            "_server.serve(pathlib.Path(sys.argv[1]), command=lambda argv: 0)")
    old = start_server(tmp_path, tmp_path / "abc-old.sock", code)
    other = start_server(tmp_path, tmp_path / "xyz-other.sock", code)  # another cache directory's
    try:
        new = start_server(tmp_path, tmp_path / "abc-new.sock", code)
        try:
            assert old.wait(timeout=60) == 0
            assert other.poll() is None and new.poll() is None
            assert ask(tmp_path / "abc-new.sock", ["evaluate"], tmp_path) == 0
        finally:
            new.kill()
            new.wait()
    finally:
        for server in (old, other):
            server.kill()
            server.wait()


def test_a_command_behind_a_long_one_runs_at_once_in_its_own_process(tmp_path):
    env = environment(tmp_path)
    path = subprocess.run([sys.executable, "-c", "from diffwheel.cli import _client; print(_client.socket_path())"],
                          capture_output=True, text=True, env=env, check=True).stdout.strip()
    # The server's turn held by a long command of another terminal (as `_client._turn`
    # takes it): the server itself need not run.
    holder = subprocess.Popen([sys.executable, "-c",
                               "import sys, time, pathlib; from diffwheel.cli import _client\n"
                               "with _client._turn(pathlib.Path(sys.argv[1]), 'optimise') as ours:\n"
                               "    print(ours, flush=True); time.sleep(600)", path],
                              stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert holder.stdout.readline().strip() == "True"
        started = time.monotonic()
        out = run(POINT + ["--json"], env, timeout=300)
        assert out.returncode == 0 and json.loads(out.stdout)["drawbar_pull"] < 0
        assert status(env) == []  # answered in its own process: no server was started or waited for
        assert time.monotonic() - started < 120
    finally:
        holder.kill()
        holder.wait()
