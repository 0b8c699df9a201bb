"""ringbox: a local shearing-box N-body simulator of dense self-gravitating planetary rings.

In a notebook::

    import ringbox

    cfg = ringbox.RingConfig(n=500, tau=0.4, epsilon=0.5, rh_ratio=0.82, integrator="sei")
    run = ringbox.Simulation(cfg).run(orbits=2, output="run.h5", progress=True)  # a Run
    df = run.timeseries.to_dataframe()     # pandas, index t (1/Omega), units in df.attrs
    ds = run.timeseries.to_xarray()        # xarray, coordinate t, units on every variable
    summary = ringbox.summarize("run.h5")  # ringbox analyze's numbers (paper.summary)
    seen = ringbox.observe_run("run.h5")   # ringbox observe's occultations (paper.observe)
    ringbox.units.T_ORBIT                  # Hill units and derived quantities (core.units)
    ringbox.sweep.sweep(tasks)             # many runs on Dask (the tools.sweep module)

``progress=True`` on ``Simulation.run`` draws a progress bar. Every name is imported on first
use, so ``import ringbox`` stays light (no numba, h5py, pandas or xarray until needed).
"""

__version__ = "0.1.0"

__all__ = ["ConfigError", "RingConfig", "RingboxWarning", "Run", "RunInterrupted",
           "RunawayError", "Simulation", "observe_run", "open_run", "summarize", "sweep",
           "units", "__version__"]

# Imported on first use, so that ``import ringbox`` (and ``ringbox --help``) stays light: the
# simulation pulls in numba and h5py. Name -> the module that defines it.
_LAZY = {"RingConfig": "core.config", "Simulation": "core.simulation", "open_run": "core.runfile",
         "Run": "core.runfile", "ConfigError": "core.config", "RingboxWarning": "core.config",
         "RunInterrupted": "core.signals", "RunawayError": "core.runaway",
         "summarize": "paper.summary", "observe_run": "paper.observe"}
# Name -> a module exported whole. ``sweep`` is the module, not its function of that name, so
# that its Task, run_task and status come with it: ``ringbox.sweep.sweep(tasks)``.
_MODULES = {"units": "core.units", "sweep": "tools.sweep"}


def __getattr__(name):
    if name in _LAZY or name in _MODULES:
        from importlib import import_module

        if name in _MODULES:
            value = import_module(f"{__name__}.{_MODULES[name]}")
        else:
            value = getattr(import_module(f"{__name__}.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), *_LAZY, *_MODULES})
