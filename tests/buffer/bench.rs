//! `runner bench buffer` runs end to end on a small buffer and rejects bad options (its
//! timings are not checked here).

use panda_rl::bench::buffer::{run, BufferBench};

#[test]
fn bench_runs_and_rejects_bad_options() {
    panda_rl::mujoco::init().unwrap();
    let small = BufferBench {
        capacity: 2_000,
        batch: 32,
        episode_steps: 50,
        seconds: 0.01,
        ..BufferBench::default()
    };
    run(&small).unwrap();
    let bad = [
        (
            BufferBench {
                batch: 0,
                ..small.clone()
            },
            "--batch",
        ),
        (
            BufferBench {
                seconds: f64::NAN,
                ..small.clone()
            },
            "--seconds",
        ),
        (
            BufferBench {
                episode_steps: 2_000,
                ..small.clone()
            },
            "--episode-steps",
        ),
        (
            BufferBench {
                capacity: 1,
                ..small.clone()
            },
            "--episode-steps",
        ),
        (
            BufferBench {
                task: Some("nope".into()),
                ..small.clone()
            },
            "unknown task 'nope'",
        ),
    ];
    for (opts, msg) in bad {
        let err = format!("{:#}", run(&opts).unwrap_err());
        assert!(err.contains(msg), "{err}");
    }
}
