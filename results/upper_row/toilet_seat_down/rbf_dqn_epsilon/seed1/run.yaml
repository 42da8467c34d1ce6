task: toilet_seat_down
variant: rbf_dqn_epsilon
algorithm: rbf_dqn
seed: 1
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
  num_centroids: 100
  beta: 1.0
  lr: 0.0003
  lr_location: 0.00003
  optimizer: rmsprop
  rmsprop_alpha: 0.99
  rmsprop_eps: 1e-8
  adam_eps: 1e-8
  gamma: 0.95
  tau: 0.005
  dropout: 0.4
  value_hidden:
  - 256
  - 256
  location_hidden:
  - 256
  action_bound: 1.0
  exploration: epsilon_greedy
  epsilon_power: 5.0
  noise_std: 0.1
  double_q: true
  dueling: false
  updates_per_episode: 60
  batch_size: 128
  learning_starts: 1000
  precision: f32
  loss: squared
  huber_delta: 1.0
  max_grad_norm: null
  buffer:
    capacity: 200000
    per: null
    her:
      strategy: none
      k: 4
  normalize:
    enabled: false
    clip: 10.0
