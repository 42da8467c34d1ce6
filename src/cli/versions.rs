//! `runner versions` and `runner --version`: the versions a result depends on.

use crate::system;
use std::process::ExitCode;

/// The long version text: the crate and git commit, then MuJoCo, LibTorch, BLAS and CPU paths.
pub fn long_version() -> String {
    let v = system::versions();
    format!(
        "{} (git {})\nMuJoCo {}\nLibTorch {}\nBLAS {}\nCPU {}",
        v.panda_rl, v.git_commit, v.mujoco, v.libtorch, v.blas, v.cpu
    )
}

/// `runner versions`.
pub fn versions() -> anyhow::Result<ExitCode> {
    println!("runner {}", long_version());
    Ok(ExitCode::SUCCESS)
}
