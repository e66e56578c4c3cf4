"""The bundled scenario files (``*.toml``), installed as the package ``encomp._scenarios``
(see ``pyproject.toml``); read them through :func:`encomp.sim.load_scenario`."""
