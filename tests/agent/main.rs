//! The learners' tests and their benches in one binary (one LibTorch link, not one per file).

#[path = "../baselines_support/mod.rs"]
mod baselines_support;
#[path = "../buffer_support/mod.rs"]
mod buffer_support;
#[path = "../common/mod.rs"]
mod common;
#[path = "../proofs_support/mod.rs"]
mod proofs_support;

mod baselines_bench;
mod baselines_math;
mod blas_bench;
mod cqn;
mod cqn_bench;
mod cqn_config;
mod cqn_learning;
mod flat_adam;
mod off_policy_schedule;
mod ppo;
mod ppo_learning;
mod proofs_normalizer;
mod proofs_ppo;
mod proofs_rbf_dqn;
mod proofs_td3_sac;
mod rbf_bench;
mod rbf_dqn;
mod rbf_fused_optim;
mod rbf_head;
mod rbf_kernel;
mod rbf_learning;
mod rbf_loss_options;
mod rbf_optim;
mod sac;
mod sac_learning;
mod simd_tanh;
mod study_bench;
mod td3;
mod td3_learning;
