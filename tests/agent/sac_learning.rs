//! SAC through the run loop: learning point_reach with HER, determinism, SIGKILL and resume.

use crate::baselines_support;
use crate::common;

use baselines_support::*;
use common::kill_inspect_and_resume_matches;

/// rl-baselines3-zoo's goal-env settings (gamma 0.95, lr 1e-3, [64, 64], learning_starts 1000,
/// observation normalisation, HER future k = 4) with tau 0.05 and the entropy coefficient
/// starting at 0.05 (from 1, Adam needs ~3000 steps to bring it down to the reward scale).
const HER_SAC: &str = "{gamma: 0.95, lr: 1.0e-3, ent_coef_init: 0.05, net_arch: [64, 64], \
    batch_size: 256, learning_starts: 1000, tau: 0.05, buffer: {capacity: 100000, her: {strategy: future, k: 4}}, \
    normalize: {enabled: true}}";

/// Small nets, PER, HER and normalisation: every piece that must resume exactly.
const SMALL_SAC: &str = "{net_arch: [32, 32], batch_size: 64, learning_starts: 200, \
    buffer: {capacity: 5000, per: {alpha: 0.6}, her: {strategy: final_future, k: 4}}, \
    normalize: {enabled: true}}";

#[test]
fn sac_her_solves_point_reach_for_three_seeds() {
    assert_solves_point_reach("sac", 80, 10, HER_SAC);
}

#[test]
fn sac_same_seed_same_run_and_sigkill_resume_is_exact() {
    assert_same_seed_same_run("sac_same", &spec("sac", 5, 30, 10, 10, SMALL_SAC));
    kill_inspect_and_resume_matches(
        "sac_kill",
        &spec("sac", 5, 60, 10, 5, SMALL_SAC),
        20,
        |ck| {
            for s in [
                "agent.learner/networks",
                "agent.learner/actor_optimizer/state",
                "agent.learner/critic_optimizer/state",
                "agent.learner/alpha_optimizer/state",
                "agent.buffer",
                "agent.obs_norm",
            ] {
                assert!(ck.has(s), "checkpoint lacks {s}");
            }
        },
    );
}
