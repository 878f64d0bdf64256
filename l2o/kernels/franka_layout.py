"""Data layout shared by the Franka Warp kernels and their torch counterparts (no Warp
import, so the torch path works without it)."""

from __future__ import annotations

NUM_JOINTS = 7
#: state = q (7), dq (7), ddq (7), t (1)
STATE_DIM = 3 * NUM_JOINTS + 1
#: cost parameter slots of the rollout kernel (see :mod:`l2o.kernels.franka_warp`)
W_GOAL, W_GOAL_TERMINAL, W_ROT, W_ROT_TERMINAL = 0, 1, 2, 3
W_QLIM, QLIM_MARGIN, W_VLIM, VLIM_SCALE = 4, 5, 6, 7
W_STOP, STOP_DECEL, W_SMOOTH, W_EFFORT = 8, 9, 10, 11
NUM_PARAMS = 12
