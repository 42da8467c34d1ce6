//! Generates the MuJoCo FFI with bindgen, links the system libmujoco, and records the git commit.

use std::env;
use std::path::{Path, PathBuf};
use std::process::Command;

const LIB_DIRS: &[&str] = &[
    "/usr/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu",
    "/usr/lib",
    "/usr/local/lib",
];

fn fail(line: &str) -> ! {
    eprintln!("error: {line}");
    println!("cargo:warning={line}");
    std::process::exit(1);
}

fn find_in(dirs: &[PathBuf], prefix: &str) -> Option<PathBuf> {
    for dir in dirs {
        let Ok(entries) = std::fs::read_dir(dir) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with(prefix) && name.contains(".so") {
                return Some(dir.clone());
            }
        }
    }
    None
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=MUJOCO_INCLUDE_DIR");
    println!("cargo:rerun-if-env-changed=MUJOCO_LIB_DIR");

    let include = env::var("MUJOCO_INCLUDE_DIR").unwrap_or_else(|_| "/usr/include".into());
    let header = Path::new(&include).join("mujoco/mujoco.h");
    if !header.exists() {
        fail(&format!(
            "{} not found: install the Debian package libmujoco-dev (scripts/setup.sh does it)",
            header.display()
        ));
    }
    let lib_dirs: Vec<PathBuf> = match env::var("MUJOCO_LIB_DIR") {
        Ok(d) => vec![PathBuf::from(d)],
        Err(_) => LIB_DIRS.iter().map(PathBuf::from).collect(),
    };
    let Some(lib_dir) = find_in(&lib_dirs, "libmujoco.so") else {
        fail("libmujoco.so not found: install the Debian package libmujoco-dev (scripts/setup.sh does it)");
    };
    let mut clang_dirs = lib_dirs.clone();
    if let Ok(entries) = std::fs::read_dir("/usr/lib") {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with("llvm-") {
                clang_dirs.push(e.path().join("lib"));
            }
        }
    }
    if env::var_os("LIBCLANG_PATH").is_none() && find_in(&clang_dirs, "libclang").is_none() {
        fail("libclang not found (bindgen needs it): install the Debian package libclang-dev (scripts/setup.sh does it)");
    }

    println!("cargo:rustc-link-search=native={}", lib_dir.display());
    println!("cargo:rustc-link-lib=dylib=mujoco");
    println!("cargo:rerun-if-changed={}", header.display());

    let bindings = bindgen::Builder::default()
        .header(header.to_string_lossy())
        .clang_arg(format!("-I{include}"))
        .allowlist_function("mj.*")
        .allowlist_type("mj.*")
        .allowlist_var("mj.*")
        .override_abi(bindgen::Abi::CUnwind, ".*")
        .derive_default(true)
        .layout_tests(false)
        .generate()
        .unwrap_or_else(|e| fail(&format!("bindgen failed on {}: {e}", header.display())));
    let out = PathBuf::from(env::var("OUT_DIR").unwrap()).join("mujoco_ffi.rs");
    bindings
        .write_to_file(&out)
        .unwrap_or_else(|e| fail(&format!("cannot write {}: {e}", out.display())));

    record_git_commit();
}

fn record_git_commit() {
    let git = |args: &[&str]| -> Option<String> {
        let out = Command::new("git").args(args).output().ok()?;
        out.status
            .success()
            .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
    };
    let commit = git(&["rev-parse", "--short=12", "HEAD"]).unwrap_or_else(|| "unknown".into());
    let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
        .map(|s| !s.is_empty())
        .unwrap_or(false);
    let commit = if dirty {
        format!("{commit}-dirty")
    } else {
        commit
    };
    println!("cargo:rustc-env=PANDA_RL_GIT_COMMIT={commit}");
    if let Some(dir) = git(&["rev-parse", "--git-dir"]) {
        println!("cargo:rerun-if-changed={dir}/HEAD");
        println!("cargo:rerun-if-changed={dir}/index");
    }
}
