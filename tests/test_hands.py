"""Hands as World agents: the true contact force follows the force profile, the true
contact point is on the touched link, and the hand lets go."""

from __future__ import annotations

import numpy as np
import pytest

from vfsensor.errors import InputError
from vfsensor.perception.surface import RobotSurface
from vfsensor.sim.controllers import JointTracker, hold
from vfsensor.sim.hands import Hand
from vfsensor.sim.world import World

Q0 = np.array([0, np.pi / 2, -np.pi / 2, -np.pi / 4, np.pi / 2, 0, np.pi / 4])


@pytest.fixture(scope="module")
def run():
    hand = Hand(4, [-0.5414, -0.1414, 0.40], force=lambda t: 8.0 + 4.0 * (t > 0.8), start=0.4, end=1.2,
                approach=0.2, slide=[-0.02, -0.02, 0.0], label="h1")
    side = Hand(3, [-0.32, -0.1, 0.31], force=5.0, start=0.3, end=1.2, approach=0.2, label="h2")
    world = World(agents=[hand, side])
    world.reset(Q0)
    rec = world.run(1.5, JointTracker(hold(Q0)))
    return world, hand, side, rec.columns()


def test_force_follows_profile(run) -> None:
    _, hand, _, c = run
    t = c["t"]
    for lo, hi, f in ((0.6, 0.78, 8.0), (1.0, 1.18, 12.0)):
        sel = (t > lo) & (t < hi)
        force = np.column_stack([c[f"h1_{a}"][sel] for a in "xyz"])
        # the hand pushes straight down (minus the outward normal on top of link 4) with the
        # profile's force; sliding adds friction across, bounded by the friction cone (mu 0.6, pyramidal)
        along = force @ hand.direction
        assert np.median(along) == pytest.approx(f, rel=0.05)
        across = np.linalg.norm(force - along[:, None] * hand.direction, axis=1)
        assert np.all(across <= 0.6 * np.sqrt(2) * along + 0.05)  # pyramidal cone
    sel = (t > 0.7) & (t < 1.1)
    f2 = np.column_stack([c[f"h2_{a}"][sel] for a in "xyz"])
    assert np.median(np.linalg.norm(f2, axis=1)) == pytest.approx(5.0, rel=0.05)


def test_contact_point_and_link(run) -> None:
    world, _, _, c = run
    t = c["t"]
    touching = (t > 0.6) & (t < 1.15)
    assert np.all(c["h1_link"][touching] == 4) and np.all(c["h2_link"][touching] == 3)
    idle = (t < 0.15) | (t > 1.45)
    assert np.all(c["h1_contact"][idle] == 0) and np.all(np.isnan(c["h1_px"][idle]))
    q = world.q  # the arm barely moves under the tracker
    p = np.column_stack([c[f"h1_p{a}"][touching] for a in "xyz"])
    d = RobotSurface(world.robot, links=[4]).distance(q, p)
    assert np.max(np.abs(d)) < 2e-3
    # the slide moved the contact point along the surface by about 2.8 cm
    assert np.linalg.norm(p[-1] - p[0]) == pytest.approx(0.028, abs=0.006)
    h = np.column_stack([c[f"h1_h{a}"][touching] for a in "xyz"])
    np.testing.assert_allclose(np.linalg.norm(h - p, axis=1), 0.045, atol=2e-3)  # palm radius


@pytest.mark.parametrize("kw", [dict(start=1.0, end=0.5), dict(radius=-0.01), dict(direction=[0, 0, 0])])
def test_bad_hand(kw) -> None:
    args = dict(link=4, point=[0, 0, 0.5])
    args.update(kw)
    with pytest.raises(InputError):
        Hand(**args)


def test_unknown_link() -> None:
    with pytest.raises(InputError, match="valid links"):
        World(agents=[Hand(9, [0, 0, 0.5])])
