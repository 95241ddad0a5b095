"""The spline's edge influence (gait_fusion.live.settling) against refits on more data.

* exact: data after a window's last observation change its states by the kernel
  (M^-1)_.L (M^-1)_LL^-1 times the change of the last two knots' states (the
  derivation in the module docstring), to rounding;
* bound: on a walker of the family the actual change of position, velocity and acceleration,
  window against the fit over all the data, stays within K_SIGMA times the spread;
* release: the live events released with it equal the batch's (FC, FO within the
  stated 2 ms, anchors within 1 mm) and come earlier than with the fixed
  ``event_lag_max`` alone, on the same observations.
"""
import numpy as np
import pytest
from live_support import LiveOutput, assert_placed_as_released, assert_same_events  # noqa: E402

from gait_fusion.core.association import AssociationConfig, associate
from gait_fusion.core.combination import LEFT, combine
from gait_fusion.core.spline import STATE, SplineSmoother
from gait_fusion.live.settling import K_SIGMA, edge_kernel, edge_spread
from gait_fusion.live.sliding_window import LiveFusion, WindowConfig
from gait_fusion.offline.pipeline import FusionConfig, fuse, gait_from_trajectories
from gait_fusion.testing.family_observations import family_observations, identity_poses
from lidar_driver.sim.gait_family import Route, family_walker

ROUTE = Route((0.0, 0.0), 0.0, 6.0)


def left_leg(member: str = "sharp", speed: str = "normal", sensors: int = 3):
    walker = family_walker(member, ROUTE, speed, seed=2)
    obs = family_observations(walker, sensors=sensors, seed=2)
    kept, _ = associate(combine(obs, identity_poses(sensors)), AssociationConfig())
    return kept.of_side(LEFT)


def test_later_data_change_the_states_by_the_kernel():
    leg = left_leg()
    sm = SplineSmoother()
    end = leg.t[0] + 3.0
    win = leg.t <= end
    more = leg.t <= end + 1.0
    knots, y, s = edge_kernel(sm, leg.t[win], leg.centre[win], leg.covariance[win])
    short = sm.fit(leg.t[win], leg.centre[win], leg.covariance[win])
    long = sm.fit(leg.t[more], leg.centre[more], leg.covariance[more])
    n = len(knots)
    assert np.allclose(long.knots[:n], knots)
    change = (long.states[:n] - short.states).reshape(-1)
    predicted = y @ np.linalg.solve(s, change[-s.shape[0]:])
    scale = np.abs(change).reshape(n, STATE, 2).max(axis=(0, 2))   # per derivative
    err = np.abs(predicted - change).reshape(n, STATE, 2).max(axis=(0, 2))
    assert np.all(err <= 1e-6 * scale), (err, scale)
    assert np.abs(change[:8]).max() < 1e-3 * np.abs(change[-8:]).max()   # and it decays


@pytest.mark.parametrize("sensors", [3, 1])
def test_actual_change_within_k_sigma_of_the_spread(sensors):
    leg = left_leg("asymmetric", "normal", sensors)
    sm = SplineSmoother()
    full = sm.fit(leg.t, leg.centre, leg.covariance)
    worst, checked = 0.0, 0
    for end in np.arange(leg.t[0] + 3.0, leg.t[-1] - 1.0, 0.1):
        m = (leg.t >= end - 3.0) & (leg.t <= end)
        w = sm.fit(leg.t[m], leg.centre[m], leg.covariance[m])
        tau = end - np.arange(0.04, 0.6, 0.02)
        sd = edge_spread(sm, leg.t[m], leg.centre[m], leg.covariance[m], tau, (0, 1, 2))
        for i, der in enumerate((0, 1, 2)):
            d = np.linalg.norm(w.evaluate(tau, der) - full.evaluate(tau, der), axis=1)
            worst = max(worst, float(np.max(d / sd[i])))
            checked += len(tau)
    assert checked > 500 and worst <= K_SIGMA, worst


def run_live(obs, cfg):
    live = LiveFusion(cfg)
    live.set_poses(identity_poses())
    out, latency, message = LiveOutput(), [], []
    for o in obs:
        live.add(o)
        if live.due():
            u = live.update()
            out.take(u)
            latency += [(c.t, u.newest - c.t) for c in u.contacts]
            message += [(c.t, u.newest - c.t) for c in u.placed]
    u = live.update(final=True)
    out.take(u)
    out.steps += live.flush()
    latency += [(c.t, u.newest - c.t) for c in u.contacts]
    message += [(c.t, u.newest - c.t) for c in u.placed]
    return out, np.array([lat for _, lat in sorted(latency)]), np.array([lat for _, lat in sorted(message)])


@pytest.mark.parametrize("member,speed", [("sharp", "normal"), ("double", "normal")])
def test_contacts_released_once_final_equal_batch_and_come_earlier(member, speed):
    obs = family_observations(family_walker(member, ROUTE, speed, seed=2), seed=2)
    out, latency, message = run_live(obs, WindowConfig(event_lag=0.1))   # released by the kernel bound
    fixed, fixed_latency, _ = run_live(obs, WindowConfig(event_lag=0.35))   # released at event_lag_max only
    _, _, trajectories = fuse(combine(obs, identity_poses()), FusionConfig())
    contacts, steps, _ = gait_from_trajectories(trajectories, FusionConfig().steps)
    assert len(contacts) >= 8
    assert_same_events(out.contacts, contacts, out.steps, steps)
    assert_same_events(fixed.contacts, contacts, fixed.steps, steps)
    assert len(latency) == len(fixed_latency) and np.mean(latency) < np.mean(fixed_latency) - 0.05
    # the /gait/steps message goes out once time and place are final: never after the release
    assert_placed_as_released(out, contacts)
    assert len(message) == len(latency) and np.all(message <= latency + 1e-9)
    print(f"\n{member} {speed}: contact latency (newest observation - contact) to its message "
          f"{np.mean(message):.2f} s mean, {np.max(message):.2f} s max; final events {np.mean(latency):.2f} s mean, "
          f"{np.max(latency):.2f} s max; released at event_lag_max only: {np.mean(fixed_latency):.2f} s, "
          f"{np.max(fixed_latency):.2f} s ({len(latency)} contacts)")
