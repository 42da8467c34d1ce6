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

/// Whether the command line asks clap for `--version` (or `-V`), which prints [`long_version`].
pub fn asked_for(mut args: impl Iterator<Item = String>) -> bool {
    args.next();
    args.any(|a| a == "--version" || a == "-V")
}

#[cfg(test)]
mod tests {
    use super::asked_for;

    fn line(words: &[&str]) -> bool {
        asked_for(words.iter().map(|w| w.to_string()))
    }

    #[test]
    fn only_a_version_flag_asks_for_the_long_version() {
        assert!(line(&["runner", "--version"]));
        assert!(line(&["runner", "-V"]));
        assert!(!line(&["runner", "versions"]));
        assert!(!line(&["runner", "train", "runs/a"]));
        // The program's own name is not an argument.
        assert!(!line(&["--version"]));
    }
}
