//! `runner bench blas` and the check of a forced OpenBLAS core, through the built binary.

use crate::common::*;

/// A forced core OpenBLAS does not know (it would pick another while the run recorded this
/// one) stops every command before any work, with the var, the value and the known cores;
/// nothing is written into the run folder.
#[test]
fn an_unknown_forced_blas_core_stops_before_any_work() {
    let d = scratch("cli_blas_core_unknown");
    write(
        &d.join("run.yaml"),
        "task: reach_target\nalgorithm: random\nseed: 1\nepisodes: 2\nmax_steps: 3\n",
    );
    for core in ["Cooperlake", "Skylake", "Katmai"] {
        let o = runner()
            .args(["train", "--quiet"])
            .arg(&d)
            .env("OPENBLAS_CORETYPE", core)
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&o.stderr).into_owned()
        );
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(
            err.starts_with(&format!(
                "error: OPENBLAS_CORETYPE={core} is not a core OpenBLAS 0.3.21 runs under that name"
            )),
            "{err}"
        );
        assert!(err.contains(", Haswell, Zen, SkylakeX;"), "{err}");
        let mut left: Vec<String> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(left, ["run.yaml"]);
    }
}

/// `bench blas` names the core it runs on (the environment's: tests force none) and finds
/// this machine's products within the bound of a correct f32 product.
#[test]
fn bench_blas_checks_the_products_of_the_core_in_use() {
    let o = runner()
        .args(["bench", "blas", "--seconds", "0"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{o:?}");
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    let lines: Vec<&str> = out.lines().collect();
    let first = match std::env::var("OPENBLAS_CORETYPE") {
        Ok(core) if !core.is_empty() => {
            format!("blas core {core} (forced by OPENBLAS_CORETYPE); blas threads 1; ")
        }
        _ => "blas core auto (OpenBLAS picked it; ".to_string(),
    };
    assert!(lines[0].starts_with(&first), "{out}");
    assert!(lines[1].starts_with("matmul 256x512 @ 512x4000: "), "{out}");
    assert!(lines[2].starts_with("accuracy: 810 f32 products"), "{out}");
    assert!(lines[2].ends_with(": PASS"), "{out}");
}

/// A forced core is recorded in OpenBLAS's spelling whatever its case, so that a resume under
/// another spelling of the same core is not a change.
#[test]
fn a_forced_core_is_recorded_in_one_spelling() {
    let o = runner()
        .arg("versions")
        .env("OPENBLAS_CORETYPE", "haswell")
        .output()
        .unwrap();
    assert!(o.status.success(), "{o:?}");
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    let cpu = out.lines().nth(4).unwrap();
    assert!(cpu.ends_with("; blas core Haswell"), "{cpu}");
}
