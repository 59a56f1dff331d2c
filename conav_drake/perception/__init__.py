"""Perception chain (paper Sec. 4.1): lidar ray casting and noise, occupancy grid, leg detectors
(U-Net and a classical baseline), the leg-to-robot transform (Eq. 2) and the gait-velocity EKF.

Plain numpy/torch modules; they never import pydrake (the Drake LeafSystems wrap them).
"""
