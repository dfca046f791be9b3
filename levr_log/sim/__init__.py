"""Simulation tasks: the orange-cube task's start randomisation and success detection, and
lockstep collection of demonstrations on simulation time."""

from levr_log.robot.backends.sim.task import (
    FAILURE,
    SUCCESS,
    CubeScene,
    Outcome,
    OutcomeWatch,
    cube_start,
    place_cube,
)

__all__ = ["FAILURE", "SUCCESS", "CubeScene", "Outcome", "OutcomeWatch", "cube_start", "place_cube"]
