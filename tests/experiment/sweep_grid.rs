//! Hyperparameter grids in sweep files: expansion, names, dry-run listing and errors; the
//! studies' sweep files and their run counts.

use crate::common;

use common::*;
use panda_rl::experiment::sweep::Sweep;
use std::path::Path;

const GRID: &str = "name: g\nout: OUT\ntasks: [point_reach]\nseeds: 2\nepisodes: 10\nmax_steps: 10\nvariants:\n  plain: {algorithm: rbf_dqn}\n  g:\n    algorithm: rbf_dqn\n    hyperparameters: {num_centroids: 10, buffer: {capacity: 1000}}\n    grid: {lr: [1.0e-4, 3.0e-4], beta: [0.5, 1], buffer.her.k: [4]}\n";

#[test]
fn a_grid_expands_into_one_named_variant_per_combination() {
    let d = scratch("grid_expand");
    let f = sweep_file(&d, GRID);
    let sw = Sweep::load(&f, None).unwrap();
    assert_eq!(
        sw.variants,
        [
            "plain",
            "g__lr_1e-4__beta_0.5__buffer.her.k_4",
            "g__lr_1e-4__beta_1__buffer.her.k_4",
            "g__lr_3e-4__beta_0.5__buffer.her.k_4",
            "g__lr_3e-4__beta_1__buffer.her.k_4",
        ]
    );
    assert_eq!(sw.runs.len(), 5 * 2);
    let run = sw
        .runs
        .iter()
        .find(|r| r.spec.variant == "g__lr_3e-4__beta_0.5__buffer.her.k_4" && r.spec.seed == 1)
        .unwrap();
    let hp = &run.spec.hyperparameters;
    assert_eq!(hp["lr"].as_f64(), Some(3e-4));
    assert_eq!(hp["beta"].as_f64(), Some(0.5));
    assert_eq!(hp["num_centroids"].as_u64(), Some(10));
    assert_eq!(hp["buffer"]["capacity"].as_u64(), Some(1000));
    assert_eq!(hp["buffer"]["her"]["k"].as_u64(), Some(4));
    assert!(run
        .dir
        .ends_with("point_reach/g__lr_3e-4__beta_0.5__buffer.her.k_4/seed1"));

    let out = common::succeeds(runner().args(["sweep", "--dry-run"]).arg(&f));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("1 tasks x 5 variants x 2 seeds = 10 runs"),
        "{text}"
    );
    assert!(
        text.contains("grid g: 4 combinations of lr x beta x buffer.her.k"),
        "{text}"
    );
    assert!(
        text.contains("point_reach/g__lr_1e-4__beta_1__buffer.her.k_4/seed0"),
        "{text}"
    );
    assert!(!d.join("out").exists());
}

fn error_of(d: &Path, text: &str) -> String {
    let f = sweep_file(d, text);
    let out = runner()
        .args(["sweep", "--dry-run"])
        .arg(&f)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(!d.join("out").exists());
    String::from_utf8_lossy(&out.stderr).trim().to_string()
}

#[test]
fn bad_grids_are_refused_naming_file_and_key() {
    let d = scratch("grid_errors");
    let shown = d.join("sweep.yaml").display().to_string();
    let cases: [(&str, &str, &str); 7] = [
        ("[1.0e-4, -1]", "", "variants.g.grid.lr: "),
        ("[]", "", "variants.g.grid.lr: give at least one value"),
        ("0.1", "", "variants.g.grid.lr: give a list of values"),
        ("[a/b]", "", "variants.g.grid.lr[0]: 'a/b' names a folder"),
        (
            "[0.1, 0.1]",
            "",
            "variants.g.grid.lr[1]: '0.1' is listed twice",
        ),
        ("[0.1]", "lr: 0.2", "variants.g.grid.lr: is also set"),
        (
            "[0.1]\n      bogus_key: [1]",
            "",
            "variants.g.grid.bogus_key: ",
        ),
    ];
    for (values, base, want) in cases {
        let text = format!(
            "name: g\nout: OUT\ntasks: [point_reach]\nseeds: 1\nepisodes: 10\nvariants:\n  g:\n    algorithm: rbf_dqn\n    hyperparameters: {{{base}}}\n    grid:\n      lr: {values}\n"
        );
        let e = error_of(&d, &text);
        assert!(e.contains(&format!("{shown}: {want}")), "{values}: {e}");
    }
    // A bad value names the combination it is in.
    let e = error_of(
        &d,
        "name: g\nout: OUT\ntasks: [point_reach]\nseeds: 1\nepisodes: 10\nvariants:\n  g:\n    algorithm: rbf_dqn\n    grid: {lr: [1.0e-4, -1]}\n",
    );
    assert!(e.contains("(in g__lr_-1)"), "{e}");
    // An expanded name that another variant already has.
    let e = error_of(
        &d,
        "name: g\nout: OUT\ntasks: [point_reach]\nseeds: 1\nepisodes: 10\nvariants:\n  g__lr_0.1: {algorithm: rbf_dqn}\n  g:\n    algorithm: rbf_dqn\n    grid: {lr: [0.1]}\n",
    );
    assert!(
        e.contains(&format!(
            "{shown}: variants.g.grid: makes a variant named 'g__lr_0.1', which another variant already has"
        )),
        "{e}"
    );
    // The baseline must be a combination, not the grid's variant.
    let e = error_of(
        &d,
        "name: g\nout: OUT\ntasks: [point_reach]\nseeds: 1\nepisodes: 10\nvariants:\n  g:\n    algorithm: rbf_dqn\n    grid: {lr: [0.1]}\nreport: {baseline: g}\n",
    );
    assert!(
        e.contains(
            "report.baseline: 'g' has a grid: name one of its combinations, e.g. 'g__lr_0.1'"
        ),
        "{e}"
    );
}

