"""Fast draws that consume numpy's legacy `RandomState` stream exactly as its own methods do.

Bit-exact reproduction of demo2program needs numpy's MT19937 stream consumed in the original order,
but `RandomState.choice` and scalar `randint` cost microseconds each. These helpers give the same
numbers (checked against numpy itself in tests/test_numpy_draws.py):

* `random_sample` = two 32-bit words a, b: ((a >> 5) * 2**26 + (b >> 6)) / 2**53;
* `randint(0, n)` for n <= 2**32 = masked rejection on single 32-bit words;
* `choice(n, p=p)` = one `random_sample` looked up in `cumsum(p) / cumsum(p)[-1]` (side='right').
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence

import numpy as np

_TWO_26 = 67108864.0
_TWO_53 = 9007199254740992.0
_CHUNK = 1 << 20


def choice_cdf(probabilities: Sequence[float]) -> list[float]:
    """The cumulative table `RandomState.choice` builds from `p`."""
    cdf = np.asarray(probabilities, dtype=np.float64).cumsum()
    cdf /= cdf[-1]
    return cdf.tolist()


class WordStream:
    """The 32-bit words of a `RandomState`, read ahead in chunks and handed out one by one.

    Only valid when nothing else draws from the same `RandomState` while the stream is in use.
    """

    def __init__(self, rng: np.random.RandomState, chunk: int = _CHUNK) -> None:
        self.rng = rng
        self.chunk = chunk
        self.words = np.zeros(0, dtype=np.uint32)
        self.view = memoryview(self.words)
        self.pos = 0

    def reserve(self, count: int) -> None:
        """Make sure `count` words are buffered from `pos` on."""
        if self.pos + count <= len(self.words):
            return
        fresh = self.rng.randint(0, 2**32, size=max(self.chunk, count), dtype=np.uint32)
        self.words = np.concatenate([self.words[self.pos :], fresh])
        self.view = memoryview(self.words)
        self.pos = 0

    def word(self) -> int:
        self.reserve(1)
        value = self.view[self.pos]
        self.pos += 1
        return value

    def random_sample(self) -> float:
        self.reserve(2)
        a, b = self.view[self.pos], self.view[self.pos + 1]
        self.pos += 2
        return ((a >> 5) * _TWO_26 + (b >> 6)) / _TWO_53

    def randint(self, high: int) -> int:
        """`RandomState.randint(0, high)` for 1 <= high <= 2**32."""
        span = high - 1
        if span == 0:
            return 0
        mask = (1 << span.bit_length()) - 1
        while True:
            value = self.word() & mask
            if value <= span:
                return value

    def choice(self, cdf: list[float]) -> int:
        """`RandomState.choice(len(cdf), p=...)` given `choice_cdf(p)`."""
        return bisect.bisect_right(cdf, self.random_sample())

    # -- checkpointing -------------------------------------------------------------------------------

    def get_state(self) -> dict:
        """Everything needed to continue the stream later: the RNG state and the unread words."""
        name, key, pos, has_gauss, gauss = self.rng.get_state()
        return {
            "key": np.asarray(key, dtype=np.uint32),
            "mt_pos": int(pos),
            "has_gauss": int(has_gauss),
            "gauss": float(gauss),
            "pending": np.array(self.words[self.pos :], dtype=np.uint32),
        }

    def set_state(self, state: dict) -> None:
        self.rng.set_state(
            ("MT19937", state["key"], state["mt_pos"], state["has_gauss"], state["gauss"])
        )
        self.words = np.array(state["pending"], dtype=np.uint32)
        self.view = memoryview(self.words)
        self.pos = 0
