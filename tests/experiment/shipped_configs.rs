//! Every shipped sweep file (configs/*.yaml) dry-runs and plans the runs its text asks for:
//! tasks x variants (each grid expanded to the product of its value lists) x seeds, counted here
//! from the YAML itself, not through the sweep code.

use crate::common;

use common::dry_run;
use serde_yaml::Value;
use std::path::Path;

/// (tasks, variants after grid expansion, seeds) read straight from a sweep file's YAML.
fn planned(text: &str) -> (usize, usize, usize) {
    let mut doc: Value = serde_yaml::from_str(text).unwrap();
    // Merge keys (`<<: *anchor`) may bring a variant its grid.
    doc.apply_merge().unwrap();
    let tasks = doc["tasks"].as_sequence().expect("tasks: a list").len();
    let variants = doc["variants"]
        .as_mapping()
        .expect("variants: a mapping")
        .values()
        .map(|v| match v.get("grid") {
            None => 1,
            Some(grid) => grid
                .as_mapping()
                .expect("grid: a mapping")
                .values()
                .map(|values| values.as_sequence().expect("grid values: a list").len())
                .product(),
        })
        .sum();
    let seeds = match &doc["seeds"] {
        Value::Number(n) => n.as_u64().expect("seeds: a count") as usize,
        Value::Sequence(s) => s.len(),
        other => panic!("seeds: {other:?}"),
    };
    (tasks, variants, seeds)
}

#[test]
fn every_shipped_config_dry_runs_with_the_run_count_its_file_asks_for() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .collect();
    files.sort();
    assert!(files.len() >= 7, "{files:?}");
    for path in files {
        let name = path.file_name().unwrap().to_str().unwrap();
        let (t, v, s) = planned(&std::fs::read_to_string(&path).unwrap());
        let runs = t * v * s;
        let out = dry_run(&format!("configs/{name}"));
        let head = out.lines().next().unwrap_or_default();
        let expected = format!("{t} tasks x {v} variants x {s} seeds = {runs} runs in ");
        assert!(head.contains(&expected), "{name}: want '{expected}': {out}");
        // One numbered line per run, each with its own folder.
        let mut folders: Vec<&str> = out
            .lines()
            .filter(|l| {
                let first = l.split_whitespace().next().unwrap_or_default();
                l.starts_with(' ') && first.parse::<usize>().is_ok()
            })
            .map(|l| l.split_whitespace().nth(1).unwrap())
            .collect();
        assert_eq!(folders.len(), runs, "{name}: {out}");
        folders.sort();
        folders.dedup();
        assert_eq!(folders.len(), runs, "{name}: a folder listed twice");
    }
}
