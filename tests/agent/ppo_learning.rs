//! PPO through the run loop: learning point_reach, determinism, SIGKILL in the middle of a
//! rollout and exact resume.

use crate::baselines_support;
use crate::common;

use baselines_support::*;
use common::kill_inspect_and_resume_matches;

/// SB3's PPO with shorter rollouts (512 steps), lr 1e-3, gamma 0.95 and observation
/// normalisation clipped at 5: about 12k-17k env steps (500 episodes of at most 50 steps)
/// solve point_reach. With VecNormalize's clip 10 seed 1 reached only 0.27 after 500 episodes
/// and 0.4 after 700 (measured): the early, barely-informed statistics send inputs to the clip.
const PPO: &str = "{n_steps: 512, lr: 1.0e-3, gamma: 0.95, normalize: {enabled: true, clip: 5}}";

/// Rollouts of 300 steps: episode ends (at most 50 steps, fewer on success) rarely line up
/// with rollout ends, so checkpoints fall inside rollouts.
const SMALL_PPO: &str = "{n_steps: 300, batch_size: 50, n_epochs: 4, pi_net: [32, 32], \
    vf_net: [32, 32], normalize: {enabled: true}}";

#[test]
fn ppo_solves_point_reach_for_three_seeds() {
    assert_solves_point_reach("ppo", 500, 50, PPO);
}

#[test]
fn ppo_same_seed_same_run_and_sigkill_mid_rollout_resume_is_exact() {
    assert_same_seed_same_run("ppo_same", &spec("ppo", 5, 40, 10, 10, SMALL_PPO));
    kill_inspect_and_resume_matches(
        "ppo_kill",
        &spec("ppo", 5, 120, 10, 5, SMALL_PPO),
        20,
        |ck| {
            let state: serde_json::Value = ck.get_json("agent.ppo/state").unwrap();
            let steps = state["env_steps"].as_u64().unwrap();
            let rollouts = state["rollouts"].as_u64().unwrap();
            assert!(
                rollouts >= 1,
                "no update before the checkpoint ({steps} steps)"
            );
            assert_ne!(
                steps % 300,
                0,
                "the checkpoint fell on a rollout boundary; the test needs one inside a rollout"
            );
            // The rollout section holds the steps since the last update (inputs: 4 + 2 each).
            let bytes = ck.get("agent.ppo/rollout").unwrap();
            let inputs = panda_rl::store::codec::Dec::new(bytes, "rollout")
                .f32s()
                .unwrap();
            assert_eq!(inputs.len() as u64, 6 * (steps - 300 * rollouts));
            for s in [
                "agent.ppo/rollout",
                "agent.ppo/networks",
                "agent.ppo/optimizer/state",
                "agent.ppo/normalizer",
            ] {
                assert!(ck.has(s), "checkpoint lacks {s}");
            }
        },
    );
}
