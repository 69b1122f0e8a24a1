# 2 CPU processes, data-parallel over gloo: the multi-process path, testable without a GPU.
compute_environment: LOCAL_MACHINE
distributed_type: MULTI_CPU
num_machines: 1
num_processes: 2
machine_rank: 0
mixed_precision: "no"
main_training_function: main
rdzv_backend: static
same_network: true
use_cpu: true
