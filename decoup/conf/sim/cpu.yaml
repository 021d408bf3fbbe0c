# ManiSkill 3 on the CPU physics backend, one env per process: the defaults of the sim section of decoup/config.py.
backend: physx_cpu
