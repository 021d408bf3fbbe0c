# ManiSkill 3 on the CPU physics backend: one env per process.
backend: physx_cpu
render_backend: auto    # auto: a GPU Vulkan device when there is one, else lavapipe
num_envs: 1
max_episode_steps: 200
reward_mode: normalized_dense
open_extent: 0.9
