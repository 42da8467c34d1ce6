# Issue 30, item 2: why stable-baselines3 2.4.1 learns Reach Target slower than ours, one
# difference at a time. The quick start's protocol (configs/quickstart.yaml: 400 episodes of
# at most 50 steps, eps 0.05 m, greedy evaluation of 10 episodes every 10, gamma 0.95, [64, 64],
# tau 0.05, 1000 uniform-random steps, buffer 100,000, HER future k = 4, batch 256, one
# gradient step per env step, VecNormalize-style normalisation; TD3 lr 1e-3, exploration
# N(0, 0.1), policy delay 2, target noise 0.2 clipped at 0.5; SAC lr 3e-4, entropy coefficient
# learned from 0.05), 5 seeds, ours (`implementation: panda_rl`) beside SB3's own learners
# (`implementation: sb3`, the same keys under SB3's names).
#
# The differences that remain between the two with every key matched (README, "Against
# stable-baselines3"; results/parity/README.md has the file and line evidence) and the
# switches that remove them on our side:
#   relabelled done  SB3's HerReplayBuffer keeps the env's done on a relabelled transition
#                    (terminal only where the env terminated, on success with the real goal);
#                    ours is terminal where the relabelled reward is success.
#                    -> hyperparameters.buffer.her.relabelled_done: env
#   policy input     SB3's MultiInputPolicy concatenates achieved goal, desired goal and
#                    observation; ours reads observation ++ desired goal.
#                    -> achieved_goal_in_observation: true
#   env convention   not a difference (both train on the same env), but the one that makes
#                    SB3's relabelled done harmless: gymnasium-robotics' -1/0 reward with
#                    episodes that success does not end (SB3's done is then 0 everywhere, as
#                    ours with relabelled_done: env).
#                    -> reward: minus_one_zero, success_ends_episode: false (both sides)
# Variants: SB3 (*_sb3), ours as the quick start (*_ours), ours with SB3's relabelled done
# (*_ours_keep_done) and ours with every removable difference removed (*_ours_matched: SB3's
# relabelled done and its policy input).
#
# Cost, and the cut. A probe (60 episodes, one seed, while another run shared the machine)
# measured SB3 at about 22 TD3 and 15 SAC gradient steps per second and ours at about 65 TD3:
# a 400-episode run takes about 900 s (SB3 TD3), 1250 s (SB3 SAC), 150 s (ours TD3) and 250 s
# (ours SAC). The grid designed first (TD3 and SAC on Reach Target and Push Button, each
# difference alone, and the -1/0 env) came to more than 10 core-hours; this file is cut to
# about 2.9 core-hours: Reach Target only (where results/compare_sb3/ saw the gap), TD3 in
# full (SB3, ours, ours + SB3's relabelled done, ours matched), SAC on our side only (ours,
# + relabelled done, matched). Not run, for lack of time (the variants are spelled out at
# the end of this file, commented; since added, see below): SB3's SAC, the -1/0 non-terminating env
# (reward: minus_one_zero, success_ends_episode: false) for both implementations, and Push
# Button (max_steps 100 there: its scripted oracle needs about 46 steps, so 50 would leave a
# learner almost no slack). Longest runs first (SB3), so the pool finishes sooner.
# Added on 2026-12-22, after the first 35 runs (same seeds and settings; the sweep keeps the
# finished runs and trains only the new ones): SB3's SAC (`sac_sb3`), for the SAC half of
# issue 30's criterion, then the -1/0 non-terminating env for both implementations
# (`*_fetch`), where SB3's relabelled done is consistent and ours is matched to it.
# Then (04:50 UTC, after the fetch results): `sac_ours_matched_squash`, sac_ours_matched with
# SB3's tanh correction (`squash_correction: sb3`, difference 6), the SAC-only difference
# left between sac_ours_matched and sac_sb3 on the 1/0 env.
#   runner sweep configs/parity.yaml --out /work/runs/parity --jobs 2
#   scripts/publish-study.sh /work/runs/parity results/parity
#   results/parity/pairs.sh   (P(improvement) per comparison)
name: parity
out: runs/parity
tasks: [reach_target]
seeds: 5
episodes: 400
max_steps: 50
eval: {every: 10, episodes: 10}
checkpoint_every: 50
save_episodes: {train_every: 0, eval: false}
monitor: {tensorboard: false}
task_settings:
  reach_target: {eps: 0.05}
