"""Code generation: a backend-neutral ``Program`` and one backend per target."""
