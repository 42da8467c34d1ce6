task: pick_and_lift
variant: ppo
algorithm: ppo
seed: 1
episodes: 500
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
  lr: 0.0003
  n_steps: 2048
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  clip_range_vf: null
  normalize_advantage: true
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  pi_net:
  - 64
  - 64
  vf_net:
  - 64
  - 64
  activation: tanh
  ortho_init: true
  log_std_init: 0.0
  adam_eps: 0.00001
  normalize:
    enabled: true
    clip: 10.0
