"""`python -m panda_rl.sb3_train`: stable-baselines3's TD3, SAC or PPO on a panda-rl task, as
the learning half of an `implementation: sb3` run. `runner train` starts it, holds the run
folder's lock and writes every file there; this side reads the run (one JSON line on stdin)
and reports JSON lines on stdout: `ready`, one `train` per training episode, one `eval` per
evaluation, `checkpoint` (its state is in the file the runner named; it waits for `ok`) and
`end`. `--check` prints the versions and the installed SB3's constructor arguments.

Seeds and schedule are `runner train`'s: training episode e resets with task seed
derive_seed(seed, "train-env", e), evaluation i after episode e with derive_seed(seed,
"eval-env", (e // every) * k + i), greedy. The end of an episode is handled when the next
action is sent to the env, so its last transition is stored and trained on first.
"""

import ctypes
import inspect
import io
import json
import os
import pickle
import platform
import random
import signal
import sys
import time

PROTOCOL = 1
ALGORITHMS = ("td3", "sac", "ppo")
KILL_AT_VAR = "PANDA_RL_KILL_AT"

_stop = False
_kill_seen = {}


def _request_stop(signum, frame):
    global _stop
    _stop = True


def kill_point(point):
    """`PANDA_RL_KILL_AT=<point>:<n>`: SIGKILL this process the n-th time it passes `point`
    (points: train_step, eval_episode, state_written), as the runner's crash tests do."""
    plan = os.environ.get(KILL_AT_VAR, "")
    name, _, n = plan.rpartition(":")
    if name != point or not n.isdigit():
        return
    _kill_seen[point] = _kill_seen.get(point, 0) + 1
    if _kill_seen[point] == int(n):
        os.kill(os.getpid(), signal.SIGKILL)


def versions():
    import gymnasium
    import numpy
    import stable_baselines3
    import torch
    from importlib.metadata import version

    return {
        "python": platform.python_version(),
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "numpy": numpy.__version__,
        "panda_rl": version("panda-rl"),
    }


def _jsonable(v):
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    return repr(v)


def check():
    """The versions and, per algorithm, SB3's constructor arguments with their defaults."""
    from stable_baselines3 import PPO, SAC, TD3

    args = {}
    for name, cls in zip(ALGORITHMS, (TD3, SAC, PPO)):
        params = inspect.signature(cls.__init__).parameters.values()
        args[name] = [
            [p.name, _jsonable(None if p.default is inspect.Parameter.empty else p.default)]
            for p in params
            if p.name != "self"
        ]
    return {"protocol": PROTOCOL, "versions": versions(), "arguments": args}


def _die_with_parent():
    """SIGKILL when the runner dies (Linux prctl PR_SET_PDEATHSIG), so no orphan trains on."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if os.getppid() == 1:
        os.kill(os.getpid(), signal.SIGKILL)


class Finished(Exception):
    """Raised from inside SB3's learn() to end it: `state` is "done" or "stopped"."""

    def __init__(self, state):
        super().__init__(state)
        self.state = state


def main(argv):
    if argv == ["--check"]:
        print(json.dumps(check()))
        return 0
    if argv:
        print(f"usage: python -m panda_rl.sb3_train [--check] (got {argv})", file=sys.stderr)
        return 2
    # stdout carries the protocol only: anything else printed goes to stderr (train.log).
    proto = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    _die_with_parent()
    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGUSR1, signal.SIGHUP):
        signal.signal(sig, _request_stop)
    start = json.loads(sys.stdin.readline())

    def send(**msg):
        proto.write(json.dumps(msg) + "\n")
        proto.flush()

    try:
        if start.get("protocol") != PROTOCOL:
            raise ValueError(f"the runner speaks protocol {start.get('protocol')}, this panda_rl "
                             f"package {PROTOCOL}: rebuild it with `scripts/setup.sh --sb3`")
        from panda_rl.sb3_run import Trainer

        state = Trainer(start, send, lambda: _stop, kill_point, Finished).run(versions())
    except Exception as e:  # noqa: BLE001 - reported to the runner, which records it
        import traceback

        traceback.print_exc()
        send(type="error", message=f"SB3 trainer: {type(e).__name__}: {e}")
        return 1
    send(type="end", state=state)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
