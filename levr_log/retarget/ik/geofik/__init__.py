from levr_log.retarget.ik.geofik.geofik import GeofikIK

__all__ = ["GeofikIK"]
