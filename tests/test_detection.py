"""Contact detection, isolation and classification: unit behaviour and a simulated trial."""

from __future__ import annotations

import numpy as np
import pytest

from vfsensor.detection import ContactDetector
from vfsensor.errors import InputError
from vfsensor.estimation import ContactPoint, stacked_jacobian_t
from vfsensor.experiments.detection import detection_trial
from vfsensor.model import RobotModel

pytestmark = pytest.mark.slow  # long simulations: not in the fast tier

DT = 1e-3


def feed(det: ContactDetector, rows: np.ndarray, t0: float = 0.0) -> list:
    return [det.update(t0 + k * DT, r) for k, r in enumerate(rows)]


def test_hysteresis_and_onset() -> None:
    det = ContactDetector(3, threshold=1.0, release_ratio=0.5, min_duration=0.004)
    level = np.concatenate([np.zeros(10), np.full(50, 2.0), np.full(50, 0.7), np.full(20, 0.4)])
    out = feed(det, np.column_stack([level, np.zeros_like(level), np.zeros_like(level)]))
    assert not any(d.contact for d in out[:10])
    assert not out[12].contact  # above the threshold for 3 ms only
    assert out[14].contact and out[14].onset == pytest.approx(10 * DT)  # onset at the first crossing
    assert all(d.contact for d in out[14:110])  # 0.7 is below r_t but above the release level
    assert not any(d.contact for d in out[110:])
    assert out[-1].kind == "none" and out[-1].link is None and out[-1].onset is None


def test_short_spike_is_not_a_contact() -> None:
    det = ContactDetector(2, threshold=1.0, min_duration=0.005)
    rows = np.zeros((30, 2))
    rows[10:13, 0] = 5.0  # 3 samples
    assert not any(d.contact for d in feed(det, rows))


def test_per_joint_thresholds() -> None:
    det = ContactDetector(3, threshold=np.array([1.0, 1.0, 0.1]), mode="joint", min_duration=0.0)
    assert det.update(0.0, [0.5, 0.5, 0.0]).contact is False
    d = det.update(0.001, [0.5, 0.5, 0.2])
    assert d.contact and d.link == 3
    norm = ContactDetector(3, threshold=1.0, min_duration=0.0)
    assert norm.update(0.0, [0.5, 0.5, 0.2]).contact is False  # |r| = 0.73 < 1


def test_isolation_names_the_contact_link(lwr4: RobotModel) -> None:
    state = lwr4.update([0.2, 0.6, -0.3, -1.2, 0.4, 0.8, 0.1], np.zeros(7))
    rng = np.random.default_rng(2)
    for link in range(2, 8):
        contact = ContactPoint(link, state.positions[link] + rng.uniform(-0.08, 0.08, 3))
        r = stacked_jacobian_t(state, [contact]) @ np.array([8.0, -12.0, 10.0])
        det = ContactDetector(7, threshold=1.0, min_duration=0.0, isolation_threshold=0.02)
        d = feed(det, np.tile(r, (5, 1)))[-1]
        assert d.contact and d.link == link  # joints beyond the link see nothing


def test_isolation_levels_set_after_construction_are_used_and_checked() -> None:
    det = ContactDetector(7)
    r = np.array([0.0, 0.0, 0.0, 0.3, 0.0, 0.2, 0.0])
    assert det.isolate(r) == 4  # the default 0.5 Nm: no joint significant, the relatively largest
    det.isolation_threshold = 0.1  # a scalar for every joint
    assert det.isolate(r) == 6 and det.isolate(r.tolist()) == 6
    mine = np.full(7, 0.25)
    det.isolation_threshold = mine
    assert det.isolate(r) == 4 and mine.flags.writeable  # the caller's array is not taken over
    with pytest.raises(ValueError, match="read-only"):
        det.isolation_threshold[5] = 0.01  # a level changes by assignment, so isolate follows it
    with pytest.raises(InputError, match="isolation_threshold"):
        det.isolation_threshold = [0.1, 0.2]


