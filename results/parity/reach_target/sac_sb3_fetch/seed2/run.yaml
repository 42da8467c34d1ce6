task: reach_target
variant: sac_sb3_fetch
algorithm: sac
implementation: sb3
seed: 2
episodes: 400
max_steps: 50
eps: 0.05
gripper: continuous
reward: minus_one_zero
success_ends_episode: false
eval:
  every: 10
  episodes: 10
checkpoint_every: 50
save_episodes:
  train_every: 0
  eval: false
monitor:
  tensorboard: false
  collapse_factor: 2.0
hyperparameters:
  learning_rate: 0.0003
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  tau: 0.05
  gamma: 0.95
  train_freq: 1
  gradient_steps: 1
  action_noise: null
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs:
    n_sampled_goal: 4
    goal_selection_strategy: future
    copy_info_dict: false
  optimize_memory_usage: false
  ent_coef: auto_0.05
  target_update_interval: 1
  target_entropy: auto
  use_sde: false
  sde_sample_freq: -1
  use_sde_at_warmup: false
  stats_window_size: 100
  policy_kwargs:
    net_arch:
    - 64
    - 64
  normalize: true
