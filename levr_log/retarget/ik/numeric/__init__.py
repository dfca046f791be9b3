from levr_log.retarget.ik.numeric.numeric import NumericIK

__all__ = ["NumericIK"]
