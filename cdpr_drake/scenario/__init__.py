"""Scenarios: what one simulation is, as a dataclass loaded from YAML in layers.

:mod:`.scenario` holds the :class:`Scenario` dataclass with every config type it holds (the
blocks' configs come from the registry at load time), loading from files, shipped names and
``--set`` overrides, and the checks run at load. :mod:`.layering` merges YAML documents,
:mod:`.plugins` imports a user's block files and :mod:`.pose_check` checks that the desired poses
can be held. Imports the systems (for their configs) and the model only.
"""
