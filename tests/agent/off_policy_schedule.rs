//! When off-policy learners start training: without HER (and without PER) the replay buffer
//! serves the current episode, so TD3 and SAC take their first gradient step at the env step
//! where the buffer holds `learning_starts` transitions, inside the first episode (as
//! stable-baselines3); with HER they wait for the first completed episode.

use panda_rl::agent::registry::build;
use panda_rl::agent::{BuildContext, Dims, Transition};
use panda_rl::env::{GoalObs, GoalSpace};

fn obs(k: usize) -> GoalObs {
    let f = k as f32 * 0.01;
    GoalObs {
        observation: vec![f, -f, 0.5],
        achieved_goal: vec![f, -f],
        desired_goal: vec![0.9, 0.9],
    }
}

/// Gradient steps reported after each of 12 steps of one open episode.
fn steps_per_env_step(algorithm: &str, her: bool) -> Vec<u64> {
    let ctx = BuildContext {
        dims: Dims {
            obs: 3,
            goal: 2,
            action: 2,
        },
        goal_space: GoalSpace::new(2, 0.05),
        seed: 1,
        episodes: 10,
        max_steps: 50,
    };
    let strategy = if her { "future" } else { "none" };
    let hyper: serde_yaml::Value = serde_yaml::from_str(&format!(
        "{{learning_starts: 5, batch_size: 4, net_arch: [8], \
         buffer: {{capacity: 1000, her: {{strategy: {strategy}, k: 4}}}}}}"
    ))
    .unwrap();
    let mut agent = build(algorithm, &hyper, &ctx).unwrap();
    (0..12)
        .map(|k| {
            let (o, next) = (obs(k), obs(k + 1));
            let a = agent.act(&o, true);
            agent
                .observe(&Transition {
                    obs: &o,
                    action: &a,
                    reward: 0.0,
                    next_obs: &next,
                    terminated: false,
                    truncated: false,
                })
                .unwrap()
                .gradient_steps
        })
        .collect()
}

#[test]
fn without_her_training_starts_inside_the_first_episode() {
    for algorithm in ["td3", "sac"] {
        let mut want = vec![0u64; 4];
        want.extend([1; 8]);
        assert_eq!(
            steps_per_env_step(algorithm, false),
            want,
            "{algorithm} without HER"
        );
        assert_eq!(
            steps_per_env_step(algorithm, true),
            vec![0; 12],
            "{algorithm} with HER: completed episodes only"
        );
    }
}
