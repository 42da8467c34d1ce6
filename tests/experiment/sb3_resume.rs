//! SB3 runs killed and resumed more than once keep their learner's state: the gradient-step
//! count, which SB3 derives from its step counter, its update counter, its warm-up and (PPO)
//! its partial rollout, follows the uninterrupted run's formula across every resume. The
//! plain (non-HER) buffers and the learners upper_row trains: TD3 with action noise, SAC, PPO.

use crate::common;
use crate::sb3::{assert_finished, sessions};

use common::{runner, scratch, skip_without_sb3, succeeds, write};
use std::path::{Path, PathBuf};

/// Every episode is exactly 20 steps (success does not end one), so episode e ends at env
/// step 20 e and each checkpoint (every 2 episodes) falls inside PPO's 32-step rollout.
const RUN: &str = "\
task: point_reach
algorithm: ALGO
implementation: sb3
seed: 5
episodes: 6
max_steps: 20
reward: minus_one_zero
success_ends_episode: false
eval: {every: 2, episodes: 2}
checkpoint_every: 2
hyperparameters:
HYPERPARAMETERS";

/// Trains the run once per kill plan (`PANDA_RL_KILL_AT`, each process SIGKILLed there), then
/// to the end; every killed process must fail and leave the run to resume.
fn trained_through_kills(name: &str, algo: &str, hyperparameters: &str, kills: &[&str]) -> PathBuf {
    let d = scratch(name);
    let spec = RUN
        .replace("ALGO", algo)
        .replace("HYPERPARAMETERS", hyperparameters);
    write(&d.join("run.yaml"), &spec);
    for kill in kills {
        let out = runner()
            .args(["train", "--quiet"])
            .arg(&d)
            .env("PANDA_RL_KILL_AT", kill)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{kill}: the run was not killed");
    }
    succeeds(runner().args(["train", "--quiet"]).arg(&d));
    assert_finished(&d, 6, 2);
    d
}

fn column(run: &Path, name: &str) -> Vec<u64> {
    let (header, rows) = panda_rl::store::csv::read_csv(&run.join("train.csv")).unwrap();
    let c = header.iter().position(|h| h == name).unwrap();
    rows.iter().map(|r| r[c].parse().unwrap()).collect()
}

fn from_episodes(run: &Path) -> Vec<u64> {
    sessions(run).iter().map(|s| s.from_episode).collect()
}

/// Off-policy SB3 trains once per env step after `learning_starts`, so after T steps it has
/// made max(0, T - learning_starts) gradient steps.
fn assert_off_policy_counts(run: &Path, learning_starts: u64) {
    let steps = column(run, "env_steps");
    assert_eq!(steps, (1..=6).map(|e| 20 * e).collect::<Vec<_>>());
    let want: Vec<u64> = steps
        .iter()
        .map(|&t| t.saturating_sub(learning_starts))
        .collect();
    assert_eq!(column(run, "gradient_steps"), want);
}

#[test]
fn sac_resumed_twice_goes_on_counting_its_updates() {
    let false = skip_without_sb3() else { return };
    // Killed at env steps 50 and 40 + 45 = 85: resumed from episodes 2 and 4.
    let run = trained_through_kills(
        "sb3_sac_resumes",
        "sac",
        "  learning_starts: 30\n  buffer_size: 1000\n  batch_size: 16\n  policy_kwargs: {net_arch: [16, 16]}\n",
        &["train_step:50", "train_step:45"],
    );
    assert_eq!(from_episodes(&run), [0, 2, 4]);
    assert_off_policy_counts(&run, 30);
}

