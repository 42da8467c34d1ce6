# The paper's ablation (Rammohan et al.): RBF-DQN, +HER, +PER, +HER+PER on the five tasks,
# 3 seeds, 3000 episodes of at most 200 steps, with the seed paper's co-authors' RLBench settings
# (the rbf_dqn defaults: N 500, beta 0.05, lr 1e-5, lr_location 5e-6, p 5, dropout 0.4,
# RMSprop, batch 256, 1000 updates per episode, 500k buffer, gamma 0.99).
# HER: the final goal plus k = 4 future goals. PER as the authors ran it: alpha 0.1, beta from
# 0.4 to 1 in 10 steps over training, IS weights computed but not applied.
# Cost: paper scale. See README ("Configs") for the measured cost; on 2 cores this is months,
# so run it on a cluster: runner sweep configs/ablation.yaml --backend slurm ...
name: ablation
out: runs/ablation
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
  rbf_dqn_her:
    algorithm: rbf_dqn
    hyperparameters:
      buffer: {her: {strategy: final_future, k: 4}}
  rbf_dqn_per:
    algorithm: rbf_dqn
    hyperparameters:
      buffer: {per: {alpha: 0.1, beta0: 0.4, beta_schedule: stepped, beta_steps: 10, apply_is_weights: false}}
  rbf_dqn_her_per:
    algorithm: rbf_dqn
    hyperparameters:
      buffer:
        her: {strategy: final_future, k: 4}
        per: {alpha: 0.1, beta0: 0.4, beta_schedule: stepped, beta_steps: 10, apply_is_weights: false}
report: {threshold: 0.8, baseline: rbf_dqn, window: 5}
