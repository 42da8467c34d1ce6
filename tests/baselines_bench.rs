//! `runner bench agent td3|sac|ppo` runs end to end and rejects bad options (its timings are
//! not checked here).

mod common;

#[test]
fn bench_agent_runs_for_each_baseline_and_rejects_bad_options() {
    for learner in ["td3", "sac", "ppo"] {
        let out = common::runner()
            .args(["bench", "agent", learner, "--seconds", "0.01"])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{learner}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        for needle in [
            "machine matmul",
            "gradient steps/s",
            "% of the measured matmul rate",
            "act (one input)",
        ] {
            assert!(text.contains(needle), "{learner}: no '{needle}' in\n{text}");
        }
    }
    for (args, msg) in [
        (vec!["dqn"], "unknown learner 'dqn'"),
        (vec!["td3", "--seconds=-1"], "--seconds"),
        (vec!["td3", "--seconds", "nan"], "--seconds"),
        (vec!["sac", "--task", "nope"], "unknown task 'nope'"),
    ] {
        let out = common::runner()
            .args(["bench", "agent"])
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(msg),
            "{args:?}: {err}"
        );
    }
}
