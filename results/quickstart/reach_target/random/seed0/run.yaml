task: reach_target
variant: random
algorithm: random
seed: 0
episodes: 400
max_steps: 50
eps: 0.05
gripper: continuous
eval:
  every: 10
  episodes: 10
checkpoint_every: 50
save_episodes:
  train_every: 50
  eval: true
hyperparameters: {}
