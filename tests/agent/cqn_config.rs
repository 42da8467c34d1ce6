//! CQN / DecQN configuration: the presets fill what a run leaves out, bad values name their
//! key, and the shipped sweeps carry both variants.

use panda_rl::agent::cqn::{Aggregation, CqnConfig, Exploration, Loss, Preset};
use panda_rl::agent::registry::resolve_hyperparameters;
use panda_rl::agent::RunLength;

/// Presets fill what a run leaves out; bad values are refused naming their key.
#[test]
fn presets_fill_the_defaults_and_bad_values_name_their_key() {
    let run = RunLength {
        episodes: 10,
        max_steps: 50,
    };
    let parse =
        |text: &str| resolve_hyperparameters("cqn", &serde_yaml::from_str(text).unwrap(), run);
    let cqn = parse("{}").unwrap();
    assert_eq!(cqn["levels"], 3);
    assert_eq!(cqn["bins"], 5);
    assert_eq!(cqn["lr"], 5e-5);
    assert_eq!(cqn["weight_decay"], 0.1);
    assert_eq!(cqn["tau"], 0.02);
    assert_eq!(cqn["exploration_std"], 0.01);
    assert_eq!(
        cqn["hidden"],
        serde_yaml::from_str::<serde_yaml::Value>("[512, 512]").unwrap()
    );
    let dec = parse("{preset: decqn, bins: 3}").unwrap();
    let d: CqnConfig = serde_yaml::from_value({
        let mut v = dec.clone();
        let m = v.as_mapping_mut().unwrap();
        m.remove("buffer");
        m.remove("normalize");
        v
    })
    .unwrap();
    assert_eq!(d.preset, Preset::Decqn);
    assert_eq!((d.levels, d.bins, d.n_step), (1, 3, 3));
    assert_eq!(d.aggregation, Aggregation::Mean);
    assert_eq!(d.loss, Loss::Huber);
    assert_eq!(d.exploration, Exploration::Epsilon);
    assert!(d.double_q);
    for (text, key) in [
        ("{preset: dqn}", "hyperparameters.preset"),
        ("{bins: 1}", "hyperparameters.bins"),
        (
            "{levels: 2, bin_values: grid}",
            "hyperparameters.bin_values",
        ),
        ("{aggregation: sum}", "hyperparameters.aggregation"),
        ("{n_step: 0}", "hyperparameters.n_step"),
        ("{tau: 0}", "hyperparameters.tau"),
        ("{epsilon: 1.5}", "hyperparameters.epsilon"),
        ("{levels: 30}", "hyperparameters.levels"),
        ("{dropout: 0.1}", "hyperparameters"),
    ] {
        let e = parse(text).unwrap_err();
        assert!(
            e.key().starts_with(key),
            "{text}: key {} ({})",
            e.key(),
            e.message()
        );
    }
}

/// The paper-scale comparison carries a `cqn` and a `decqn` variant per task and seed, resolved
/// to their presets, beside the variants it had (cpu_study leaves them out for its budget).
#[test]
fn shipped_sweeps_have_cqn_and_decqn_variants() {
    use panda_rl::experiment::sweep::Sweep;
    for (file, cqn, decqn, runs) in [("baselines.yaml", "cqn", "decqn", 5 * 3 * 6)] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("configs")
            .join(file);
        let sweep = Sweep::load(&path, None).unwrap();
        assert_eq!(sweep.runs.len(), runs, "{file}");
        for (variant, preset) in [(cqn, "cqn"), (decqn, "decqn")] {
            let of_variant: Vec<_> = sweep
                .runs
                .iter()
                .filter(|r| r.spec.variant == variant)
                .collect();
            assert_eq!(of_variant.len(), runs / 6, "{file}: {variant}");
            for r in of_variant {
                assert_eq!(r.spec.algorithm, "cqn");
                assert_eq!(
                    r.spec.hyperparameters["preset"], preset,
                    "{file}: {variant}"
                );
            }
        }
    }
}
