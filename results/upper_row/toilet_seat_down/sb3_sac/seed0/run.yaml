task: toilet_seat_down
variant: sb3_sac
algorithm: sac
implementation: sb3
seed: 0
episodes: 1000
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
  learning_rate: 0.0003
  buffer_size: 1000000
  learning_starts: 100
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  action_noise: null
  replay_buffer_class: null
  replay_buffer_kwargs: {}
  optimize_memory_usage: false
  ent_coef: auto
  target_update_interval: 1
  target_entropy: auto
  use_sde: false
  sde_sample_freq: -1
  use_sde_at_warmup: false
  stats_window_size: 100
  policy_kwargs: {}
  normalize: false