variants:
  td3_sb3_fetch: {algorithm: td3, implementation: sb3, reward: minus_one_zero, success_ends_episode: false, hyperparameters: {learning_rate: 1.0e-3, gamma: 0.95, tau: 0.05, learning_starts: 1000, buffer_size: 100000, batch_size: 256, train_freq: 1, gradient_steps: 1, policy_delay: 2, target_policy_noise: 0.2, target_noise_clip: 0.5, action_noise: {type: normal, sigma: 0.1}, replay_buffer_class: HerReplayBuffer, replay_buffer_kwargs: {n_sampled_goal: 4, goal_selection_strategy: future}, policy_kwargs: {net_arch: [64, 64]}, normalize: true}}
  sac_sb3_fetch: {algorithm: sac, implementation: sb3, reward: minus_one_zero, success_ends_episode: false, hyperparameters: {learning_rate: 3.0e-4, gamma: 0.95, tau: 0.05, learning_starts: 1000, buffer_size: 100000, batch_size: 256, train_freq: 1, gradient_steps: 1, ent_coef: auto_0.05, replay_buffer_class: HerReplayBuffer, replay_buffer_kwargs: {n_sampled_goal: 4, goal_selection_strategy: future}, policy_kwargs: {net_arch: [64, 64]}, normalize: true}}
  sac_sb3: {algorithm: sac, implementation: sb3, hyperparameters: {learning_rate: 3.0e-4, gamma: 0.95, tau: 0.05, learning_starts: 1000, buffer_size: 100000, batch_size: 256, train_freq: 1, gradient_steps: 1, ent_coef: auto_0.05, replay_buffer_class: HerReplayBuffer, replay_buffer_kwargs: {n_sampled_goal: 4, goal_selection_strategy: future}, policy_kwargs: {net_arch: [64, 64]}, normalize: true}}
  td3_sb3: {algorithm: td3, implementation: sb3, hyperparameters: {learning_rate: 1.0e-3, gamma: 0.95, tau: 0.05, learning_starts: 1000, buffer_size: 100000, batch_size: 256, train_freq: 1, gradient_steps: 1, policy_delay: 2, target_policy_noise: 0.2, target_noise_clip: 0.5, action_noise: {type: normal, sigma: 0.1}, replay_buffer_class: HerReplayBuffer, replay_buffer_kwargs: {n_sampled_goal: 4, goal_selection_strategy: future}, policy_kwargs: {net_arch: [64, 64]}, normalize: true}}
  td3_ours: {algorithm: td3, hyperparameters: {gamma: 0.95, net_arch: [64, 64], tau: 0.05, learning_starts: 1000, buffer: {capacity: 100000, her: {strategy: future, k: 4}}, normalize: {enabled: true}}}
  td3_ours_keep_done: {algorithm: td3, hyperparameters: {gamma: 0.95, net_arch: [64, 64], tau: 0.05, learning_starts: 1000, buffer: {capacity: 100000, her: {strategy: future, k: 4, relabelled_done: env}}, normalize: {enabled: true}}}
  td3_ours_matched: {algorithm: td3, achieved_goal_in_observation: true, hyperparameters: {gamma: 0.95, net_arch: [64, 64], tau: 0.05, learning_starts: 1000, buffer: {capacity: 100000, her: {strategy: future, k: 4, relabelled_done: env}}, normalize: {enabled: true}}}
  sac_ours: {algorithm: sac, hyperparameters: {gamma: 0.95, net_arch: [64, 64], tau: 0.05, learning_starts: 1000, ent_coef_init: 0.05, buffer: {capacity: 100000, her: {strategy: future, k: 4}}, normalize: {enabled: true}}}
  sac_ours_keep_done: {algorithm: sac, hyperparameters: {gamma: 0.95, net_arch: [64, 64], tau: 0.05, learning_starts: 1000, ent_coef_init: 0.05, buffer: {capacity: 100000, her: {strategy: future, k: 4, relabelled_done: env}}, normalize: {enabled: true}}}
  sac_ours_matched: {algorithm: sac, achieved_goal_in_observation: true, hyperparameters: {gamma: 0.95, net_arch: [64, 64], tau: 0.05, learning_starts: 1000, ent_coef_init: 0.05, buffer: {capacity: 100000, her: {strategy: future, k: 4, relabelled_done: env}}, normalize: {enabled: true}}}
  td3_ours_fetch: {algorithm: td3, reward: minus_one_zero, success_ends_episode: false, achieved_goal_in_observation: true, hyperparameters: {gamma: 0.95, net_arch: [64, 64], tau: 0.05, learning_starts: 1000, buffer: {capacity: 100000, her: {strategy: future, k: 4, relabelled_done: env}}, normalize: {enabled: true}}}
  sac_ours_fetch: {algorithm: sac, reward: minus_one_zero, success_ends_episode: false, achieved_goal_in_observation: true, hyperparameters: {gamma: 0.95, net_arch: [64, 64], tau: 0.05, learning_starts: 1000, ent_coef_init: 0.05, buffer: {capacity: 100000, her: {strategy: future, k: 4, relabelled_done: env}}, normalize: {enabled: true}}}
  sac_ours_matched_squash: {algorithm: sac, achieved_goal_in_observation: true, hyperparameters: {gamma: 0.95, net_arch: [64, 64], tau: 0.05, learning_starts: 1000, ent_coef_init: 0.05, squash_correction: sb3, buffer: {capacity: 100000, her: {strategy: future, k: 4, relabelled_done: env}}, normalize: {enabled: true}}}
report: {threshold: 0.8, baseline: td3_sb3, window: 5}
