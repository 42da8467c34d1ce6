//! `runner bench agent rbf_dqn --small` runs end to end and prints every figure the bench
//! promises: the kernel against the tensor formula (agreeing), every kernel path bit for bit
//! against the baseline path, the gradient steps in f32, bf16 and double-Q with their layer FLOP
//! rates, the step at the CPU study's sizes, acting, and the bf16 Q drift, each goal with its
//! verdict (timings are not checked).

use crate::common;

/// Parameters of a fully connected net with these layer widths (input first).
fn mlp_parameters(widths: &[usize]) -> usize {
    widths.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
}

#[test]
fn bench_agent_rbf_dqn_small_prints_every_figure() {
    let out = common::succeeds(common::runner().args([
        "bench",
        "agent",
        "rbf_dqn",
        "--small",
        "--seconds",
        "0.01",
    ]));
    let text = String::from_utf8_lossy(&out.stdout);
    // --small: N 50, B 64, value head 64-64, location head 64, on obs 27 + goal 3, A 8.
    let (input, n, a) = (30, 50, 8);
    let parameters = mlp_parameters(&[input, 64, 64, n]) + mlp_parameters(&[input, 64, n * a]);
    for needle in [
        "rbf_dqn at small settings".to_string(),
        format!("N {n}, A {a}, B 64, S {input}"),
        "matmul 256x512 @ 512x4000:".into(),
        "matmul 256x512 @ 512x4000 in bf16".into(),
        "target max over centroids (B 64): fused kernel".into(),
        "ns per centroid pair (goal <= 0.6)".into(),
        "x the tensor formula (goal >= 40x".into(),
        "  path baseline ".into(),
        "gradient step, f32 layers:".into(),
        "gradient step, bf16 layers:".into(),
        "gradient step, f32 layers, double-Q:".into(),
        format!("({parameters} parameters)"),
        "[goal 2] step without the kernel at".into(),
        "[goal 2] f32 gradient step".into(),
        "greedy action (B 1, f32):".into(),
        "[goal 3] bf16 gradient step".into(),
        "x the f32 step (".into(),
        "[goal 4] Q after 20 updates from the same start".into(),
        "gradient step at the CPU study's sizes (cpu_study.yaml rbf_dqn_her: N 100, value \
         [256, 256], location [256], B 128, double-Q as the study):"
            .into(),
        "B 128, without double-Q):".into(),
        "gradient step at the CPU study's sizes in bf16 (double-Q):".into(),
        "ms CPU per update, layer matmuls at".into(),
    ] {
        assert!(text.contains(&needle), "no '{needle}' in\n{text}");
    }
    // The fused kernel and the tensor formula agree on max_j Q.
    let diff: f64 = text
        .split("max relative difference of max_j Q ")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("no kernel difference in\n{text}"));
    assert!(diff < 1e-5, "kernel and tensor formula differ by {diff}");
    // Every kernel path reproduces the baseline path's bits.
    let paths: Vec<&str> = text.lines().filter(|l| l.starts_with("  path ")).collect();
    assert!(!paths.is_empty(), "{text}");
    for line in paths {
        assert!(
            line.ends_with("bits identical to the baseline path: yes"),
            "{line}"
        );
    }
    // Every goal line carries its verdict, but goal 4 (a drift) and the bf16 ratio on a CPU
    // without bf16 hardware, which has no goal.
    let goals: Vec<&str> = text.lines().filter(|l| l.contains("[goal ")).collect();
    assert_eq!(goals.len(), 7, "{text}");
    for line in &goals[..6] {
        let judged = line.contains(": PASS") || line.contains(": FAIL");
        assert_eq!(
            judged,
            !line.contains("no goal without bf16 hardware"),
            "{line}"
        );
    }
}

#[test]
fn small_is_refused_for_other_learners() {
    for learner in ["cqn", "td3"] {
        let out = common::runner()
            .args(["bench", "agent", learner, "--small"])
            .output()
            .unwrap();
        assert!(!out.status.success(), "{learner}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("--small applies to rbf_dqn"),
            "{learner}: {err}"
        );
    }
}
