# ManiSkill 3 on the GPU physics backend: num_envs batched environments in one process.
backend: physx_cuda
render_backend: gpu
num_envs: 256