def test_collision_is_fast_touch_is_slow_and_collision_latches() -> None:
    t = np.arange(0, 1.2, DT)
    touch = 10.0 * np.sin(np.pi * np.clip(t / 0.5, 0, 1)) ** 2  # smooth 0.5 s ramp
    hit = np.concatenate([np.zeros(10), 20 * (1 - np.exp(-t[:-10] / 0.005))])  # a hard step
    kinds_touch = {d.kind for d in feed(ContactDetector(1), touch[:, None]) if d.contact}
    assert kinds_touch == {"intentional"}
    out = feed(ContactDetector(1), hit[:, None])
    contact = [d for d in out if d.contact]
    assert contact and all(d.kind == "collision" for d in contact[5:])
    # the high-pass residual decays within ~0.1 s; the class stays for the whole contact
    assert out[-1].contact and out[-1].kind == "collision"


def test_tare_removes_a_constant_bias() -> None:
    rng = np.random.default_rng(0)
    bias = np.array([3.0, -2.0, 0.5, 0.1])
    rest = bias + rng.normal(0, 0.05, (500, 4))
    untared = ContactDetector(4, threshold=1.0)
    assert all(d.contact for d in feed(untared, rest)[10:])  # the bias looks like a contact
    det = ContactDetector(4, threshold=1.0)
    det.tare(rest)
    np.testing.assert_allclose(det.bias, bias, atol=4 * 0.05 / np.sqrt(500))
    quiet = bias + rng.normal(0, 0.05, (500, 4))
    assert not any(d.contact for d in feed(det, quiet))
    push = quiet.copy()
    push[200:400, 2] += 2.0
    out = feed(det, push, t0=1.0)
    assert out[250].contact and out[250].link == 3 and not out[450].contact
    # the automatic isolation levels follow the tared noise
    np.testing.assert_allclose(det.isolation_threshold, np.maximum(6 * rest.std(axis=0), 0.05))


def test_bad_input() -> None:
    with pytest.raises(InputError, match="positive integer"):
        ContactDetector(0)
    with pytest.raises(InputError, match="mode"):
        ContactDetector(3, mode="max")
    with pytest.raises(InputError, match="threshold"):
        ContactDetector(3, threshold=-1.0)
    with pytest.raises(InputError, match="threshold"):
        ContactDetector(3, threshold=np.ones(2), mode="joint")
    with pytest.raises(InputError, match="one threshold"):
        ContactDetector(3, threshold=np.ones(3), mode="norm")
    with pytest.raises(InputError, match="release_ratio"):
        ContactDetector(3, release_ratio=1.5)
    with pytest.raises(InputError, match="min_duration"):
        ContactDetector(3, min_duration=float("nan"))
    det = ContactDetector(3)
    with pytest.raises(InputError, match="shape"):
        det.update(0.0, np.zeros(4))
    with pytest.raises(InputError, match="NaN"):
        det.update(0.0, [0.0, np.nan, 0.0])
    det.update(0.0, np.zeros(3))
    with pytest.raises(InputError, match="increase"):
        det.update(0.0, np.zeros(3))
    with pytest.raises(InputError, match="tare"):
        det.tare(np.zeros((10, 2)))
    with pytest.raises(InputError, match="NaN"):
        det.tare(np.full((10, 3), np.nan))


@pytest.fixture(scope="module")
def trial() -> dict:
    """20 touches and 5 collisions at random times, realistic sensors and model error."""
    return detection_trial(seed=0, touches=20, collisions=5, noise="realistic")


def test_simulated_touches_and_collisions(trial: dict) -> None:
    print("\ndetection trial:", trial)
    assert trial["events"] == 25
    assert trial["missed_detectable"] == 0  # every event the joints can feel is found
    assert trial["missed"] <= 2  # a push nearly through the joint axes is absorbed by the structure
    assert trial["false_alarms"] == 0
    assert trial["classification_accuracy"] >= 0.9
    assert trial["touches_as_collision"] == 0
    assert trial["collisions_as_touch"] <= 1
    assert trial["isolation_lower_bound"] == 1.0  # never a link beyond the true one
    assert trial["isolation_exact"] >= 0.8
    assert trial["delay_collision_ms"][0] < 15.0
    assert trial["delay_touch_ms"][0] < 40.0
