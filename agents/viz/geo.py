"""The scenario's local east-north-up frame and its exact relation to WGS84 ECEF.

The 3D view draws the engine's own physics frame: ENU metres tangent to the ellipsoid at the
scenario origin. A point ``enu`` of that frame is at ``ecef = origin_ecef + R @ enu`` (R's
columns: the east, north and up unit vectors at the origin, expressed in ECEF); latitude,
longitude and ellipsoidal height come from ECEF through PROJ (EPSG:4978 <-> EPSG:4979), with
one :class:`pyproj.Transformer` used in both directions. This module computes only what the
visualiser needs to place things it draws itself (the area outline, the ground grid); every
entity position it logs is taken from the frames unchanged.
"""

from __future__ import annotations

import numpy as np
from pyproj import Transformer
from pyproj.enums import TransformDirection

_GEODETIC_TO_ECEF = Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)


def lla_to_ecef(lla: np.ndarray) -> np.ndarray:
    """(..., 3) latitude deg, longitude deg, ellipsoidal height m -> (..., 3) ECEF metres."""
    lla = np.asarray(lla, dtype=np.float64)
    x, y, z = _GEODETIC_TO_ECEF.transform(lla[..., 1], lla[..., 0], lla[..., 2])
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_lla(ecef: np.ndarray) -> np.ndarray:
    """(..., 3) ECEF metres -> (..., 3) latitude deg, longitude deg, ellipsoidal height m."""
    ecef = np.asarray(ecef, dtype=np.float64)
    lon, lat, h = _GEODETIC_TO_ECEF.transform(ecef[..., 0], ecef[..., 1], ecef[..., 2],
                                              direction=TransformDirection.INVERSE)
    return np.stack(np.broadcast_arrays(lat, lon, h), axis=-1)


class EnuFrame:
    """East-north-up frame at a geodetic origin."""

    def __init__(self, lat_deg: float, lon_deg: float, height_m: float) -> None:
        self.origin_lla = np.array([lat_deg, lon_deg, height_m], dtype=np.float64)
        self.origin_ecef = lla_to_ecef(self.origin_lla)
        lat, lon = np.radians(lat_deg), np.radians(lon_deg)
        east = np.array([-np.sin(lon), np.cos(lon), 0.0])
        north = np.array([-np.sin(lat) * np.cos(lon), -np.sin(lat) * np.sin(lon), np.cos(lat)])
        up = np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
        self.rotation = np.column_stack([east, north, up])
        """3x3: columns are the east, north, up unit vectors in ECEF."""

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
