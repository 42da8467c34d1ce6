# The paper's comparison: RBF-DQN against TD3, SAC and PPO on the five tasks, same protocol as
# configs/ablation.yaml. Where every setting comes from:
# - 3 seeds, 3000 episodes of at most 200 steps: the paper's protocol (README, "Configs").
# - eval every 10 episodes, 10 greedy episodes; checkpoints every 10: our choice, as in
#   configs/ablation.yaml.
# - rbf_dqn: its defaults, sourced one by one in configs/ablation.yaml.
# - td3, sac, ppo: stable-baselines3's defaults (README "Learners" lists them: TD3 lr 1e-3,
#   net [400, 300], learning_starts 100; SAC lr 3e-4, net [256, 256], learned entropy
#   coefficient; PPO lr 3e-4, n_steps 2048, batch 64, 10 epochs), except TD3's N(0, 0.1)
#   exploration noise, the TD3 paper's (SB3 adds none by default).
# - cqn, decqn: the `cqn` learner's two presets (README "Learners" lists every default with
#   its source): CQN (3 levels x 5 bins, 512 x 2 with LayerNorm and SiLU, AdamW lr 5e-5 and
#   weight decay 0.1, tau 0.02, N(0, 0.01^2) exploration) and DecQN (1 level, 2 bins,
#   mean over dimensions, 3-step returns, double Q, Huber loss, epsilon 0.1). Both without
#   CQN's C51 head (not implemented yet) and without demonstrations (the CQN paper's RLBench
#   runs start from demonstrations; this comparison gives no learner any).
# Paper scale: see README ("Configs") for the measured cost, and run it on a cluster:
# runner sweep configs/baselines.yaml --backend slurm ...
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
  cqn:
    algorithm: cqn
    hyperparameters: {preset: cqn}
  decqn:
    algorithm: cqn
    hyperparameters: {preset: decqn}
report: {threshold: 0.8, baseline: rbf_dqn, window: 5}
