"""The composition layer: programs that put the SITL, the GCS and the core together.

The only part of ``quadlink`` allowed to import ``sitl``, ``gcs``, ``studies`` or
``textual`` (the import contract in pyproject.toml, checked by ``lint-imports`` in CI).
"""
