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
    stand_in_for(root, "663a941", version);
}

/// [`stand_in`] named for `commit`.
fn stand_in_for(root: &Path, commit: &str, version: &str) {
    let bin = root.join("study-bin");
    std::fs::create_dir_all(bin.join(format!("mjcf-{commit}"))).unwrap();
    let path = bin.join(format!("runner-{commit}"));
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

/// upper_row runs on OpenBLAS's SkylakeX kernels where the CPU has all five AVX-512 flags they
/// need, on Haswell's elsewhere; long_her stays on Haswell on either CPU.
#[test]
fn upper_row_takes_skylakex_only_where_the_cpu_has_avx512() {
    let avx2 = "flags\t\t: fpu sse2 avx avx2 fma\n";
    let avx512 = "flags\t\t: fpu sse2 avx avx2 fma avx512f avx512dq avx512cd avx512bw avx512vl\n";
    let no_vl = "flags\t\t: fpu sse2 avx avx2 fma avx512f avx512dq avx512cd avx512bw\n";
    for (name, flags, study, core) in [
        ("avx512", avx512, "upper_row", "SkylakeX"),
        ("avx2", avx2, "upper_row", "Haswell"),
        ("no_vl", no_vl, "upper_row", "Haswell"),
        ("avx512_long_her", avx512, "long_her", "Haswell"),
    ] {
        let root = scratch(&format!("study_resume_core_{name}"));
        stand_in_for(&root, "3eaa3c1", "3eaa3c131762");
        stand_in_for(&root, "663a941", "663a94118917");
        let cpuinfo = root.join("cpuinfo");
        std::fs::write(&cpuinfo, format!("processor\t: 0\n{flags}")).unwrap();
        let out = Command::new(Path::new(REPO).join("scripts/study-resume.sh"))
            .arg(study)
            .env("STUDY_ROOT", &root)
            .env("STUDY_CPUINFO", &cpuinfo)
            .output()
            .unwrap();
        assert!(out.status.success(), "{name}: {out:?}");
        let called = std::fs::read_to_string(root.join("called")).unwrap();
        let fields: Vec<&str> = called.trim().split(" | ").collect();
        assert!(
            fields[0].starts_with(&format!("sweep configs/{study}.yaml --out ")),
            "{name}: {called}"
        );
        assert_eq!(fields[1], core, "{name}: {called}");
        let said = String::from_utf8_lossy(&out.stdout);
        assert!(
            said.contains(&format!(", OPENBLAS_CORETYPE={core}\n")),
            "{name}: {said}"
        );
    }
}
