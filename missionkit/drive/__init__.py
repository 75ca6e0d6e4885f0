"""Driving a planned fleet on its autopilots: progress along each robot's plan and one fleet clock."""
