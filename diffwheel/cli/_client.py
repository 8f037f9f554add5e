"""The client side of the resident server (`_server`): a quick command sent to this
configuration's server (started if need be), and `diffwheel server status|stop`.

This module imports no JAX: it runs before any of it is needed.
"""
from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import socket
import stat
import struct
import sys
import time
from pathlib import Path

from ..runtime._host import cache_directory, code_fingerprint
from ..runtime._warnings import warn

SERVER_ENV = "DIFFWHEEL_SERVER"
# The commands a server answers: quick ones that print an answer. A sweep (its own Dask
# cluster and resumable store), `reproduce` (a minute of files) and the rover's design
# and Pareto front (minutes of solving) run in their own process.
SERVED = ("evaluate", "sensitivity", "optimise", "fit", "predict", "soils")
# The served commands that answer within a second or so: one that finds the server busy
# with one of these waits for it; behind any other (an optimisation, a fit, from another
# terminal) it runs in its own process at once.
QUICK = ("evaluate", "soils", "sensitivity")
IDLE_SECONDS = 900.0
# How long a client waits for a new server to listen: its imports, on a loaded machine.
START_SECONDS = 120.0
# Environment variables read as JAX, XLA or Python start, which a running process cannot
# take from a request: each setting of them has a server of its own.
_STARTUP_PREFIXES = ("JAX_", "XLA_", "TF_", "DIFFWHEEL_", "PYTHON", "OMP_", "MKL_", "OPENBLAS_", "CUDA", "LD_")
_MAX_SOCKET_PATH = 100  # bytes: AF_UNIX paths are limited to about 104-108
_HEADER = struct.Struct("!I")


def _off() -> bool:
    return os.environ.get(SERVER_ENV, "").strip().lower() in ("0", "off", "no", "false")


def _digest(value) -> str:
    return hashlib.sha256(repr(value).encode()).hexdigest()[:16]


def _folder(say: bool = False) -> Path | None:
    """The user's folder of server sockets: short, as a socket's path must be, and the
    user's alone (made so, or None if it is not; `say`: with one warning line why)."""
    import tempfile

    folder = Path(tempfile.gettempdir()) / f"diffwheel-{os.getuid()}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        mode = folder.lstat()
    except OSError as err:
        why = f"cannot be made ({err.strerror or err})"
    else:
        why = ("is a symbolic link" if stat.S_ISLNK(mode.st_mode) else "is not a folder" if not stat.S_ISDIR(mode.st_mode)
               else f"belongs to user {mode.st_uid}" if mode.st_uid != os.getuid()
               else f"is open to others (mode {stat.S_IMODE(mode.st_mode):04o})" if mode.st_mode & 0o077 else None)
    if why is None:
        return folder
    if say:
        warn(f"the background server's folder {folder} {why}, which another user could use to answer for it; "
             f"running every command here (remove it, or set {SERVER_ENV}=off)")
    return None


def _cache_problem(cache: str) -> str | None:
    """Why the cache folder `cache` cannot be used (made, or written in), or None if it can."""
    try:
        os.makedirs(cache, exist_ok=True)
        probe = os.path.join(cache, f".probe-{os.getpid()}")
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600))
        os.remove(probe)
    except OSError as err:
        return err.strerror or str(err)
    return None


def _cache_prefix(cache: str) -> str:
    """What the sockets of one cache directory's servers are named with first."""
    return _digest(os.path.abspath(cache))


def socket_path(say: bool = False) -> Path | None:
    """The socket of the server for this process's configuration; None where there is no
    server (switched off, no cache directory, no Unix sockets or no private folder; `say`:
    a folder that is not private costs a warning line). A cache directory that cannot be
    used has no server either: its server would keep none of its programs (and exit at
    once); the command here says why, once."""
    cache = cache_directory()
    if _off() or cache is None or not hasattr(socket, "AF_UNIX") or _cache_problem(cache) is not None:
        return None
    if (folder := _folder(say)) is None:
        return None
    startup = sorted((k, v) for k, v in os.environ.items() if k.startswith(_STARTUP_PREFIXES) and k != SERVER_ENV)
    umask = os.umask(0o077)  # a process's umask is read by setting it; the server's makes its files
    os.umask(umask)
    configuration = _digest((sys.executable, code_fingerprint(), startup, umask))
    path = folder / f"{_cache_prefix(cache)}-{configuration}.sock"
    return path if len(os.fsencode(path)) <= _MAX_SOCKET_PATH else None


