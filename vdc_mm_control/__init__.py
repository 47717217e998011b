"""Adaptive Virtual Decomposition Control of a wheeled mobile manipulator (ROS 2 Jazzy)."""

__version__ = '0.1.0'
