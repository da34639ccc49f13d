# td3-general's hyperparameters: the paper's TD3 (Aerospace 10(10):895 Sec. 3; soarbench train td3's
# configuration, baselines/policies/td3/seed_0.json) as far as stable-baselines3's TD3 takes them: 64x64 ReLU
# networks, batch 256, buffer 1e5, 1000 random steps first, Gaussian action noise 0.1, gamma 0.99, polyak 0.005,
# policy delay 2, target noise 0.2 clipped at 0.5. One change [C]: a constant learning rate of 1e-3 (the paper's
# trainer decays 1e-2 -> 1e-3 log-linearly over its step cap, which a YAML file cannot express).
TD3:
  learning_rate: 1.0e-3
  batch_size: 256
  buffer_size: 100000
  learning_starts: 1000
  gamma: 0.99
  tau: 0.005
  policy_delay: 2
  target_policy_noise: 0.2
  target_noise_clip: 0.5
  noise_type: normal
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[64, 64])"
