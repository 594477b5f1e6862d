"""Our fast draws must consume numpy's RandomState exactly as its own methods do."""

import numpy as np
import pytest

from plans_py.data.karel_states import sample_state
from plans_py.data.numpy_draws import WordStream, choice_cdf
from plans_py.envs.karel import KarelState


@pytest.mark.parametrize("seed", [0, 123, 2**31 - 1])
def test_random_sample_randint_and_choice_match_numpy(seed):
    reference = np.random.RandomState(seed)
    ours = WordStream(np.random.RandomState(seed), chunk=7)  # tiny chunks exercise refills
    probs = [0.10, 0.02, 0.70, 0.16, 0.01, 0.01]
    cdf = choice_cdf(probs)
    for i in range(3000):
        kind = i % 4
        if kind == 0:
            assert ours.random_sample() == reference.random_sample()
        elif kind == 1:
            assert ours.randint(20) == reference.randint(0, 20)
        elif kind == 2:
            assert ours.choice(cdf) == reference.choice(range(len(probs)), p=probs)
        else:
            assert ours.randint(8) == reference.randint(0, 8)


def reference_state(rng: np.random.RandomState, h=8, w=8, wall_prob=0.1) -> KarelState:
    """generate_single_state written plainly with numpy's own calls (demo2program's `karel_env/generator.py`)."""
    wall = rng.rand(h, w) > 1 - wall_prob
    wall[0, :] = wall[h - 1, :] = wall[:, 0] = wall[:, w - 1] = True
    while True:
        y, x = rng.randint(0, h), rng.randint(0, w)
        if not wall[y, x]:
            facing = rng.randint(0, 4)
            break
    marker = (rng.rand(h, w) > 0.9) & ~wall
    return KarelState(h, w, tuple(wall.ravel().tolist()), tuple(marker.ravel().astype(int).tolist()), y, x, facing)


def test_state_sampler_matches_a_plain_numpy_implementation():
    reference = np.random.RandomState(123)
    ours = WordStream(np.random.RandomState(123), chunk=1000)
    for _ in range(3000):
        assert sample_state(ours) == reference_state(reference)


def test_stream_state_can_be_saved_and_restored():
    stream = WordStream(np.random.RandomState(5), chunk=64)
    for _ in range(100):
        stream.random_sample()
    saved = stream.get_state()
    expected = [stream.randint(20) for _ in range(500)]
    restored = WordStream(np.random.RandomState(0), chunk=64)
    restored.set_state(saved)
    assert [restored.randint(20) for _ in range(500)] == expected
