"""ringbox: a local shearing-box N-body simulator of dense self-gravitating planetary rings."""

__version__ = "0.1.0"

__all__ = ["ConfigError", "RingConfig", "RingboxWarning", "RunInterrupted", "RunawayError",
           "Simulation", "open_run", "__version__"]

# Imported on first use, so that ``import ringbox`` (and ``ringbox --help``) stays light: the
# simulation pulls in numba and h5py.
_LAZY = {"RingConfig": "core.config", "Simulation": "core.simulation", "open_run": "core.runfile",
         "ConfigError": "core.config", "RingboxWarning": "core.config",
         "RunInterrupted": "core.signals", "RunawayError": "core.runaway"}


def __getattr__(name):
    if name in _LAZY:
        from importlib import import_module

        value = getattr(import_module(f"{__name__}.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), *_LAZY})