#[test]
fn td3_killed_between_its_state_and_the_checkpoint_resumes_from_the_one_before() {
    let false = skip_without_sb3() else { return };
    // The second state file of each process is written and the process dies before the runner
    // takes it (episode 4, then the final episode 6): the run resumes from episodes 2 and 4.
    let run = trained_through_kills(
        "sb3_td3_state_kill",
        "td3",
        "  learning_starts: 30\n  buffer_size: 1000\n  batch_size: 16\n  action_noise: {type: normal, sigma: 0.1}\n  policy_kwargs: {net_arch: [16, 16]}\n",
        &["state_written:2", "state_written:2"],
    );
    assert_eq!(from_episodes(&run), [0, 2, 4]);
    assert_off_policy_counts(&run, 30);
}

#[test]
fn ppo_resumed_twice_keeps_its_partial_rollouts() {
    let false = skip_without_sb3() else { return };
    // Resumed at env steps 40 and 80, 8 and 16 steps into a 32-step rollout. PPO trains after
    // every full rollout: 2 epochs of 2 minibatches of 16, so 4 steps per 32 env steps. A
    // resume that dropped or redid the partial rollout would move every later update.
    let run = trained_through_kills(
        "sb3_ppo_resumes",
        "ppo",
        "  n_steps: 32\n  batch_size: 16\n  n_epochs: 2\n  policy_kwargs: {net_arch: [16, 16]}\n",
        &["train_step:50", "train_step:45"],
    );
    assert_eq!(from_episodes(&run), [0, 2, 4]);
    let want: Vec<u64> = (1..=6).map(|e| 4 * (20 * e / 32)).collect();
    assert_eq!(column(&run, "gradient_steps"), want);
}

/// Builds replay buffers of both kinds SB3 runs use, packs and unpacks them, and checks every
/// attribute against the original; exits non-zero on the first difference.
const ROUND_TRIP: &str = r#"
import pickle
import numpy as np
from gymnasium import spaces
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.buffers import DictReplayBuffer
from panda_rl import sb3_replay

obs_space = spaces.Dict({
    "observation": spaces.Box(-5, 5, (7,), np.float32),
    "achieved_goal": spaces.Box(-5, 5, (3,), np.float32),
    "desired_goal": spaces.Box(-5, 5, (3,), np.float32),
})
act_space = spaces.Box(-1, 1, (4,), np.float32)
rng = np.random.default_rng(7)

def obs():
    return {k: rng.standard_normal((1,) + s.shape).astype(np.float32)
            for k, s in obs_space.spaces.items()}

def filled(buf, n):
    for i in range(n):
        buf.add(obs(), obs(), rng.uniform(-1, 1, (1, 4)).astype(np.float32),
                rng.standard_normal(1), np.array([i % 9 == 8]),
                [{"TimeLimit.truncated": i % 18 == 17}])
    return buf

def same(a, b, where):
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape \
            and np.array_equal(a, b), where
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            same(a[k], b[k], f"{where}.{k}")
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"

def check(make, n, compact):
    buf = filled(make(), n)
    packed = sb3_replay.pack(buf)
    plain = pickle.dumps(buf)
    if compact:
        assert len(packed) * 10 < len(plain), (len(packed), len(plain))
    for data in (packed, plain):
        back = sb3_replay.unpack(data)
        assert type(back) is type(buf)
        assert vars(back).keys() == vars(buf).keys()
        for name, value in vars(buf).items():
            same(value, getattr(back, name), name)

dict_buffer = lambda: DictReplayBuffer(1000, obs_space, act_space)
her_buffer = lambda: HerReplayBuffer(1000, obs_space, act_space, env=None, n_sampled_goal=4,
                                     goal_selection_strategy="future")
for make in (dict_buffer, her_buffer):
    check(make, 37, compact=True)
    check(make, 1000 + 45, compact=False)
print("round trips equal")
"#;

#[test]
fn a_replay_buffer_packed_without_its_empty_rows_restores_equal() {
    let false = skip_without_sb3() else { return };
    let out = std::process::Command::new(panda_rl::experiment::sb3::python())
        .args(["-c", ROUND_TRIP])
        .output()
        .unwrap();
    assert!(
        out.status.success() && String::from_utf8_lossy(&out.stdout).contains("round trips equal"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
