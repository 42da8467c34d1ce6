task: push_button
variant: rbf_dqn_her_bf16
algorithm: rbf_dqn
seed: 3
episodes: 1000
max_steps: 100
eps: null
gripper: continuous
eval:
  every: 10
  episodes: 10
checkpoint_every: 50
save_episodes:
  train_every: 50
  eval: true
hyperparameters:
  num_centroids: 50
  beta: 1.0
  lr: 0.001
  lr_location: 0.0001
  optimizer: rmsprop
  rmsprop_alpha: 0.99
  rmsprop_eps: 1e-8
  adam_eps: 1e-8
  gamma: 0.95
  tau: 0.005
  dropout: 0.4
  value_hidden:
  - 64
  - 64
  location_hidden:
  - 64
  action_bound: 1.0
  exploration: epsilon_greedy
  epsilon_power: 5.0
  noise_std: 0.1
  double_q: false
  dueling: false
  updates_per_episode: 50
  batch_size: 64
  learning_starts: 64
  precision: bf16
  loss: squared
  huber_delta: 1.0
  max_grad_norm: null
  buffer:
    capacity: 100000
    per: null
    her:
      strategy: future
      k: 4
  normalize:
    enabled: false
    clip: 10.0
