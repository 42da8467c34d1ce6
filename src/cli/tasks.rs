//! `runner tasks`: every task with its observation, goal and action sizes, reset and success
//! rule.

use super::emit;
use crate::env;
use std::process::ExitCode;

pub fn tasks() -> anyhow::Result<ExitCode> {
    emit(&task_list()?)?;
    Ok(ExitCode::SUCCESS)
}

/// What `runner tasks` prints.
pub fn task_list() -> anyhow::Result<String> {
    let mut text = String::new();
    for name in env::tasks::NAMES {
        let i = env::tasks::info(name)?;
        let layout: Vec<String> = i
            .observation_layout
            .iter()
            .map(|(f, n)| format!("{f} {n}"))
            .collect();
        let paper = match i.paper_state {
            Some((n, what)) => format!(
                "\n  state: ours {} (observation {} + goal {}), the paper's {n}: {what}",
                i.obs_dim + i.goal_dim,
                i.obs_dim,
                i.goal_dim
            ),
            None => String::new(),
        };
        let (rlbench, differs) = i.rlbench_success;
        let rlbench = if i.debug {
            String::new()
        } else {
            format!(
                "\n  RLBench's success: {rlbench}{}",
                differs.map_or_else(|| " (exactly ours)".to_string(), |d| format!("; {d}"))
            )
        };
        text += &format!(
            "{}{}\n  {}\n  observation {} ({}), goal {}, action {}{paper}\n  reset: {}\n  {}{rlbench}\n  eps = {} (the success test and HER's relabelling tolerance: one goal test), {} substeps of {} s per action\n\n",
            i.name,
            if i.debug { " (debug task)" } else { "" },
            i.summary,
            i.obs_dim,
            layout.join(", "),
            i.goal_dim,
            i.action_dim,
            i.randomisation,
            i.success_rule,
            i.eps,
            i.substeps,
            i.timestep
        );
    }
    Ok(text)
}
