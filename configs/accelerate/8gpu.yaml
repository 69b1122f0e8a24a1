# 1 node x 8 GPUs, data-parallel (DDP). fp32: the Push-T UNet is small (the GPU tier's (512, 1024, 2048)
# UNet is ~250M parameters), and MeanFlow's training target is a forward-mode derivative (jvp) whose
# (t_end - t) du/dt term loses precision in bf16. Pass --mixed_precision=bf16 on the command line to trade
# that for speed on regression_unet / flow_unet / diffusion.
compute_environment: LOCAL_MACHINE
distributed_type: MULTI_GPU
num_machines: 1
num_processes: 8
machine_rank: 0
gpu_ids: all
mixed_precision: "no"
main_training_function: main
rdzv_backend: static
same_network: true
use_cpu: false
