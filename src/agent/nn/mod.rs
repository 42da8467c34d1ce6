//! Networks and their numerics, shared by every learner and knowing none of them: MLPs and
//! their init schemes ([`nets`]), hand-written forward and backward passes ([`layers`]),
//! optimizers ([`optim`]), running input normalisation ([`normalizer`]), Gaussian draws and
//! densities ([`gaussian`]) and RBF-DQN's maximum over centroids ([`rbf_kernel`]).

pub mod gaussian;
pub mod layers;
pub mod nets;
pub mod normalizer;
pub mod optim;
pub mod rbf_kernel;
