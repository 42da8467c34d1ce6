# The paper's ablation (Rammohan et al.): RBF-DQN, +HER, +PER, +HER+PER on the five tasks.
# Where every setting comes from ("Drawer.hyper" is SreehariRamMohan/rainbow_RBFDQN
# rbf_hyper_parameters/Drawer.hyper, the authors' public RLBench file; "buffer_class.py" is
# common/buffer_class.py of the same repository):
# - 3 seeds, 3000 episodes of at most 200 steps: the paper's protocol (README, "Configs").
# - eval every 10 episodes, 10 greedy episodes; checkpoints every 10; saved episodes: our choice
#   (frequent enough for learning curves and resuming at this cost per episode).
# - rbf_dqn defaults (src/agent/rbf_dqn/, README "Learners"):
#   N 500, beta 0.05, lr 1e-5, lr_location 5e-6, epsilon power p 5, RMSprop: the project's
#     earlier "co-authors' RLBench settings"; no public file we found has them (Drawer.hyper:
#     N 100, temperature 0.15, lr 5e-5, location lr 1e-4, p 3, Adam). Unverified: set
#     `optimizer: adam` and those values to run the public file's settings instead.
#   dropout 0.4, batch 256, 1000 updates per episode, 500k buffer, gamma 0.99, value head
#     3 x 512, location head 1 x 512: Drawer.hyper.
#   tau 0.005: kavosh8/RBFDQN_pytorch rbf_hyper_parameters/10.hyper
#     (target_network_learning_rate; Drawer.hyper has 0.0005).
#   epsilon-greedy exploration: Drawer.hyper (policy_type e_greedy); learning_starts 256 (one
#     batch): our choice.
# - HER final goal plus k = 4 future goals: the paper's "final + future" relabelling.
# - PER alpha 0.1, beta0 0.4: Drawer.hyper (alpha, per_beta_start); beta through
#   linspace(beta0, 1, 10), one value per tenth of training (1.0 from 90% on): buffer_class.py
#   (whose stored version starts its linspace at 0.6, not at per_beta_start); IS weights
#   computed but not applied: as the authors' runs (src/buffer/config.rs, apply_is_weights).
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
      buffer: {per: {alpha: 0.1, beta0: 0.4, beta_schedule: authors_linspace, beta_steps: 10, apply_is_weights: false}}
  rbf_dqn_her_per:
    algorithm: rbf_dqn
    hyperparameters:
      buffer:
        her: {strategy: final_future, k: 4}
        per: {alpha: 0.1, beta0: 0.4, beta_schedule: authors_linspace, beta_steps: 10, apply_is_weights: false}
report: {threshold: 0.8, baseline: rbf_dqn, window: 5}