#[test]
fn the_ablation_and_sensitivity_studies_have_the_planned_runs() {
    let text = dry_run("configs/cpu_ablation.yaml");
    assert!(
        text.contains("5 tasks x 4 variants x 3 seeds = 60 runs"),
        "{text}"
    );
    assert!(
        text.contains("variants: rbf_dqn, rbf_dqn_her, rbf_dqn_per, rbf_dqn_her_per"),
        "{text}"
    );
    let text = dry_run("configs/sensitivity.yaml");
    assert!(
        text.contains("1 tasks x 13 variants x 3 seeds = 39 runs"),
        "{text}"
    );
    for line in [
        "grid lr: 4 combinations of lr x lr_location",
        "grid beta: 2 combinations of beta",
        "grid tau: 2 combinations of tau",
        "grid clip: 2 combinations of max_grad_norm",
        "grid huber: 1 combination of loss",
    ] {
        assert!(text.contains(line), "{line}: {text}");
    }
    // The base variant is cpu_study's RBF-DQN+HER, key for key, over twice the episodes.
    let study = Sweep::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/cpu_study.yaml"),
        None,
    )
    .unwrap();
    let sens = Sweep::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/sensitivity.yaml"),
        None,
    )
    .unwrap();
    let hp = |sw: &Sweep, v: &str| {
        sw.runs
            .iter()
            .find(|r| r.spec.variant == v && r.spec.task == "reach_target")
            .unwrap()
            .spec
            .clone()
    };
    let (a, b) = (hp(&study, "rbf_dqn_her"), hp(&sens, "base"));
    assert_eq!(a.hyperparameters, b.hyperparameters);
    assert_eq!(
        (2 * a.episodes, a.max_steps, a.eps, &a.eval),
        (b.episodes, b.max_steps, b.eps, &b.eval)
    );
    assert!(!b.goal_in_observation);
    // goal_copy is base with the goal copied into the observation, nothing else.
    let copy = hp(&sens, "goal_copy");
    assert!(copy.goal_in_observation);
    assert_eq!(copy.hyperparameters, b.hyperparameters);
    assert_eq!(
        (copy.episodes, copy.max_steps, copy.eps),
        (b.episodes, b.max_steps, b.eps)
    );
    let huber = hp(&sens, "huber__loss_huber").hyperparameters;
    assert_eq!(huber["loss"].as_str(), Some("huber"));
    assert_eq!(huber["lr"], b.hyperparameters["lr"]);
}

/// A sweep file that repeats a learner block, and the same file with anchors and merge keys.
const EXPANDED: &str = "name: m\nout: OUT\ntasks: [point_reach]\nseeds: 2\nepisodes: 10\nmax_steps: 10\nvariants:\n  a:\n    algorithm: rbf_dqn\n    hyperparameters:\n      num_centroids: 10\n      lr: 1.0e-4\n      buffer: {capacity: 1000}\n  b:\n    algorithm: rbf_dqn\n    goal_in_observation: true\n    hyperparameters:\n      num_centroids: 10\n      lr: 3.0e-4\n      buffer: {capacity: 1000}\n  c:\n    algorithm: rbf_dqn\n    hyperparameters:\n      num_centroids: 10\n      buffer: {capacity: 1000}\n    grid: {lr: [1.0e-4, 3.0e-4]}\n";
const MERGED: &str = "name: m\nout: OUT\ntasks: [point_reach]\nseeds: 2\nepisodes: 10\nmax_steps: 10\nvariants:\n  a: &a\n    algorithm: rbf_dqn\n    hyperparameters:\n      <<: &shared\n        num_centroids: 10\n        buffer: {capacity: 1000}\n      lr: 1.0e-4\n  b:\n    <<: *a\n    goal_in_observation: true\n    hyperparameters: {<<: *shared, lr: 3.0e-4}\n  c:\n    algorithm: rbf_dqn\n    hyperparameters: *shared\n    grid: {lr: [1.0e-4, 3.0e-4]}\n";

