//! HER and the env agree on what the learner sees: for every task and every HER strategy, a
//! relabelled sample's learner inputs (observation ++ goal, for the state and the next state)
//! equal the inputs the env produces in that state with the relabelled goal as its goal. This
//! fails whenever an observation holds a copy of the goal that relabelling does not overwrite.

use panda_rl::buffer::Transition;
use panda_rl::buffer::{BufferConfig, Dims, HerConfig, HerStrategy, ReplayBuffer};
use panda_rl::env::{tasks, Env, EnvConfig, GoalObs};
use panda_rl::mujoco::State;
use panda_rl::rng;
use rand::Rng as _;

const STRATEGIES: [HerStrategy; 4] = [
    HerStrategy::Final,
    HerStrategy::Future,
    HerStrategy::Episode,
    HerStrategy::FinalFuture,
];
const EPISODES: u64 = 3;
const STEPS: usize = 12;

/// Seeded random episodes pushed into a fresh buffer; `states[row]` is the simulator state of
/// buffer row `row` and its episode's goal (rows are consecutive: an episode of L steps takes
/// L + 1).
fn fill(env: &mut Env, strategy: HerStrategy) -> (ReplayBuffer, Vec<(State, Vec<f32>)>) {
    let cfg = BufferConfig {
        capacity: 10_000,
        per: None,
        her: HerConfig {
            strategy,
            k: 4,
            ..HerConfig::default()
        },
    };
    let mut buf = ReplayBuffer::new(
        cfg,
        Dims::of(env.info()),
        env.goal_space(),
        rng::stream(5, "buffer", 0),
    )
    .unwrap();
    let mut states = Vec::new();
    let mut r = rng::stream(7, "her-actions", 0);
    for e in 0..EPISODES {
        let mut obs: GoalObs = env.reset(100 + e).unwrap();
        let goal = obs.desired_goal.clone();
        states.push((env.sim_state(), goal.clone()));
        for _ in 0..STEPS {
            let a: Vec<f32> = (0..env.action_dim())
                .map(|_| r.gen_range(-1.0f32..=1.0))
                .collect();
            let s = env.step(&a).unwrap();
            states.push((env.sim_state(), goal.clone()));
            buf.push(&Transition {
                obs: &obs,
                action: &a,
                reward: s.reward,
                next_obs: &s.obs,
                terminated: s.terminated,
                truncated: s.truncated,
            })
            .unwrap();
            obs = s.obs;
            if s.terminated || s.truncated {
                break;
            }
        }
        buf.end_episode();
    }
    (buf, states)
}

/// The learner's input for one row: observation ++ goal.
fn input(obs: &[f32], goal: &[f32]) -> Vec<u32> {
    obs.iter().chain(goal).map(|x| x.to_bits()).collect()
}

#[test]
fn relabelled_inputs_are_inputs_the_env_produces() {
    for name in tasks::NAMES {
        let mut cfg = EnvConfig::new(name);
        cfg.max_steps = STEPS;
        let mut env = Env::new(&cfg).unwrap();
        for strategy in STRATEGIES {
            let (mut buf, states) = fill(&mut env, strategy);
            let b = buf.sample(512).unwrap();
            let (o, g) = (b.obs_dim, b.goal_dim);
            let mut differing = 0;
            for i in 0..b.size {
                if !b.relabelled[i] {
                    continue;
                }
                let goal = &b.desired_goal[i * g..(i + 1) * g];
                let row = b.indices[i];
                for (k, obs) in [(0, &b.obs), (1, &b.next_obs)] {
                    let (state, real_goal) = &states[row + k];
                    let real = env.restore_sim_state(state).unwrap();
                    let with_goal = env.set_goal(goal).unwrap();
                    assert_eq!(
                        input(&obs[i * o..(i + 1) * o], goal),
                        input(&with_goal.observation, &with_goal.desired_goal),
                        "{name}, {strategy:?}: sample {i} (row {row}+{k}) with goal {goal:?}"
                    );
                    // The state's own observation is the stored one: only the goal moved.
                    assert_eq!(real.observation, with_goal.observation, "{name}");
                    if real_goal != goal {
                        differing += 1;
                    }
                }
            }
            assert!(
                differing > 100,
                "{name}, {strategy:?}: only {differing} relabelled goals differ from the real one"
            );
        }
    }
}

/// `set_goal` moves only the goal: the reward of the state follows the new goal.
#[test]
fn set_goal_changes_the_goal_and_nothing_else() {
    for name in tasks::NAMES {
        let mut env = Env::new(&EnvConfig::new(name)).unwrap();
        let o = env.reset(3).unwrap();
        let moved = env.set_goal(&o.achieved_goal).unwrap();
        assert_eq!(moved.desired_goal, o.achieved_goal, "{name}");
        assert_eq!(moved.observation, o.observation, "{name}");
        assert_eq!(
            env.compute_reward(&moved.achieved_goal, &moved.desired_goal),
            1.0,
            "{name}"
        );
        // A reset brings back the task's own goal.
        assert_eq!(env.reset(3).unwrap(), o, "{name}");
        assert!(env.set_goal(&o.achieved_goal[1..]).is_err(), "{name}");
    }
}
