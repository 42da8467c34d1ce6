//! `runner bench agent|env|buffer`: speed measurements, reported as ratios measured in one run.

use crate::{bench, env};
use std::process::ExitCode;

/// `runner bench agent LEARNER`.
/// `small`: rbf_dqn at small sizes (a quick check that every figure is produced).
/// `sb3`: stable-baselines3's gradient steps/s for td3 and sac (the goal's reference).
/// `study_sizes`: the off-policy learners at the CPU studies' sizes (`learner` may be `all`).
pub fn bench_agent(
    learner: &str,
    seconds: f64,
    task: Option<String>,
    small: bool,
    sb3: Option<f64>,
    study_sizes: bool,
) -> anyhow::Result<ExitCode> {
    if study_sizes {
        if small || sb3.is_some() || task.is_some() {
            anyhow::bail!("--study-sizes takes no --small, --task or --sb3-steps-per-second");
        }
        return bench::study::run(learner, seconds, &mut std::io::stdout())
            .map(|()| ExitCode::SUCCESS);
    }
    agent(learner, seconds, task, small, sb3).map(|()| ExitCode::SUCCESS)
}

fn agent(
    learner: &str,
    seconds: f64,
    task: Option<String>,
    small: bool,
    sb3: Option<f64>,
) -> anyhow::Result<()> {
    let out = &mut std::io::stdout();
    if small && learner != "rbf_dqn" {
        anyhow::bail!("--small applies to rbf_dqn");
    }
    if sb3.is_some() && !matches!(learner, "td3" | "sac") {
        anyhow::bail!("--sb3-steps-per-second applies to td3 and sac");
    }
    if bench::baselines::LEARNERS.contains(&learner) {
        let mut opts = bench::baselines::BaselineBenchOptions {
            seconds,
            sb3_steps_per_second: sb3,
            ..Default::default()
        };
        if let Some(task) = task {
            opts.task = task;
        }
        return bench::baselines::run(learner, &opts, out);
    }
    if bench::agent::LEARNERS.contains(&learner) && task.is_some() {
        anyhow::bail!(
            "--task applies to {}",
            bench::baselines::LEARNERS.join(", ")
        );
    }
    if !bench::agent::LEARNERS.contains(&learner) {
        anyhow::bail!(
            "unknown learner '{learner}' for `bench agent`; known: {}, {}",
            bench::agent::LEARNERS.join(", "),
            bench::baselines::LEARNERS.join(", ")
        );
    }
    bench::agent::run(
        learner,
        &bench::agent::AgentBenchOptions { seconds, small },
        out,
    )
}

/// `runner bench env --resets N`: N resets per task over consecutive seeds.
pub fn bench_resets(tasks: Vec<String>, n: u64, seed: u64) -> anyhow::Result<ExitCode> {
    if n == 0 {
        anyhow::bail!("--resets must be at least 1");
    }
    bench::env::run_resets(&study_or(tasks)?, n, seed)?;
    Ok(ExitCode::SUCCESS)
}

/// `runner bench env`: env steps/s against raw substeps/s.
pub fn bench_env(tasks: Vec<String>, seconds: f64, seed: u64) -> anyhow::Result<ExitCode> {
    if !(seconds.is_finite() && seconds >= 0.0) {
        anyhow::bail!("--seconds must be a non-negative number, got {seconds}");
    }
    bench::env::run(&study_or(tasks)?, seconds, seed)?;
    Ok(ExitCode::SUCCESS)
}

/// `runner bench buffer`.
pub fn bench_buffer(b: &bench::buffer::BufferBench) -> anyhow::Result<ExitCode> {
    bench::buffer::run(b).map(|()| ExitCode::SUCCESS)
}

/// The given tasks, or every study task.
fn study_or(tasks: Vec<String>) -> anyhow::Result<Vec<String>> {
    Ok(if tasks.is_empty() {
        let mut study = Vec::new();
        for name in env::tasks::NAMES {
            if !env::tasks::info(name)?.debug {
                study.push(name.to_string());
            }
        }
        study
    } else {
        tasks
    })
}
