"""Set-up layer: the configuration schema, its overrides, and building a run's objects from it."""
