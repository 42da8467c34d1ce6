//! `runner bench agent td3|sac|ppo` runs end to end and rejects bad options (its timings are
//! not checked here).

use crate::common;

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
        let goal = ">= 1.5x stable-baselines3's gradient steps/s";
        assert_eq!(text.contains(goal), learner != "ppo", "{learner}:\n{text}");
    }
    // With SB3's figure the goal line gives the ratio: a tiny SB3 figure passes, a huge one fails.
    for (sb3, verdict) in [("0.001", "PASS"), ("1e9", "FAIL")] {
        let out = common::runner()
            .args(["bench", "agent", "sac", "--seconds", "0.01"])
            .args(["--sb3-steps-per-second", sb3])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        let line = text
            .lines()
            .find(|l| l.starts_with("goal: >= 1.5x"))
            .unwrap_or_else(|| panic!("no goal line in\n{text}"));
        assert!(
            line.contains("(given) = ") && line.ends_with(verdict),
            "{sb3}: {line}"
        );
    }
    for (args, msg) in [
        (vec!["dqn"], "unknown learner 'dqn'"),
        (vec!["td3", "--seconds=-1"], "--seconds"),
        (vec!["td3", "--seconds", "nan"], "--seconds"),
        (vec!["sac", "--task", "nope"], "unknown task 'nope'"),
        (
            vec!["td3", "--sb3-steps-per-second", "0"],
            "--sb3-steps-per-second must be a positive number",
        ),
        (
            vec!["ppo", "--sb3-steps-per-second", "60"],
            "--sb3-steps-per-second applies to td3 and sac",
        ),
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
