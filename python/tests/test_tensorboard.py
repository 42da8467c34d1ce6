"""`runner train`'s TensorBoard event files, read back by TensorBoard's own EventAccumulator and
checked against train.csv and eval.csv, uninterrupted and after a SIGKILL and a resume."""

import csv
import os
import subprocess

import numpy as np
import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

SPEC = """task: point_reach
algorithm: rbf_dqn
seed: 3
episodes: 40
max_steps: 30
eval: {every: 5, episodes: 2}
checkpoint_every: 10
save_episodes: {train_every: 0, eval: false}
hyperparameters: {num_centroids: 20, value_hidden: [32], location_hidden: [32],
  updates_per_episode: 10, batch_size: 32, learning_starts: 64}
"""

# tag (after the task) -> (file, column)
FROM_CSV = {
    "train/success": ("train.csv", "success"),
    "train/return": ("train.csv", "return"),
    "train/length": ("train.csv", "length"),
    "train/exploration": ("train.csv", "exploration"),
    "train/loss": ("train.csv", "mean_loss"),
    "eval/success": ("eval.csv", "success_rate"),
    "eval/return": ("eval.csv", "mean_return"),
    "eval/length": ("eval.csv", "mean_length"),
}
# Per training episode, not in the CSVs.
OTHER = {"perf/steps_per_second", "learner/mean_q"}


def train(runner, run, env=None):
    return subprocess.run(
        [str(runner), "train", "--quiet", str(run)],
        env={**os.environ, **(env or {})},
        capture_output=True,
        text=True,
    )


def scalars(run):
    acc = EventAccumulator(str(run / "tb"), size_guidance={"scalars": 0})
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def column(run, name, col):
    with open(run / name) as f:
        rows = list(csv.DictReader(f))
    # float32, as TensorBoard's simple_value holds it; an empty field (no loss) has no event.
    return [(int(r["episode"]), float(np.float32(float(r[col])))) for r in rows if r[col] != ""]


def assert_matches_csvs(run):
    got = scalars(run)
    assert set(got) == {f"point_reach/{t}" for t in [*FROM_CSV, *OTHER]}
    for tag, (name, col) in FROM_CSV.items():
        assert got[f"point_reach/{tag}"] == column(run, name, col), tag
    episodes = [e for e, _ in column(run, "train.csv", "episode")]
    assert episodes == list(range(1, 41))
    assert [s for s, _ in got["point_reach/perf/steps_per_second"]] == episodes
    # One mean Q per episode that learned (those with a loss).
    losses = [e for e, _ in column(run, "train.csv", "mean_loss")]
    assert [s for s, _ in got["point_reach/learner/mean_q"]] == losses
    assert losses and losses[-1] == 40


@pytest.fixture
def spec_dir(tmp_path):
    def make(name, text=SPEC):
        d = tmp_path / name
        d.mkdir()
        (d / "run.yaml").write_text(text)
        return d

    return make


def test_event_files_hold_the_csvs_values(runner, spec_dir):
    run = spec_dir("full")
    out = train(runner, run)
    assert out.returncode == 0, out.stderr
    assert os.listdir(run / "tb") == ["events.out.tfevents.0.panda-rl"]
    assert_matches_csvs(run)


def test_a_killed_run_resumes_without_doubling_a_step(runner, spec_dir):
    run = spec_dir("killed")
    # The 5th evaluation episode is in episode 15's evaluation: after the checkpoint at 10.
    out = train(runner, run, {"PANDA_RL_KILL_AT": "eval_episode:5"})
    assert out.returncode == -9, out.stderr
    before = scalars(run)
    assert [s for s, _ in before["point_reach/train/success"]] == list(range(1, 16))
    out = train(runner, run)
    assert out.returncode == 0, out.stderr
    assert_matches_csvs(run)
    full = spec_dir("uninterrupted")
    assert train(runner, full).returncode == 0
    a, b = scalars(run), scalars(full)
    for tag in a:
        if tag != "point_reach/perf/steps_per_second":
            assert a[tag] == b[tag], tag


def test_tensorboard_off_writes_no_events(runner, spec_dir):
    run = spec_dir("off", SPEC + "monitor: {tensorboard: false}\n")
    out = train(runner, run)
    assert out.returncode == 0, out.stderr
    assert not (run / "tb").exists()
    assert (run / "eval.csv").exists()


def test_a_bad_option_is_refused_naming_its_key(runner, spec_dir):
    run = spec_dir("bad", SPEC + "monitor: {collapse_factor: 0.5}\n")
    out = train(runner, run)
    assert out.returncode == 1
    assert "monitor.collapse_factor: must be a number above 1, got 0.5" in out.stderr
