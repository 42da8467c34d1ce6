//! One episode of a run: acting, learning from it (training) and recording it if asked.

use crate::agent::{Agent, UpdateStats};
use crate::buffer::Transition;
use crate::env::{Env, GoalObs};
use crate::store::episodes::{EpisodeKind, SavedEpisode};
use crate::store::fault;
use anyhow::Result;

/// Runs one episode; returns (return, length, success, stats, saved episode if recording).
pub(super) struct EpisodeResult {
    pub ret: f64,
    pub length: usize,
    pub success: bool,
    pub stats: UpdateStats,
    pub saved: Option<SavedEpisode>,
}

pub(super) fn run_episode(
    env: &mut Env,
    agent: &mut dyn Agent,
    seed: u64,
    explore: bool,
    record: Option<(EpisodeKind, u64, u64)>,
) -> Result<EpisodeResult> {
    let mut obs: GoalObs = env.reset(seed)?;
    let mut saved = record.map(|(kind, episode, eval_index)| SavedEpisode {
        kind,
        episode,
        eval_index,
        task: env.info().name.to_string(),
        seed,
        initial_state: env.sim_state(),
        action_dim: env.action_dim(),
        actions: Vec::new(),
        rewards: Vec::new(),
        digests: Vec::new(),
        goal_dim: env.goal_dim(),
        achieved_goals: Vec::new(),
        success: false,
    });
    let mut stats = UpdateStats::default();
    let mut ret = 0.0;
    loop {
        let action = agent.act(&obs, explore);
        let step = env.step(&action)?;
        ret += f64::from(step.reward);
        if let Some(s) = saved.as_mut() {
            s.actions.extend_from_slice(&action);
            s.rewards.push(step.reward);
            s.digests.push(env.state_digest());
            s.achieved_goals.extend_from_slice(&step.obs.achieved_goal);
        }
        if explore {
            fault::point("train_step");
            stats.add(agent.observe(&Transition {
                obs: &obs,
                action: &action,
                reward: step.reward,
                next_obs: &step.obs,
                terminated: step.terminated,
                truncated: step.truncated,
            })?);
        }
        let end = step.terminated || step.truncated;
        obs = step.obs;
        if end {
            if let Some(s) = saved.as_mut() {
                s.success = step.success;
            }
            return Ok(EpisodeResult {
                ret,
                length: env.steps(),
                success: step.success,
                stats,
                saved,
            });
        }
    }
}
