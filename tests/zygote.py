"""A warm interpreter for the entry points under test: `python tests/zygote.py`, driven by helpers.run_entry.

Starting train.py costs ~10 s of CPU before it reads its config, nearly all of it importing torch, Lightning,
torchmetrics and torchvision; the suite starts the entry points ~90 times. This process imports those
libraries once (never cvnets: the code under test is imported fresh by every run), then, for each request,
forks a child that becomes `python <script> <args>` in the request's directory and environment: fd 0 from
/dev/null, fds 1 and 2 to the request's files, `sys.argv` and `sys.path[0]` as the interpreter sets them,
the script run as `__main__`, exit handlers run, the exit code kept. It forks after imports only, before any
work, as DataLoader workers do (the child does not inherit the two idle threads that importing torch and
torchmetrics starts; onnxruntime, which starts one too and imports in 0.1 s, is left to the child).

Protocol, one JSON object per line: request {"argv", "cwd", "env", "stdout", "stderr", "timeout"} on
stdin; reply {"returncode", "timed_out"} when the child has ended (returncode negative: killed by that
signal, as subprocess says; past `timeout` seconds it is killed). Ends at end of input.
run_entry uses it on Linux only; CVNETS_TESTS_COLD=1 makes it start plain interpreters instead.
"""

import atexit
import json
import os
import runpy
import signal
import sys
import time
import traceback

PRELOAD = ("torch", "torchvision.ops", "torchmetrics", "lightning", "hydra", "onnx")


def child(request: dict) -> int:
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    for sig in (signal.SIGTERM, signal.SIGUSR1, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    write = os.O_WRONLY | os.O_CREAT | os.O_TRUNC
    streams = ((0, os.devnull, os.O_RDONLY), (1, request["stdout"], write), (2, request["stderr"], write))
    for fd, path, flags in streams:
        opened = os.open(path, flags, 0o644)
        os.dup2(opened, fd)
        os.close(opened)
    # line-buffered: a run killed by a signal keeps what it printed
    sys.stdout = open(1, "w", buffering=1, closefd=False)  # noqa: SIM115
    sys.stderr = open(2, "w", buffering=1, closefd=False)  # noqa: SIM115
    script = request["argv"][0]
    sys.argv = list(request["argv"])
    sys.path[0] = os.path.dirname(os.path.abspath(script))
    code = 0
    try:
        runpy.run_path(script, run_name="__main__")
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
        if not isinstance(e.code, int | None):
            print(e.code, file=sys.stderr)
    except BaseException:  # reported as the interpreter would, exit code 1
        traceback.print_exc()
        code = 1
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    return code


def main() -> None:
    for name in PRELOAD:
        __import__(name)
    requests = os.fdopen(os.dup(0), "r")
    replies = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # a stray print of a library goes to this process's stderr, not into the replies
    for line in requests:
        request = json.loads(line)
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the child never returns into this loop, whatever happens
            code = 1
            try:
                requests.close()
                replies.close()
                code = child(request)
            finally:
                os._exit(code)
        deadline, timed_out = time.monotonic() + request["timeout"], False
        while not (done := os.waitpid(pid, os.WNOHANG))[0]:
            if not timed_out and time.monotonic() > deadline:
                os.kill(pid, signal.SIGKILL)
                timed_out = True
            time.sleep(0.05)
        reply = {"returncode": os.waitstatus_to_exitcode(done[1]), "timed_out": timed_out}
        replies.write(json.dumps(reply) + "\n")


if __name__ == "__main__":
    main()
