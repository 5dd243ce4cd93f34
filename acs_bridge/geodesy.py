"""WGS84 geodesy: geodetic <-> ECEF with pyproj, and a local east-north-up frame at an origin.

It lives in the bridge because the frame convention is part of the protocol: the engine
integrates in it and subscribers such as the visualiser place things in it, with one
implementation.

Physics runs in the local ENU frame of the scenario origin. ENU -> ECEF is the exact rigid
transform ``ecef = origin_ecef + R @ enu`` (R's columns are the east, north and up unit vectors
at the origin); ECEF <-> latitude/longitude/ellipsoidal height goes through PROJ
(EPSG:4978 geocentric, EPSG:4979 geographic 3D).
"""

from __future__ import annotations

import numpy as np
from pyproj import Transformer

_TO_ECEF = Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
_TO_LLA = Transformer.from_crs("EPSG:4978", "EPSG:4979", always_xy=True)


def lla_to_ecef(lla: np.ndarray) -> np.ndarray:
    """(..., 3) latitude deg, longitude deg, height m -> (..., 3) WGS84 ECEF metres."""
    lla = np.asarray(lla, dtype=np.float64)
    x, y, z = _TO_ECEF.transform(lla[..., 1], lla[..., 0], lla[..., 2])
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_lla(ecef: np.ndarray) -> np.ndarray:
    """(..., 3) WGS84 ECEF metres -> (..., 3) latitude deg, longitude deg, height m."""
    ecef = np.asarray(ecef, dtype=np.float64)
    lon, lat, alt = _TO_LLA.transform(ecef[..., 0], ecef[..., 1], ecef[..., 2])
    return np.stack(np.broadcast_arrays(lat, lon, alt), axis=-1)


def enu_rotation(lat_deg: float, lon_deg: float) -> np.ndarray:
    """3x3 matrix whose columns are the east, north and up unit vectors in ECEF."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    sl, cl, sp, cp = np.sin(lon), np.cos(lon), np.sin(lat), np.cos(lat)
    return np.array([[-sl, -sp * cl, cp * cl],
                     [cl, -sp * sl, cp * sl],
                     [0.0, cp, sp]])


class LocalFrame:
    """The east-north-up frame tangent to the ellipsoid at a geodetic origin."""

    def __init__(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        self.origin_lla = np.array([lat_deg, lon_deg, alt_m], dtype=np.float64)
        self.origin_ecef = lla_to_ecef(self.origin_lla)
        self.rotation = enu_rotation(lat_deg, lon_deg)

    def enu_to_ecef(self, enu: np.ndarray) -> np.ndarray:
        """(..., 3) ENU metres -> (..., 3) ECEF metres."""
        return self.origin_ecef + np.asarray(enu, dtype=np.float64) @ self.rotation.T

    def ecef_to_enu(self, ecef: np.ndarray) -> np.ndarray:
        """(..., 3) ECEF metres -> (..., 3) ENU metres."""
        return (np.asarray(ecef, dtype=np.float64) - self.origin_ecef) @ self.rotation

    def enu_to_lla(self, enu: np.ndarray) -> np.ndarray:
        """(..., 3) ENU metres -> (..., 3) latitude, longitude, height."""
        return ecef_to_lla(self.enu_to_ecef(enu))

    def lla_to_enu(self, lla: np.ndarray) -> np.ndarray:
        """(..., 3) latitude, longitude, height -> (..., 3) ENU metres."""
        return self.ecef_to_enu(lla_to_ecef(lla))
