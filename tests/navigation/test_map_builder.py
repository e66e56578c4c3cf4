"""MapBuilder: the Navigator's maps from observations; the same maps for data collection."""
import numpy as np
import pytest

from encomp.navigation import MapBuilder, MapConfig, mission_window_m, registered_cloud
from encomp.sim import Simulator, load_scenario
from encomp.types import MissionContext, Observation


@pytest.fixture(scope="module")
def urban():
    return load_scenario("urban")


def test_window_holds_start_and_goal_with_margin():
    assert mission_window_m((0.0, 0.0), (30.0, 40.0)) == 100.0  # at least 100 m
    assert mission_window_m((0.0, 0.0), (120.0, 0.0)) == 144.0
    assert mission_window_m((0.0, 0.0), (120.0, 0.0), size_m=60.0) == 60.0


@pytest.mark.parametrize("geofence", [True, False])
def test_cells_outside_the_mission_area_are_not_traversable(urban, geofence):
    sim = Simulator(urban, seed=0)
    mb = MapBuilder(MapConfig(geofence=geofence))
    mb.reset(MissionContext.from_scenario(urban, sim.config.dt_s, 0))
    mb.add_scan(sim.scan(), sim.pose)
    m = mb.maps()
    X, Y = m.grid.cell_centers()
    x0, y0, x1, y1 = urban.bounds_m
    out = (X < x0) | (X > x1) | (Y < y0) | (Y > y1)
    assert out.any() and (~out).any()
    t = m["traversable"]
    if geofence:
        assert np.all(t[out] == 0.0)
    else:
        assert np.isnan(t[out]).any()  # nothing seen out there: unknown


def test_scans_are_fused_every_perceive_every_periods_by_time(urban):
    sim = Simulator(urban, seed=0)
    mb = MapBuilder(MapConfig(perceive_every=2))
    mb.reset(MissionContext.from_scenario(urban, 0.1, 0))
    st = sim.last
    fused = []
    for k in range(6):
        obs = Observation(round(0.1 * k, 10), st.odom, st.gps, sim.scan(), st.detections_xy)
        fused.append(mb.observe(obs, sim.pose))
    assert fused == [True, False, True, False, True, False] and mb.fused.n_scans == 3
    assert not mb.observe(Observation(0.9, st.odom, st.gps, None, st.detections_xy), sim.pose)  # no scan


def test_planning_maps_carry_belief_tau_phi_and_price_unseen_cells(urban):
    sim = Simulator(urban, seed=0)
    mb = MapBuilder()
    mb.reset(MissionContext.from_scenario(urban, 0.1, 0))
    mb.add_scan(sim.scan(), sim.pose)
    maps, res = mb.planning_maps(0.0, sim.pose, cover_weight=0.135)
    for k in ("belief", "tau", "phi", "phi_atave", "cover_attraction"):
        assert k in maps
    assert np.all(np.isfinite(maps["phi"])) and np.isnan(maps["height"]).any()  # unseen cells are priced
    unseen = np.isnan(maps["height"])
    assert np.all(maps["phi"][unseen] >= 0.2)  # never cheaper than the floor
    assert res.phi.shape == maps.grid.shape


def test_registered_cloud_places_sensor_points_at_the_pose(urban):
    sim = Simulator(urban, seed=0)
    scan = sim.scan()
    pw = registered_cloud(scan, sim.pose)
    assert pw.dtype == np.float32 and pw.shape == scan.points_sensor.shape
    np.testing.assert_allclose(pw, scan.points_world, atol=1e-3)  # the simulator's own registration
