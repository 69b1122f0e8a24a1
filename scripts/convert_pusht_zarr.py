"""CLI: convert the Diffusion Policy Push-T zarr into a local LeRobotDataset. See --help."""

from lerobot_flowpolicies.datasets.pusht_zarr import main

if __name__ == "__main__":
    main()
