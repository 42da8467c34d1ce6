//! The house's rules, read from the source: imports point down the floors, and no source file
//! reaches 700 lines.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

/// Each top-level module and its floor: a module may use its own floor and the ones below.
const FLOORS: &[(&str, u32)] = &[
    ("mujoco", 0),
    ("rng", 0),
    ("store", 1),
    ("env", 2),
    ("buffer", 3),
    ("agent", 4),
    ("system", 5),
    ("bench", 6),
    ("experiment", 6),
    ("cli", 7),
];

const MAX_LINES: usize = 700;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The top-level module a file under src/ belongs to (src/lib.rs and src/main.rs: none).
fn module_of(file: &Path) -> Option<String> {
    let rel = file.strip_prefix(root().join("src")).unwrap();
    let first = rel.components().next()?.as_os_str().to_str()?.to_string();
    let name = first.trim_end_matches(".rs").to_string();
    (name != "lib" && name != "main").then_some(name)
}

/// Every `crate::<module>` a source text names.
fn crate_uses(text: &str) -> Vec<String> {
    let mut found = Vec::new();
    let mut rest = text;
    while let Some(at) = rest.find("crate::") {
        let after = &rest[at + "crate::".len()..];
        let name: String = after
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        if !name.is_empty() {
            found.push(name);
        }
        rest = after;
    }
    found
}

#[test]
fn every_top_level_module_has_a_floor() {
    let floors: BTreeMap<_, _> = FLOORS.iter().copied().collect();
    let mut files = Vec::new();
    rust_files(&root().join("src"), &mut files);
    for file in &files {
        if let Some(module) = module_of(file) {
            assert!(
                floors.contains_key(module.as_str()),
                "{}: module `{module}` has no floor in tests/house/layers.rs",
                file.display()
            );
        }
    }
}

#[test]
fn imports_point_down() {
    let floors: BTreeMap<_, _> = FLOORS.iter().copied().collect();
    let mut files = Vec::new();
    rust_files(&root().join("src"), &mut files);
    let mut wrong = Vec::new();
    for file in &files {
        let Some(module) = module_of(file) else {
            continue;
        };
        let Some(&own) = floors.get(module.as_str()) else {
            continue;
        };
        let text = fs::read_to_string(file).unwrap();
        for used in crate_uses(&text) {
            if let Some(&floor) = floors.get(used.as_str()) {
                if floor > own {
                    wrong.push(format!(
                        "{} (floor {own}) uses crate::{used} (floor {floor})",
                        file.display()
                    ));
                }
            }
        }
    }
    wrong.sort();
    wrong.dedup();
    assert!(
        wrong.is_empty(),
        "imports pointing up:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn the_checker_sees_an_upward_import() {
    assert_eq!(
        crate_uses("use crate::experiment::run::Status;\nlet x = crate::rng::Stream::new();"),
        ["experiment", "rng"]
    );
}

#[test]
fn source_files_stay_under_the_limit() {
    let mut files = Vec::new();
    for dir in ["src", "tests", "python/src"] {
        let dir = root().join(dir);
        if dir.exists() {
            rust_files(&dir, &mut files);
        }
    }
    let mut long: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let lines = fs::read_to_string(f).unwrap().lines().count();
            (lines >= MAX_LINES).then(|| format!("{}: {lines} lines", f.display()))
        })
        .collect();
    long.sort();
    assert!(
        long.is_empty(),
        "files of {MAX_LINES} lines or more:\n{}",
        long.join("\n")
    );
}
