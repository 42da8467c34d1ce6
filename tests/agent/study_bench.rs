//! `runner bench agent all --study-sizes` runs end to end and prints, for every off-policy
//! learner at the CPU studies' sizes, the gradient step with its share of the matmul rate and
//! the 75% goal's verdict, its products alone, the share again from rounds interleaved with the
//! reference product, and a training episode split into env, acting,
//! sampling and updates (timings are not checked); unknown learners and other flags are refused.

use crate::common;

#[test]
fn study_sizes_prints_every_learners_figures() {
    let out = common::succeeds(common::runner().args([
        "bench",
        "agent",
        "all",
        "--study-sizes",
        "--seconds",
        "0.01",
    ]));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("matmul 256x512 @ 512x4000:"), "{text}");
    for (learner, source) in [
        ("rbf_dqn", "cpu_study.yaml rbf_dqn_her"),
        ("td3", "cpu_study.yaml td3_her"),
        ("sac", "cpu_study.yaml sac_her"),
        ("cqn", "long_her.yaml cqn_her"),
        ("decqn", "long_her.yaml decqn_her"),
    ] {
        let at = text
            .find(&format!("{learner} ({source}): gradient step "))
            .unwrap_or_else(|| panic!("{learner}: {text}"));
        let lines: Vec<&str> = text[at..].lines().take(4).collect();
        assert!(lines[0].contains("% of the f32 matmul rate (goal >= 75%): "));
        assert!(lines[0].ends_with("PASS") || lines[0].ends_with("FAIL"));
        assert!(lines[1].contains("layer products alone"), "{}", lines[1]);
        // Five rounds of the reference product and the step in turn, their median judged.
        let rounds = lines[2]
            .split("rounds ")
            .nth(1)
            .and_then(|r| r.split(')').next())
            .unwrap_or_else(|| panic!("{learner}: {}", lines[2]));
        assert!(
            lines[2].starts_with("  interleaved with the matmul, 5 rounds: ")
                && rounds.split(", ").count() == 5
                && (lines[2].ends_with("PASS") || lines[2].ends_with("FAIL")),
            "{learner}: {}",
            lines[2]
        );
        assert!(
            lines[3].contains("gradient steps per episode"),
            "{}",
            lines[3]
        );
        for part in ["env ", "acting ", "sampling ", "updates "] {
            assert!(lines[3].contains(part), "{learner}: {}", lines[3]);
        }
    }
}

#[test]
fn study_sizes_refuses_unknown_learners_and_other_flags() {
    for args in [
        vec!["ppo", "--study-sizes"],
        vec!["rbf_dqn", "--study-sizes", "--small"],
    ] {
        let out = common::runner()
            .args(["bench", "agent"])
            .args(&args)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?}");
    }
}
