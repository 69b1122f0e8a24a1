# 2 CPU processes, data-parallel over gloo: the multi-process path, testable without a GPU.
# `accelerate launch` starts multi-CPU processes through MPI (mpirun must be installed). Without MPI,
# `torchrun --nproc_per_node=2 $(which lerobot-train) ...` builds the same process group (what the tests use).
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
