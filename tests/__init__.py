"""The test suite, a package: its helpers (``tests.simulation``, ``tests.shell``,
``tests.judge``, ``tests.optional``, ``tests.recordings``, ``tests.reference_cases``)
are imported by name, and the scripts as ``tools.NAME``.

Layout: ``core/`` one file per module of ``lifefish_addon/core``; ``cli/`` the command
line and the add-on's other numpy modules; ``tools/`` the scripts of ``tools/`` and
``benchmarks/``; ``validation/`` the checks against the paper and the recordings (all
marked slow); ``blender/`` the Blender suite (its own conftest and imports). The house
rules (docs, structure, references) sit at this level.
"""
