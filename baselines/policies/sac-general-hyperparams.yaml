# sac-general's hyperparameters: stable-baselines3's SAC defaults except the networks, 64x64 ReLU like TD3's
# (td3-general-hyperparams.yaml) [C]: the same capacity for both, and about 4x less compute per step on CPU than
# SB3's default 256x256 (the shipped sac agent's).
SAC:
  policy_kwargs: "dict(net_arch=[64, 64])"
