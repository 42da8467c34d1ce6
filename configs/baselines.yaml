# The paper's comparison: RBF-DQN against TD3, SAC and PPO on the five tasks, same protocol as
# configs/ablation.yaml (3 seeds, 3000 episodes of at most 200 steps, greedy evaluation every
# 10 episodes). RBF-DQN with the seed paper's co-authors' settings (the rbf_dqn defaults); the
# baselines with stable-baselines3's defaults (TD3 adds N(0, 0.1) exploration noise, as in the
# TD3 paper). Paper scale: see README ("Configs") for the measured cost, and run it on a
# cluster: runner sweep configs/baselines.yaml --backend slurm ...
name: baselines
out: runs/baselines
tasks: [reach_target, push_button, toilet_seat_down, open_drawer, pick_and_lift]
seeds: 3
episodes: 3000
max_steps: 200
# RLBench's discrete gripper action, as in the paper's stack: (a[7] + 1) / 2 >= 0.5 opens fully,
# below it closes (pick_and_lift keeps the gripper locked closed).
gripper: discrete
eval: {every: 10, episodes: 10}
checkpoint_every: 10
save_episodes: {train_every: 100, eval: true}
variants:
  rbf_dqn:
    algorithm: rbf_dqn
  td3:
    algorithm: td3
  sac:
    algorithm: sac
  ppo:
    algorithm: ppo
report: {threshold: 0.8, baseline: rbf_dqn, window: 5}
