"""Entry module for LeRobot's third-party plugin discovery: importing it registers our policy types."""

import lerobot_flowpolicies.registry  # noqa: F401
