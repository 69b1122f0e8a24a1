"""lerobot-flowpolicies: `regression_unet`, `flow_unet`, `meanflow_unet`, `shortcut_unet`, `dmd_unet` and
`consistency_unet` policy types for LeRobot, and the flow math they share with the toy study (`flows`, free of LeRobot).

Importing the package imports nothing else: the types are registered with LeRobot by
`lerobot_flowpolicies.registry`, which LeRobot imports at start-up through the entry module
`lerobot_policy_flowpolicies`.
"""
