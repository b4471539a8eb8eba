"""References for the laws: the paper's T1-T4, Table 9, feasible variants."""

from mavcontract.trajectory.base import ReferenceGrid, Trajectory
from mavcontract.trajectory.catalog import TRAJECTORIES, make_trajectory

__all__ = ["TRAJECTORIES", "ReferenceGrid", "Trajectory", "make_trajectory"]
