//! CQN and DecQN through the run loop: learning point_reach with HER in each of three seeds,
//! same seed same bytes, SIGKILL and exact resume (PER, HER, normalisation, n-step returns).

use crate::baselines_support;
use crate::common;

use baselines_support::*;
use common::kill_inspect_and_resume_matches;

/// CQN's network and exploration (3 levels x 5 bins, LayerNorm, SiLU, AdamW, N(0, 0.01^2))
/// at point_reach's scale: [64, 64], lr 1e-3, tau 0.05, gamma 0.95 and TD3's HER settings.
const HER_CQN: &str = "{gamma: 0.95, hidden: [64, 64], lr: 1.0e-3, tau: 0.05, \
    learning_starts: 1000, buffer: {capacity: 100000, her: {strategy: future, k: 4}}, \
    normalize: {enabled: true}}";

/// The DecQN preset (bang-bang, mean over dimensions, 3-step returns, Huber, epsilon 0.1)
/// with [64, 64], gamma 0.95 and HER.
const HER_DECQN: &str = "{preset: decqn, gamma: 0.95, hidden: [64, 64], \
    learning_starts: 1000, buffer: {capacity: 100000, her: {strategy: future, k: 4}}, \
    normalize: {enabled: true}}";

/// Small nets, PER, HER, normalisation and 3-step returns: every piece that must resume.
const SMALL_CQN: &str = "{hidden: [32, 32], batch_size: 64, learning_starts: 200, n_step: 3, \
    dueling: true, buffer: {capacity: 5000, per: {alpha: 0.6}, \
    her: {strategy: final_future, k: 4}}, normalize: {enabled: true}}";

const SMALL_DECQN: &str = "{preset: decqn, hidden: [32, 32], batch_size: 64, \
    learning_starts: 200, target_update_every: 7, buffer: {capacity: 5000, per: {}, \
    her: {strategy: future, k: 4}}, normalize: {enabled: true}}";

/// Measured: CQN's three seeds reach 0.9-1.0 by episode 30 and stay at 1.0 through 80; DecQN's
/// reach 0.9-1.0 by episode 60 and stay at 1.0 through 100.
#[test]
fn cqn_and_decqn_with_her_solve_point_reach_for_three_seeds() {
    assert_solves_point_reach("cqn", 80, 10, HER_CQN);
    assert_solves_point_reach("cqn", 100, 10, HER_DECQN);
}

#[test]
fn cqn_same_seed_same_run_and_sigkill_resume_is_exact() {
    assert_same_seed_same_run("cqn_same", &spec("cqn", 5, 30, 10, 10, SMALL_CQN));
    kill_inspect_and_resume_matches(
        "cqn_kill",
        &spec("cqn", 5, 60, 10, 5, SMALL_CQN),
        20,
        |ck| {
            for s in [
                "agent.learner/networks",
                "agent.learner/optimizer/state",
                "agent.buffer",
                "agent.obs_norm",
            ] {
                assert!(ck.has(s), "checkpoint lacks {s}");
            }
        },
    );
}

#[test]
fn decqn_same_seed_same_run_and_sigkill_resume_is_exact() {
    assert_same_seed_same_run("decqn_same", &spec("cqn", 6, 30, 10, 10, SMALL_DECQN));
    kill_inspect_and_resume_matches(
        "decqn_kill",
        &spec("cqn", 6, 60, 10, 5, SMALL_DECQN),
        20,
        |ck| assert!(ck.has("agent.learner/optimizer/meta")),
    );
}
