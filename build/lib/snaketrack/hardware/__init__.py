"""The robot: its physical description and the CAN servo layer (no MuJoCo, no torch)."""
