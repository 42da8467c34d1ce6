//! `scripts/study-resume.sh`: a study resumes with the binary its plan fixes, from its
//! published runs when the machine has none, and refuses a binary of another commit. The
//! binary is a stand-in script that prints the version and records what it was asked.

use crate::common::scratch;
use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::Command;

const REPO: &str = env!("CARGO_MANIFEST_DIR");

/// A stand-in `runner-663a941` under `root/study-bin` that says `git <version>` and writes its
/// arguments and two environment variables to `root/called`.
fn stand_in(root: &Path, version: &str) {
    let bin = root.join("study-bin");
    std::fs::create_dir_all(bin.join("mjcf-663a941")).unwrap();
    let path = bin.join("runner-663a941");
    std::fs::write(
        &path,
        format!(
            "#!/bin/sh\nif [ \"$1\" = --version ]; then echo 'runner 0.1.0 (git {version})'; \
             exit 0; fi\necho \"$* | $OPENBLAS_CORETYPE | $PANDA_RL_MJCF_DIR\" > '{}'\n",
            root.join("called").display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
}

fn resume(root: &Path, args: &[&str]) -> std::process::Output {
    Command::new(Path::new(REPO).join("scripts/study-resume.sh"))
        .args(args)
        .env("STUDY_ROOT", root)
        .output()
        .unwrap()
}

#[test]
fn a_study_resumes_from_its_published_runs_with_its_plans_binary() {
    let root = scratch("study_resume");
    stand_in(&root, "663a94118917");
    let out = resume(&root, &["--jobs", "1", "long_her"]);
    assert!(out.status.success(), "{out:?}");
    let runs = root.join("runs/long_her");
    let called = std::fs::read_to_string(root.join("called")).unwrap();
    assert_eq!(
        called.trim(),
        format!(
            "sweep configs/long_her.yaml --out {} --jobs 1 --detach | Haswell | {}",
            runs.display(),
            root.join("study-bin/mjcf-663a941").display()
        )
    );
    // Seeded from results/long_her: its sweep file and a finished run.
    let published = Path::new(REPO).join("results/long_her");
    for file in ["sweep.yaml", "push_button/rbf_dqn_her/seed0/train.csv"] {
        assert_eq!(
            std::fs::read(runs.join(file)).unwrap(),
            std::fs::read(published.join(file)).unwrap(),
            "{file}"
        );
    }
}

#[test]
fn a_binary_of_another_commit_and_unknown_studies_are_refused() {
    let root = scratch("study_resume_wrong");
    stand_in(&root, "6637cb9c46db");
    let out = resume(&root, &["long_her"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("is not commit 663a941's build"),
        "{err}"
    );
    assert!(!root.join("called").exists() && !root.join("runs").exists());
    let out = resume(&root, &["cpu_study"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    assert!(err.contains("unknown study 'cpu_study' (known: long_her, upper_row, update_ratio)"));
}
