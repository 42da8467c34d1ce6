task: open_drawer
variant: decqn_her
algorithm: cqn
seed: 4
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
  preset: decqn
  levels: 1
  bins: 2
  bin_values: grid
  aggregation: mean
  hidden:
  - 256
  - 256
  layer_norm: true
  activation: silu
  dueling: false
  lr: 0.0001
  weight_decay: 0.0
  adam_eps: 1e-8
  gamma: 0.95
  n_step: 3
  double_q: true
  loss: huber
  huber_delta: 1.0
  tau: 1.0
  target_update_every: 100
  batch_size: 128
  learning_starts: 1000
  train_freq: 5
  gradient_steps: 3
  exploration: epsilon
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
