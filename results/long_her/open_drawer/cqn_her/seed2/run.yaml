task: open_drawer
variant: cqn_her
algorithm: cqn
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
  preset: cqn
  levels: 3
  bins: 5
  bin_values: intervals
  aggregation: cqn
  hidden:
  - 256
  - 256
  layer_norm: true
  activation: silu
  dueling: false
  lr: 0.00005
  weight_decay: 0.1
  adam_eps: 1e-8
  gamma: 0.95
  n_step: 1
  double_q: true
  loss: mse
  huber_delta: 1.0
  tau: 0.02
  target_update_every: 1
  batch_size: 128
  learning_starts: 1000
  train_freq: 5
  gradient_steps: 3
  exploration: gaussian
  exploration_std: 0.01
  epsilon: 0.1
  buffer:
    capacity: 200000
    per: null
    her:
      strategy: future
      k: 4
  normalize:
    enabled: false
    clip: 10.0
