//! The learner registry ([`REGISTRY`]): every learner by its `algorithm:` name, with how its
//! hyperparameters are checked and how it is built. A new learner is a new folder beside the
//! others defining its `REGISTERED`, plus one line in this list.

use super::hyperparameters::HyperError;
use super::{cqn, ppo, random, rbf_dqn, sac, td3, Agent, BuildContext, Registered, RunLength};

/// The learner registry, in the order error messages list the names.
pub const REGISTRY: [Registered; 6] = [
    rbf_dqn::REGISTERED,
    td3::REGISTERED,
    sac::REGISTERED,
    ppo::REGISTERED,
    random::REGISTERED,
    cqn::REGISTERED,
];

/// Every algorithm name `runner` knows, in registry order.
pub const ALGORITHMS: &[&str] = &names();

const fn names() -> [&'static str; REGISTRY.len()] {
    let mut out = [""; REGISTRY.len()];
    let mut i = 0;
    while i < out.len() {
        out[i] = REGISTRY[i].name;
        i += 1;
    }
    out
}

fn unknown_algorithm(name: &str) -> HyperError {
    HyperError::new(
        "algorithm",
        format!(
            "unknown algorithm '{name}' (valid algorithms: {})",
            ALGORITHMS.join(", ")
        ),
    )
}

/// Checks an algorithm's hyperparameters and returns them with every default written out.
pub fn resolve_hyperparameters(
    algorithm: &str,
    value: &serde_yaml::Value,
    run: RunLength,
) -> Result<serde_yaml::Value, HyperError> {
    match REGISTRY.iter().find(|l| l.name == algorithm) {
        Some(l) => (l.resolve)(value, run),
        None => Err(unknown_algorithm(algorithm)),
    }
}

/// Builds the learner of a resolved run spec.
pub fn build(
    algorithm: &str,
    hyperparameters: &serde_yaml::Value,
    ctx: &BuildContext,
) -> Result<Box<dyn Agent>, HyperError> {
    match REGISTRY.iter().find(|l| l.name == algorithm) {
        Some(l) => (l.build)(hyperparameters, ctx),
        None => Err(unknown_algorithm(algorithm)),
    }
}
