"""Push-T data: the Diffusion Policy zarr as a LeRobotDataset, and recorded states placed in gym-pusht."""
