"""One seeding function for the whole project.

Every consumer of randomness (a terrain feature, a robot's lidar, the network, a tool) gets
its own named stream of the run's seed, so adding a consumer, or drawing more numbers from
one, never shifts the draws of another.
"""

from __future__ import annotations

import numpy as np

#: Seeds are unsigned 32-bit integers (as Gymnasium's ``reset(seed=...)`` and most CLIs take).
SEED_MAX = 2**32 - 1


def stream(seed: int, *names: str) -> np.random.Generator:
    """An independent ``numpy.random.Generator`` for one named consumer of a seed.

    Why: a single shared generator couples its consumers — one robot's sensor drawing more
    noise, or a robot joining the team, changes every later draw of every other consumer.
    Instead each consumer gets its own stream, named by a path such as
    ``stream(seed, "lidar", "spot1")``, derived Gymnasium-style through
    ``numpy.random.SeedSequence`` with the name's bytes as extra entropy:
    ``SeedSequence([seed, *"/".join(names).encode()])``. The same (seed, names) always
    gives the same stream, bit for bit; different names give statistically independent
    streams. (This is the terrain generators' original derivation, so worlds are unchanged.)

    Args:
        seed: The run's seed, an ``int`` in ``0 .. 2**32 - 1``. Out-of-range seeds are
            rejected rather than masked, so two different seeds never alias one stream.
        *names: The consumer's name, one or more path parts (joined with ``"/"``).

    Returns:
        A fresh Generator (PCG64) for that consumer.

    Raises:
        TypeError: ``seed`` is not an ``int`` (``bool`` included), or a name is not a ``str``.
        ValueError: ``seed`` is outside ``0 .. 2**32 - 1``, or no name is given.

    Example:
        >>> a = stream(1, "lidar", "spot1").standard_normal()
        >>> a == stream(1, "lidar", "spot1").standard_normal()
        True
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an int, not {type(seed).__name__}")
    seed = int(seed)
    if not 0 <= seed <= SEED_MAX:
        raise ValueError(f"seed must be in 0..{SEED_MAX}, got {seed}")
    if not names:
        raise ValueError("stream() needs at least one name")
    for name in names:
        if not isinstance(name, str):
            raise TypeError(f"stream names must be str, not {type(name).__name__}")
    key = [seed, *"/".join(names).encode()]
    return np.random.default_rng(np.random.SeedSequence(key))
