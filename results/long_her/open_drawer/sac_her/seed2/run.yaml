task: open_drawer
variant: sac_her
algorithm: sac
seed: 2
episodes: 1500
max_steps: 100
eps: null
gripper: continuous
eval:
  every: 20
  episodes: 10
checkpoint_every: 50
save_episodes:
  train_every: 100
  eval: true
hyperparameters:
  lr: 0.001
  gamma: 0.95
  tau: 0.05
  batch_size: 128
  learning_starts: 1000
  train_freq: 5
  gradient_steps: 3
  net_arch:
  - 256
  - 256
  n_critics: 2
  ent_coef: auto
  ent_coef_init: 1.0
  target_entropy: auto
  target_update_interval: 1
  log_std_min: -20.0
  log_std_max: 2.0
  adam_eps: 1e-8
  buffer:
    capacity: 200000
    per: null
    her:
      strategy: future
      k: 4
  normalize:
    enabled: true
    clip: 10.0
