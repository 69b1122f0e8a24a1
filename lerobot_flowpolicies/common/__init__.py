"""What the three policies share on top of LeRobot's diffusion policy: config, model and policy bases."""
