"""The random inputs of blocks: how the RandomSources that feed them are named and seeded.

Every RandomSource of a diagram is seeded from the scenario's ``random_seed`` mixed with its
full path name (:func:`source_seed`): adding a random block elsewhere does not change another
source's numbers, and an offline replay of a part reproduces them by giving a source its path
in the closed loop. A source's name must therefore not depend on what else a builder holds:
:func:`name_random_sources` names each after the block input it feeds.
"""

import zlib
from typing import Optional

from pydrake.systems.primitives import RandomSource

__all__ = ["source_seed", "name_random_sources"]


def source_seed(seed: int, source, path: Optional[str] = None) -> int:
    """The seed of one random source: ``seed`` mixed with the source's full path name in the
    closed loop (``path``, default its own), so that adding a random block elsewhere does not
    change this source's numbers, and an offline replay of a part can reproduce them."""
    name = (source.GetSystemPathname() if path is None else path).encode()
    return (int(seed) * 1_000_003 + zlib.crc32(name)) % (2 ** 32)


def name_random_sources(builder, block, prefix: str) -> list:
    """Name each RandomSource that feeds an input of ``block`` (a system of ``builder``, found
    by its name) ``<prefix>_<input port>_source``; returns [(source, input port name)]. The
    sources' seeds mix in their path names (:func:`source_seed`), so a name must not depend on
    which other sources the builder holds, nor on the address Drake names a source by."""
    named = []
    for (system, index), (source, _) in builder.connection_map().items():
        if system.get_name() == block.get_name() and isinstance(source, RandomSource):
            port = system.get_input_port(index).get_name()
            source.set_name(f"{prefix}_{port}_source")
            named.append((source, port))
    return named
