"""Geodesy against reference points, closed-form WGS84 and round trips."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from acs_bridge.geodesy import LocalFrame, ecef_to_lla, enu_rotation, lla_to_ecef

A = 6378137.0
F = 1 / 298.257223563
B = A * (1 - F)
E2 = F * (2 - F)
MM = 1e-3


def closed_form_ecef(lat: float, lon: float, h: float) -> np.ndarray:
    """The textbook WGS84 geodetic -> ECEF formula, written independently of pyproj."""
    phi, lam = np.radians(lat), np.radians(lon)
    n = A / np.sqrt(1 - E2 * np.sin(phi) ** 2)
    return np.array([(n + h) * np.cos(phi) * np.cos(lam), (n + h) * np.cos(phi) * np.sin(lam),
                     (n * (1 - E2) + h) * np.sin(phi)])


def test_reference_points() -> None:
    cases = {(0, 0, 0): (A, 0, 0), (0, 90, 0): (0, A, 0), (0, 180, 0): (-A, 0, 0),
             (90, 0, 0): (0, 0, B), (-90, 0, 0): (0, 0, -B), (0, 0, 1000): (A + 1000, 0, 0)}
    for lla, ecef in cases.items():
        np.testing.assert_allclose(lla_to_ecef(np.array(lla, float)), ecef, atol=MM)


@settings(max_examples=200, deadline=None)
@given(st.floats(-89.9, 89.9), st.floats(-180, 180), st.floats(-500, 20_000))
def test_matches_closed_form_and_round_trips(lat: float, lon: float, h: float) -> None:
    ecef = lla_to_ecef(np.array([lat, lon, h]))
    np.testing.assert_allclose(ecef, closed_form_ecef(lat, lon, h), atol=MM)
    back = ecef_to_lla(ecef)
    np.testing.assert_allclose(back[:2], [lat, lon], atol=1e-9)
    np.testing.assert_allclose(back[2], h, atol=MM)


def test_enu_rotation_is_orthonormal_and_points_the_right_way() -> None:
    r = enu_rotation(40.45, 115.95)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(r), 1.0)
    frame = LocalFrame(40.45, 115.95, 500.0)
    up = frame.enu_to_lla(np.array([0.0, 0.0, 1000.0]))
    np.testing.assert_allclose(up, [40.45, 115.95, 1500.0], atol=1e-9)
    east, north = frame.enu_to_lla(np.array([[1000.0, 0, 0], [0, 1000.0, 0]]))
    assert east[1] > 115.95 and abs(east[0] - 40.45) < 1e-4
    assert north[0] > 40.45 and abs(north[1] - 115.95) < 1e-9


@settings(max_examples=100, deadline=None)
@given(st.floats(-80, 80), st.floats(-180, 180),
       st.lists(st.floats(-20_000, 20_000), min_size=3, max_size=3))
def test_enu_ecef_lla_round_trips(lat: float, lon: float, enu: list[float]) -> None:
    frame = LocalFrame(lat, lon, 100.0)
    point = np.array(enu)
    np.testing.assert_allclose(frame.ecef_to_enu(frame.enu_to_ecef(point)), point, atol=MM)
    np.testing.assert_allclose(frame.lla_to_enu(frame.enu_to_lla(point)), point, atol=MM)


def test_origin_maps_to_itself_and_batches_keep_shape() -> None:
    frame = LocalFrame(-33.9, 151.2, 40.0)
    np.testing.assert_allclose(frame.enu_to_ecef(np.zeros(3)), closed_form_ecef(-33.9, 151.2, 40),
                               atol=MM)
    batch = np.random.default_rng(0).uniform(-5000, 5000, size=(4, 3, 3))
    assert frame.enu_to_lla(batch).shape == (4, 3, 3)
