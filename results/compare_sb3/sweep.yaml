name: quickstart_vs_sb3
out: runs/quickstart
tasks:
- reach_target
seeds: 3
episodes: 400
max_steps: 50
eps: 0.05
eval:
  every: 10
  episodes: 10
checkpoint_every: 50
save_episodes:
  train_every: 50
  eval: true
variants:
  td3_her:
    algorithm: td3
    hyperparameters:
      gamma: 0.95
      net_arch:
      - 64
      - 64
      tau: 0.05
      learning_starts: 1000
      buffer:
        capacity: 100000
        her:
          strategy: future
          k: 4
      normalize:
        enabled: true
  sac_her:
    algorithm: sac
    hyperparameters:
      gamma: 0.95
      net_arch:
      - 64
      - 64
      tau: 0.05
      learning_starts: 1000
      ent_coef_init: 0.05
      buffer:
        capacity: 100000
        her:
          strategy: future
          k: 4
      normalize:
        enabled: true
report:
  threshold: 0.8
  baseline: td3_her
  window: 5
