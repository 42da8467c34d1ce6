//! TD3 through the run loop: learning point_reach with HER, determinism, SIGKILL and resume.

use crate::baselines_support;
use crate::common;

use baselines_support::*;
use common::kill_inspect_and_resume_matches;

/// rl-baselines3-zoo's goal-env settings (gamma 0.95, [64, 64], learning_starts 1000,
/// observation normalisation, HER future k = 4) with tau 0.05.
const HER_TD3: &str = "{gamma: 0.95, net_arch: [64, 64], batch_size: 256, \
    learning_starts: 1000, tau: 0.05, buffer: {capacity: 100000, her: {strategy: future, k: 4}}, \
    normalize: {enabled: true}}";

/// Small nets, PER, HER and normalisation: every piece that must resume exactly.
const SMALL_TD3: &str = "{net_arch: [32, 32], batch_size: 64, learning_starts: 200, \
    buffer: {capacity: 5000, per: {alpha: 0.6}, her: {strategy: final_future, k: 4}}, \
    normalize: {enabled: true}}";

/// 120 episodes: with VecNormalize's statistics (desired goals only, no achieved goals) seed 1
/// averaged 0.87 over its last three evaluations at 100 episodes (measured).
#[test]
fn td3_her_solves_point_reach_for_three_seeds() {
    assert_solves_point_reach("td3", 120, 10, HER_TD3);
}

#[test]
fn td3_same_seed_same_run_and_sigkill_resume_is_exact() {
    assert_same_seed_same_run("td3_same", &spec("td3", 5, 30, 10, 10, SMALL_TD3));
    kill_inspect_and_resume_matches(
        "td3_kill",
        &spec("td3", 5, 60, 10, 5, SMALL_TD3),
        20,
        |ck| {
            for s in [
                "agent.learner/networks",
                "agent.learner/actor_optimizer/state",
                "agent.learner/critic_optimizer/state",
                "agent.buffer",
                "agent.obs_norm",
            ] {
                assert!(ck.has(s), "checkpoint lacks {s}");
            }
        },
    );
}