def send_message(connection: socket.socket, message: dict) -> None:
    data = json.dumps(message).encode()
    connection.sendall(_HEADER.pack(len(data)) + data)


def receive_message(connection: socket.socket) -> dict | None:
    """The next message, or None once the other side has closed."""
    def exactly(n):
        data = b""
        while len(data) < n:
            part = connection.recv(n - len(data))
            if not part:
                return None
            data += part
        return data

    header = exactly(_HEADER.size)
    body = None if header is None else exactly(_HEADER.unpack(header)[0])
    return None if body is None else json.loads(body)


def _connect(path: Path) -> socket.socket | None:
    connection = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        connection.connect(os.fspath(path))
    except OSError:
        connection.close()
        return None
    return connection


@contextlib.contextmanager
def _starting(path: Path):
    """Hold the lock of starting `path`'s server: one client starts it, the others wait."""
    import fcntl

    fd = os.open(path.with_suffix(".lock"), os.O_RDWR | os.O_CREAT, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _start(path: Path) -> socket.socket | None:
    """A connection to `path`'s server, started if no server listens there; None (with
    one warning line) if it does not start."""
    import subprocess

    try:
        with _starting(path):
            connection = _connect(path)
            if connection is not None:  # another client started it meanwhile
                return connection
            path.unlink(missing_ok=True)  # left by a server that was killed
            log = path.with_suffix(".log")
            with open(log, "wb") as output:
                server = subprocess.Popen([sys.executable, "-m", "diffwheel.cli._server", os.fspath(path)],
                                          stdin=subprocess.DEVNULL, stdout=output, stderr=subprocess.STDOUT,
                                          start_new_session=True)
            deadline = time.monotonic() + START_SECONDS
            while time.monotonic() < deadline:
                connection = _connect(path)
                if connection is not None:
                    return connection
                if server.poll() is not None:
                    break
                time.sleep(0.01)
            server.kill()
    except OSError as err:
        warn(f"the background server could not start ({err.strerror or err}); running here")
        return None
    warn(f"the background server did not start (its log: {log}); running here")
    return None


def _names_callers_file(argv: list) -> bool:
    """Whether an argument names a file only this process can read: standard input, a
    descriptor (`<(...)`, /dev/fd/N, /dev/stdin) or any other pipe, device or socket. A
    server reads its own descriptors there, so such a command runs here."""
    for token in argv[1:]:
        value = token.split("=", 1)[1] if token.startswith("--") and "=" in token else token
        if not value or value.startswith("-"):
            continue
        if os.path.abspath(value).startswith(("/dev/", "/proc/")):
            return True
        try:
            mode = os.stat(value).st_mode
        except (OSError, ValueError):
            continue
        if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
            return True
    return False


@contextlib.contextmanager
def _turn(path: Path, command: str):
    """This client's turn at `path`'s server for the `with` block (yields True), or False
    at once if the server is busy with a command other than a quick one (`QUICK`), which
    would keep this one waiting: the command then runs here. The turn is a lock file that
    names the command holding it."""
    import fcntl

    fd = os.open(path.with_suffix(".busy"), os.O_RDWR | os.O_CREAT, 0o600)
    try:
        deadline = time.monotonic() + 1.0
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                pass
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip()
            if holder in QUICK:  # a second or so: wait for it
                fcntl.flock(fd, fcntl.LOCK_EX)
                break
            if not holder and time.monotonic() < deadline:  # taken, not yet named
                time.sleep(0.01)
                continue
            yield False
            return
        os.ftruncate(fd, 0)
        os.pwrite(fd, command.encode(), 0)
        yield True
    finally:
        os.close(fd)  # the lock goes with it


def _environment() -> dict:
    """This process's environment, with the terminal's size (which a server without a
    terminal cannot ask for) where the environment does not set it."""
    import shutil

    size = shutil.get_terminal_size()
    return {"COLUMNS": str(size.columns), "LINES": str(size.lines), **os.environ}


def run_served(argv: list) -> int | None:
    """Run the command `argv` on this configuration's server (started if need be) and
    return its exit status; None where no server serves it, and the caller runs it."""
    path = socket_path(say=True) if argv[:1] and argv[0] in SERVED and not _names_callers_file(argv) else None
    try:
        cwd = os.getcwd()
    except OSError:  # a removed working directory: the command here says what it makes of it
        return None
    if path is None:
        return None
    try:
        with _turn(path, argv[0]) as ours:
            if not ours:
                return None
            for attempt in range(_ATTEMPTS):
                if (code := _send(path, argv, cwd)) is not _STOPPED:
                    return code
                time.sleep(0.1 * (attempt + 1))
    except OSError:  # the lock file cannot be made: as no server
        return None
    warn("the background server stopped; running here")
    return None


# A server that hung up before its first answer (`_send`). A server just killed, or
# exiting as its idle time runs out, still takes connections until the kernel has torn
# it down, and then drops them unanswered: the command is sent again, to a new server
# once the old one has gone, before it runs here.
_STOPPED = object()
_ATTEMPTS = 3


class _OutputError(Exception):
    """The caller's own output cannot be written (a full disk, a closed descriptor)."""


def _send(path: Path, argv: list, cwd: str):
    """`run_served` once this client has the server's turn: the command's exit status,
    None where no server starts, or `_STOPPED`."""
    answered = False
    try:
        connection = _connect(path) or _start(path)
        if connection is None:
            return None
        with connection:
            send_message(connection, {"argv": argv, "cwd": cwd, "env": _environment(),
                               "tty": {"out": sys.stdout.isatty(), "err": sys.stderr.isatty()}})
            while (message := receive_message(connection)) is not None:
                if "exit" in message:
                    return message["exit"]
                answered = True
                stream = sys.stdout if "out" in message else sys.stderr
                try:
                    stream.write(message.get("out", message.get("err")))
                    stream.flush()
                except BrokenPipeError:  # e.g. `| head`: as a command run here, a success
                    return 0
                except OSError as err:  # the caller's output, not the server's connection
                    raise _OutputError(output_error(stream, err)) from None
    except _OutputError as err:
        with contextlib.suppress(OSError, ValueError):
            sys.stderr.write(f"{err}\n")
            sys.stderr.flush()
        return 1
    except KeyboardInterrupt:  # while the server starts or answers
        print("diffwheel: interrupted", file=sys.stderr)
        return 130
    except OSError:
        pass
    if answered:
        print("diffwheel: error: the background server stopped during the command; run it again "
              f"(or set {SERVER_ENV}=off)", file=sys.stderr)
        return 1
    return _STOPPED


def output_error(stream, err: OSError) -> str:
    """The one line of a command whose output `stream` cannot be written."""
    name = "standard output" if stream is sys.stdout else "standard error"
    return f"diffwheel: error: cannot write to the {name} ({err.strerror or err})"


# What `diffwheel server --help` says after the command's one line.
DETAILS = (f"The first of the commands {', '.join(SERVED)} starts it in the background, and it exits after "
           f"{IDLE_SECONDS / 60:.0f} minutes without a command. {SERVER_ENV}=off runs every command in its own process.")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The `diffwheel server` command's arguments."""
    parser.add_argument("action", choices=("status", "stop"),
                        help="status: list the running servers of this cache directory; stop: stop them")
    parser.add_argument("--json", action="store_true", help="print [{socket, pid, started, served}]")


def control(args) -> int:
    """`diffwheel server status|stop`: each running server of this cache directory, asked."""
    cache, folder = cache_directory(), _folder()
    answers = []
    for path in [] if cache is None or folder is None else sorted(folder.glob(f"{_cache_prefix(cache)}-*.sock")):
        connection = _connect(path)
        if connection is None:
            continue
        with connection:
            try:
                send_message(connection, {"control": args.action})
                answer = receive_message(connection)
            except OSError:  # a server that exits as it is asked (an interrupted command's)
                answer = None
        if answer is not None:
            answers.append({"socket": os.fspath(path), **answer})
    if args.json:
        print(json.dumps(answers, indent=2))
        return 0
    if not answers:
        print("no server running" + ("" if cache is None else f" for the cache {cache}"))
    for answer in answers:
        since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(answer["started"]))
        verb = "stopped" if args.action == "stop" else "running"
        print(f"{verb}: pid {answer['pid']}, started {since}, {answer['served']} command(s) served ({answer['socket']})")
    return 0
