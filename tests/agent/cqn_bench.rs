//! `runner bench agent cqn` runs end to end and prints both presets beside RBF-DQN (its
//! timings are not checked here).

use crate::common;

#[test]
fn bench_agent_cqn_prints_both_presets_beside_rbf_dqn() {
    let out =
        common::succeeds(common::runner().args(["bench", "agent", "cqn", "--seconds", "0.01"]));
    let text = String::from_utf8_lossy(&out.stdout);
    for needle in [
        "matmul 256x512 @ 512x4000",
        "cqn (3 level(s) x 5 bins",
        "decqn (1 level(s) x 2 bins",
        "% of the measured matmul rate",
        "rbf_dqn (paper settings) gradient step at the same B 256",
        "x RBF-DQN's gradient steps/s",
    ] {
        assert!(text.contains(needle), "no '{needle}' in\n{text}");
    }
    let out = common::runner()
        .args(["bench", "agent", "cqn", "--task", "push_button"])
        .output()
        .unwrap();
    assert!(!out.status.success());
}
