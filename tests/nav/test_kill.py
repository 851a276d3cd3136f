"""A training killed with SIGKILL anywhere resumes and ends as an uninterrupted one would.

The kill lands between the checkpoint's writes (after the model, after the replay buffer, after
state.json: injected through :func:`cadence_bullet.nav.checkpoints._after`) and then at random
times; each time the same command resumes. The run ends with its step budget, a best model that
matches its recorded checksum and a complete test.json."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

_DRIVER = """
import os, signal, sys
from cadence_bullet.nav import checkpoints
step, nth = sys.argv[1], int(sys.argv[2])
seen = [0]
def after(s):
    if s == step:
        seen[0] += 1
        if seen[0] == nth:
            os.kill(os.getpid(), signal.SIGKILL)
checkpoints._after = after
from cadence_bullet.cli import main
sys.exit(main(sys.argv[3:]))
"""


@pytest.mark.slow
def test_a_training_killed_at_every_point_of_its_checkpoint_and_at_random_resumes_to_the_end(nav_data, tmp_path):
    from cadence_bullet.nav.checkpoints import model_file, read_state

    cache, paths, cfg = nav_data
    run = tmp_path / "run"
    steps = 400  # 25 rounds of the tiny preset's 16 envs: an uninterrupted run ends at exactly 400
    train = ["train", "--preset", "tiny", "--world", str(tmp_path), "--cache", str(cache), "--paths", str(paths),
             "--mode", "adaptive", "--timesteps", str(steps), "--out", str(run), "--quiet", "--threads", "1"]

    def start(step: str = "", nth: int = 0) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-c", _DRIVER, step, str(nth), *train], stderr=subprocess.PIPE,
                                text=True)

    for step in ("model", "buffer", "state"):  # killed inside the first checkpoint save each run reaches
        p = start(step, 1)
        assert p.wait(timeout=300) == -signal.SIGKILL, p.stderr.read()
    state = read_state(run)
    assert state is not None and state["timesteps"] < steps  # the kill after state.json left a resume point
    rng = np.random.default_rng(0)
    for delay in rng.uniform(2.0, 10.0, size=5):
        p = start()
        time.sleep(delay)
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=60)
    p = start()
    assert p.wait(timeout=300) == 0, p.stderr.read()
    assert read_state(run)["timesteps"] == steps
    model_file(run, "best")  # there, and it matches the checksum the run recorded
    test = json.loads((run / "test.json").read_text())
    assert test["summary"]["paths"] == len(test["paths"]) == 40 and test["summary"]["scored"]["checkpoint"] == "best"
    assert not [f.name for f in run.iterdir() if f.name.endswith(".tmp")]
    assert len(list(run.glob("checkpoint-*.zip"))) == 1 and len(list(run.glob("replay_buffer-*.pkl"))) <= 1
