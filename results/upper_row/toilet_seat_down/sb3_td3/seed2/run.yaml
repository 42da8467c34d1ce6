task: toilet_seat_down
variant: sb3_td3
algorithm: td3
implementation: sb3
seed: 2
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
  learning_rate: 0.001
  buffer_size: 1000000
  learning_starts: 100
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  action_noise:
    type: normal
    sigma: 0.1
  replay_buffer_class: null
  replay_buffer_kwargs: {}
  optimize_memory_usage: false
  policy_delay: 2
  target_policy_noise: 0.2
  target_noise_clip: 0.5
  stats_window_size: 100
  policy_kwargs: {}
  normalize: false