fn parsed(text: &str) -> Result<Sweep, String> {
    let p = Path::new("m.yaml");
    Sweep::parse(text, "m.yaml", p, Some(Path::new("/nonexistent/out"))).map_err(|e| e.to_string())
}

#[test]
fn merge_keys_expand_to_the_same_runs_as_the_repeated_blocks() {
    let (expanded, merged) = (parsed(EXPANDED).unwrap(), parsed(MERGED).unwrap());
    assert_eq!(merged.variants, ["a", "b", "c__lr_1e-4", "c__lr_3e-4"]);
    assert_eq!(merged.variants, expanded.variants);
    assert_eq!(merged.origins, expanded.origins);
    assert_eq!(merged.runs, expanded.runs);
    let b = merged.runs.iter().find(|r| r.spec.variant == "b").unwrap();
    assert!(b.spec.goal_in_observation);
    assert_eq!(b.spec.hyperparameters["lr"].as_f64(), Some(3e-4));
    assert_eq!(b.spec.hyperparameters["num_centroids"].as_u64(), Some(10));
}

#[test]
fn a_key_written_beside_a_merge_wins_before_or_after_it() {
    let base = "name: m\nout: OUT\ntasks: [point_reach]\nseeds: 1\nepisodes: 10\nvariants:\n  a:\n    algorithm: rbf_dqn\n    hyperparameters: &hp {lr: 1.0e-4, beta: 2.0}\n";
    for b in [
        "  b:\n    algorithm: rbf_dqn\n    hyperparameters:\n      <<: *hp\n      beta: 3.0\n",
        "  b:\n    algorithm: rbf_dqn\n    hyperparameters:\n      beta: 3.0\n      <<: *hp\n",
    ] {
        let sw = parsed(&format!("{base}{b}")).unwrap();
        let hp = &sw.runs[1].spec.hyperparameters;
        assert_eq!(
            (hp["beta"].as_f64(), hp["lr"].as_f64()),
            (Some(3.0), Some(1e-4))
        );
        assert_eq!(sw.runs[0].spec.hyperparameters["beta"].as_f64(), Some(2.0));
    }
}

#[test]
fn errors_in_merged_files_name_the_key_and_its_line() {
    let head = "name: m\nout: OUT\ntasks: [point_reach]\nseeds: 1\nepisodes: 10\nvariants:\n  a: {algorithm: random}\n";
    // The unknown key came through the merge: its line is in the anchored block (line 9).
    let e = parsed(&format!(
        "{head}eval: &ev\n  every: 2\n  episodes: 3\nsave_episodes:\n  <<: *ev\n  eval: true\n"
    ))
    .unwrap_err();
    assert_eq!(
        e,
        "m.yaml: save_episodes: unknown field `every`, expected `train_every` or `eval` at line 9 column 3"
    );
    // A wrong type beside a merge: its own line.
    let e = parsed(&format!(
        "{head}eval: &ev\n  every: 2\nreport:\n  <<: {{}}\n  window: big\n"
    ))
    .unwrap_err();
    assert!(
        e.starts_with("m.yaml: report.window: invalid type: string \"big\", expected usize at line 12 column 3"),
        "{e}"
    );
    // The same errors in a file without merge keys read as serde_yaml words them.
    let e = parsed(&format!("{head}report:\n  window: big\n")).unwrap_err();
    assert_eq!(
        e,
        "m.yaml: report.window: invalid type: string \"big\", expected usize at line 9 column 11"
    );
    // A merge of something other than a mapping.
    for (value, kind) in [
        ("3", "a number"),
        ("[*ev, 1]", "a list holding something other than mappings"),
    ] {
        let e = parsed(&format!(
            "{head}eval: &ev\n  every: 2\nsave_episodes:\n  <<: {value}\n"
        ))
        .unwrap_err();
        assert_eq!(
            e,
            format!("m.yaml: save_episodes.<<: a merge key takes an anchored mapping or a list of them (`<<: *defaults`, `<<: [*a, *b]`), not {kind} at line 11 column 3")
        );
    }
}
