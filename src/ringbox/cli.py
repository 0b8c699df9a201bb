"""The ``ringbox`` command (docs/design.md section 3): run, resume, pack, analyze, observe, plot,
bench, reproduce, sweep.

Every error a user can cause (a bad parameter, a missing or malformed file, an output that
exists) ends the program with status 2 and one line on stderr, ``ringbox: error: ...``, before
anything is written. Output paths are all checked before any work (core/outputs.py: a real
attempt to create each file), and a run file being written by another process is refused (its
lock, core/filelock.py). A run file that cannot be written once the run is under way (a full
disk, an I/O error) ends it with one line and status 74 (``STORAGE_EXIT_STATUS``, sysexits'
EX_IOERR): the file is left whole at its last checkpoint, the commit's temporary removed, and
``ringbox resume`` continues it, bit for bit, once there is room. SIGINT, SIGTERM or SIGHUP
during a run stop it after the step under way (seconds at N 1e5), with a checkpoint of that
step committed: one line naming the signal, the time and the resume command, status 128 + the
signal (130, 143, 129; core/signals.py). A run whose state runs away (overlaps past half a
diameter, or non-finite) stops with the last good state committed: one line naming the depth,
the step and what to lower, status 3 (``RUNAWAY_EXIT_STATUS``, docs/validation/runaway.md).
Heavy modules (numba, h5py, matplotlib) are imported only by the commands that need them, so
``--help`` and ``--version`` are quick.
"""

from __future__ import annotations

import contextlib
import math
import shutil
import sys
import time
import warnings
from dataclasses import fields
from pathlib import Path

import click

from . import __version__, plots
from .core.config import (
    GRAVITY_CHOICES,
    GRAVITY_PRECISION_CHOICES,
    INTEGRATOR_CHOICES,
    RESTITUTION_CHOICES,
    SIZE_CHOICES,
)
from .core.runaway import RunawayError
from .core.units import T_ORBIT
from .paper.experiments import TREE_FASTER_N

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

# The run of ``ringbox run`` with no arguments: Daisaka & Ida (1999), Table 3, first row
# (tau ~ 1.2, epsilon = 0.4, r_h / 2 r_p = 0.675, a 60 x 60 r_h box), whose wakes form within
# the first orbit, by the fastest validated method: SEI at its default step (t_K / 1000) with
# float32 direct gravity (docs/validation/accuracy.md, this row over 4 seeds: float32 - float64
# +0.05 +- 0.31 in vx_rms, SEI and Hermite alike). 4 orbits take 14 s warm, 36 s with numba's
# first compilation, on the 2-core development machine beside one busy process; snapshots
# 1/8 orbit apart give analyze its ellipse and plot its tracks. The paper's Hermite is one
# flag away (--integrator hermite).
DEFAULT_RUN = {"n": 2460, "lx": 60.0, "ly": 60.0, "epsilon": 0.4, "rh_ratio": 0.675,
               "integrator": "sei", "gravity": "direct", "gravity_precision": "float32",
               "orbits": 4.0, "snapshot_every": 0.125}
# float32 pair arithmetic exists only for SEI with direct gravity: a --integrator or --gravity
# that leaves that pair drops the default run's float32 (--integrator hermite: the paper's
# method, float64) unless --gravity-precision is given too.
FLOAT32_METHOD = {"integrator": "sei", "gravity": "direct"}
# Giving any of these (or a config file) replaces DEFAULT_RUN by RingConfig's own defaults.
# analyze and plot report in Hill units, or in SI for a ring given in SI (its config's scale)
UNIT_SYSTEMS = ("hill", "si")
PHYSICS_KEYS = ("tau", "n", "lx", "ly", "epsilon", "rh_ratio", "size_distribution",
                "size_ratio", "size_index", "physical")


class RingboxError(click.ClickException):
    """A user error: reported as one line on stderr, exit status 2."""

    exit_code = 2


@contextlib.contextmanager
def _warnings_as_lines():
    """RingboxWarnings (a config outside the sensible range) as one line each on stderr,
    ``ringbox: warning: ...``, each text once per command; other warnings as Python shows them."""
    from .core.config import RingboxWarning

    with warnings.catch_warnings():
        warnings.simplefilter("always", RingboxWarning)  # the dedup is ours: per command
        show = warnings.showwarning
        shown = set()

        def one_line(message, category, filename, lineno, file=None, line=None):
            if not issubclass(category, RingboxWarning):
                show(message, category, filename, lineno, file, line)
            elif str(message) not in shown:
                shown.add(str(message))
                click.echo(f"ringbox: warning: {message}", err=True)

        warnings.showwarning = one_line
        yield


class _Group(click.Group):
    """Reports every click and ringbox error as ``ringbox: error: ...`` (status 2)."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            with _warnings_as_lines():
                return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            with _warnings_as_lines():
                rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.exceptions.Abort:
            click.echo("ringbox: interrupted.", err=True)
            sys.exit(130)
        except click.ClickException as e:
            message = e.format_message().strip()
            ctx = getattr(e, "ctx", None)
            if isinstance(e, click.UsageError) and ctx is not None:
                message = f"{message.rstrip('.')} (see '{ctx.command_path} --help')."
            click.echo(f"ringbox: error: {message}", err=True)
            sys.exit(e.exit_code)
        sys.exit(rv if isinstance(rv, int) else 0)


@click.group("ringbox", cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="ringbox")
def cli():
    """ringbox: a local shearing-box N-body simulator of dense planetary rings.

    Times you type are in orbits; run files are HDF5 (their layout: docs/guide/run-file.md).
    """


# numba's OpenMP threads busy-wait between parallel loops by default. Where another process
# holds a core, a spinning thread takes the time of the thread it waits for: on the 2-core
# development machine beside one busy process the default run took 143 s, against 14 s with
# the waiting threads asleep (at a load of 8-9: 211 s against 35 s), the same run bit for bit.
# The user's own setting wins.
OMP_WAIT_POLICY = "PASSIVE"


def main(argv=None):
    """Entry point of the ``ringbox`` script and of ``python -m ringbox``."""
    import os

    # before any command starts the OpenMP runtime, which reads it once
    os.environ.setdefault("OMP_WAIT_POLICY", OMP_WAIT_POLICY)
    cli.main(args=argv, prog_name="ringbox")


# --- helpers --------------------------------------------------------------------------------


def _config_keys() -> list[str]:
    from .core.config import RingConfig

    return [f.name for f in fields(RingConfig) if f.init]


def _read_toml(path: Path) -> dict:
    from .core.config import ConfigError, read_config_text

    try:
        # a regular file of at most MAX_CONFIG_BYTES, checked before reading (/dev/zero, a pipe)
        text = read_config_text(path)
    except ConfigError as e:
        raise RingboxError(str(e)) from None
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise RingboxError(f"The config file '{path}' is not valid TOML: {e}.") from None
    except RecursionError:  # arrays nested a thousand deep
        raise RingboxError(f"The config file '{path}' is not valid TOML: it nests too "
                           "deeply.") from None
    from .core.config import PHYSICAL_TABLE

    valid = [*_config_keys(), PHYSICAL_TABLE]
    unknown = [k for k in d if k not in valid]
    if unknown:
        s = "s" if len(unknown) > 1 else ""
        raise RingboxError(
            f"Unknown key{s} {', '.join(repr(k) for k in unknown)} in the config file '{path}'; "
            f"valid keys are {', '.join(valid)}."
        )
    return d


def _uses_default_run(config_file: Path | None, flags: dict) -> bool:
    return config_file is None and not any(flags.get(k) is not None for k in PHYSICS_KEYS)


def _run_inputs(config_file: Path | None, flags: dict) -> dict:
    """RingConfig inputs: DEFAULT_RUN or nothing, then the TOML's keys, then the flags given
    (a method flag that leaves SEI with direct gravity drops DEFAULT_RUN's float32:
    FLOAT32_METHOD); --physical KEY=VALUE entries go over the TOML's [physical] table
    (expanded to Hill units by config.expand_physical, which run_cmd calls)."""
    physical = _physical_flags(flags.pop("physical", None) or ())
    flags["physical"] = physical or None
    given = {k: v for k, v in flags.items() if v is not None and k != "physical"}
    default = _uses_default_run(config_file, flags)
    inputs = dict(DEFAULT_RUN) if default else {}
    if config_file is not None:
        inputs.update(_read_toml(config_file))
    inputs.update(given)
    if (default and "gravity_precision" not in given
            and any(inputs[k] != v for k, v in FLOAT32_METHOD.items())):
        del inputs["gravity_precision"]
    if physical:
        table = inputs.get("physical", {})
        if not isinstance(table, dict):
            raise RingboxError("The config file's 'physical' key must be a table of SI values.")
        inputs["physical"] = {**table, **physical}
    return inputs


def _physical_flags(entries) -> dict:
    """--physical KEY=VALUE entries as a dict, each VALUE read as a TOML value (a number, true,
    "text"), or as text when it is none (planet=saturn)."""
    out = {}
    for entry in entries:
        key, sep, text = entry.partition("=")
        key = key.strip()
        if not sep or not key:
            raise RingboxError(f"--physical takes KEY=VALUE (a key of the [physical] table), "
                               f"got {entry!r}.")
        try:
            out[key] = tomllib.loads(f"v = {text.strip()}")["v"]
        except (tomllib.TOMLDecodeError, RecursionError):
            out[key] = text.strip()
    return out


def _png_path(run_path: Path) -> Path:
    return run_path.with_suffix(".png")


# The config keys that run, resume, analyze and plot read from a run file, all numbers.
_RUN_KEYS = ("n", "tau", "epsilon", "rh_ratio", "lx", "ly")


def _open(path: Path):
    """The run file at path, or a RingboxError that says why it cannot be read."""
    from .core.config import ConfigError
    from .core.runfile import open_run

    try:
        if not path.exists():
            raise RingboxError(f"The run file '{path}' does not exist.")
        if path.is_dir():
            raise RingboxError(f"'{path}' is a directory, not a run file.")
    except OSError as e:  # a name too long to look up, say
        raise RingboxError(f"Cannot read the run file '{path}': {e.strerror or e}.") from None
    try:
        run = open_run(path)
    except ConfigError as e:  # runfile.RunFileError: not HDF5, truncated, damaged
        raise RingboxError(str(e)) from None
    except (OSError, KeyError, ValueError, TypeError) as e:
        raise RingboxError(f"Cannot read '{path}' as a ringbox run file ({e}).") from None
    bad = [k for k in _RUN_KEYS if not _is_number(run.config.get(k))]
    if bad:
        raise RingboxError(f"The config of '{path}' lacks numeric {', '.join(bad)}; it is not a "
                           "ringbox run file, or it is damaged.")
    return run


def _is_number(value) -> bool:
    return (isinstance(value, int | float) and not isinstance(value, bool)
            and math.isfinite(value))


def _check_output(path: Path, what: str, *, force: bool = True) -> None:
    """RingboxError unless a file can be written at path (core/outputs.py); before any work."""
    from .core.config import ConfigError
    from .core.outputs import check_writable

    try:
        check_writable(path, what, overwrite=force)
    except FileExistsError as e:
        raise RingboxError(f"{e}; give --force to overwrite it, or another --output.") from None
    except ConfigError as e:
        raise RingboxError(str(e)) from None


def _check_figure_output(path: Path, what: str, kinds=None) -> None:
    """RingboxError unless matplotlib can write path's format (or one of ``kinds``, suffixes
    with their dot) and the file can be written; before any work."""
    formats = kinds if kinds is not None else plots.figure_formats()
    if path.suffix.lower() not in formats:
        suffix = f"'{path.suffix}'" if path.suffix else "no extension"
        raise RingboxError(f"The {what} '{path}' has {suffix}, a format ringbox cannot write "
                           f"there; end it in one of {', '.join(sorted(formats))}.")
    _check_output(path, what)


def _summary(run, wall: float) -> str:
    import numpy as np

    cfg = run.config
    ts = run.timeseries
    t_end = run.snapshot_times[-1] if run.n_snapshots else 0.0
    text = (f"N = {cfg['n']}, tau = {cfg['tau']:.4g}, t = {t_end / T_ORBIT:.4g} orbits, "
            f"wall time {wall:.1f} s")
    half = ts.t >= 0.5 * t_end if ts.n_rows else []
    if np.any(half):
        mean = float(np.mean(ts.vx_rms[half]))
        text += f", mean vx_rms of the second half = {mean:.4g} r_h Omega"
    for w in (run.checkpoint or {}).get("warnings", []):  # the run file's record (runaway.py)
        text += f"\nwarning: {w['message']}"
    return text


def _finish(path: Path, wall: float) -> None:
    """Picture of the final state next to the run file, and where everything is."""
    from .core.runfile import open_run

    run = open_run(path)
    click.echo(f"run file: {path}")
    png = _png_path(path)
    try:
        plots.save(plots.figure_snapshot(run), png)
    except (OSError, ValueError, RuntimeError, MemoryError, plots.CannotPlot) as e:
        # The run file is whole and is what matters: the picture is a courtesy.
        if isinstance(e, OSError):
            with contextlib.suppress(OSError):
                png.unlink(missing_ok=True)  # what a full disk left of it
        reason = " ".join(str(e).split()).rstrip(".") or type(e).__name__
        click.echo(f"ringbox: note: the picture was skipped ({reason}); the run is complete.",
                   err=True)
    else:
        click.echo(f"picture:  {png}")
    click.echo(_summary(run, wall))


def _interrupted(path: Path, e: KeyboardInterrupt) -> None:
    """One line for a run stopped by a signal (core/signals.py: SIGINT, SIGTERM, SIGHUP), then
    exit 128 + the signal's number: 130, 143, 129."""
    signum = getattr(e, "signum", None)
    if signum is None:  # a KeyboardInterrupt that did not come through the run's handler
        where = "its last checkpoint"
        try:
            from .core.runfile import open_run

            t = open_run(path).checkpoint["t"]
            where = f"its last checkpoint, t = {t / T_ORBIT:.4g} orbits"
        except Exception:  # noqa: BLE001 - the message is a courtesy; the exit status counts
            pass
        text = f"interrupted; '{path}' holds the run up to {where}"
        status = 130
    else:
        text, status = e.sentence(), e.exit_status
    if getattr(e, "finished", False):
        text += "; its picture was not drawn"
    else:
        text += f": continue with 'ringbox resume {path}'"
    try:
        # on its own line: the progress bar, closed, has ended its own (over the ^C echoed)
        click.echo(f"ringbox: {text}.", err=True)
    except OSError:  # SIGHUP: the terminal may be gone; the exit status still says it
        pass
    sys.exit(status)


# A run stopped by a runaway state (core/runaway.py): not a user error, so not status 2.
RUNAWAY_EXIT_STATUS = 3


def _ran_away(e: RunawayError) -> None:
    click.echo(f"ringbox: error: {e}.", err=True)
    sys.exit(RUNAWAY_EXIT_STATUS)


def _check_run_outputs(path: Path, force: bool) -> None:
    """RingboxError unless the run file at path and its picture can be written: before any
    work, so a bad --output costs nothing (core/outputs.py, core/runfile.py check_output)."""
    from .core.config import ConfigError
    from .core.runfile import check_output

    if _png_path(path) == path:
        raise RingboxError(f"--output '{path}' ends in .png, the picture's name; use .h5.")
    try:
        check_output(path, force=force)
    except FileExistsError:
        raise RingboxError(f"'{path}' exists; give --force to overwrite it, or another "
                           "--output.") from None
    except ConfigError as e:  # RunFileBusy included: another process writes it
        raise RingboxError(str(e)) from None
    # The picture is written at the end: an existing one is not replaced without --force.
    _check_output(_png_path(path), "picture", force=force)


# A run file that could not be written (a full disk): not a user error, so not status 2.
STORAGE_EXIT_STATUS = 74


def _storage_failed(path: Path, e) -> None:
    """One line for a run stopped because its file could not be written, then exit 74."""
    from .core.runfile import RunFileError, open_run

    where, ck = "its last commit", None
    try:
        ck = open_run(path).checkpoint
        if ck is not None:
            where = f"its last checkpoint, t = {float(ck['t']) / T_ORBIT:.4g} orbits"
    except (RunFileError, KeyError, TypeError, ValueError):
        pass
    reason = (e.strerror or "an I/O error").rstrip(".")
    if getattr(e, "committed", False):
        text = (f"'{path}' was written but its directory could not be synced ({reason}); the "
                "file is whole")
    elif ck is None:  # the file could not even be created, or holds no checkpoint yet
        text = (f"cannot write the run file '{path}' ({reason}); there is nothing to resume: "
                "make room, then start the run again (with --force if the file exists)")
    else:
        text = (f"cannot write the run file '{path}' ({reason}); the file is whole, up to "
                f"{where}: make room, then continue with 'ringbox resume {path}'")
    click.echo(f"ringbox: error: {text}.", err=True)
    sys.exit(STORAGE_EXIT_STATUS)


def _run_to_the_end(sim, path: Path, **run_args) -> None:
    """``sim.run`` with each way it can stop said in one line (a user error, a full disk, a
    signal, a runaway state), then the picture and the summary."""
    from .core.config import ConfigError
    from .core.runfile import RunFileWriteError

    wall0 = time.perf_counter()
    try:
        sim.run(progress=True, **run_args)
    except FileExistsError:  # made since the check: the CLI's words, not the API's force=True
        raise RingboxError(f"'{path}' exists; give --force to overwrite it, or another "
                           "--output.") from None
    except ConfigError as e:  # runfile.RunFileBusy: a writer that started since the check
        raise RingboxError(str(e)) from None
    except RunFileWriteError as e:
        _storage_failed(path, e)
    except KeyboardInterrupt as e:
        _interrupted(path, e)
    except RunawayError as e:
        _ran_away(e)
    _finish(path, time.perf_counter() - wall0)


# --- run ------------------------------------------------------------------------------------


_D = DEFAULT_RUN
RUN_HELP = f"""Run a simulation and write its run file (HDF5) and a picture of the end.

CONFIG.toml holds RingConfig keys (tau, epsilon, rh_ratio, lx, ly, n, seed, gravity,
collisions, integrator, orbits, sample_every, snapshot_every, checkpoint_every and the
numerical parameters); flags override its keys. Of n, tau, lx and ly give at most three: the
rest is derived (tau = n pi r_p^2 / (lx ly)).

With no config file and no physics flag (--tau, --n, --lx, --ly, --epsilon, --rh-ratio,
--size-*, --physical) this is the DEFAULT run, the first row of Daisaka & Ida (1999) Table 3:
n = {_D['n']}, lx = ly = {_D['lx']:g} r_h, epsilon = {_D['epsilon']}, rh_ratio = {_D['rh_ratio']}
(tau ~ 1.2), {_D['orbits']:g} orbits, a snapshot every {_D['snapshot_every']:g} orbit, by the
fastest validated method ({_D['integrator']}, {_D['gravity']} gravity in
{_D['gravity_precision']}): it shows wakes in under a minute. Any other flag keeps the
default run and changes only its own part: --orbits, --seed, and the method flags
(--integrator hermite: the paper's method, direct gravity in float64; --gravity tree: sei
with the tree, in float64). As soon as a config file or a physics flag is given, whatever is
not given takes RingConfig's defaults instead (tau = 0.4, epsilon = 0.5, rh_ratio = 0.82, a
68.3 x 68.3 r_h box, 10 orbits, integrator hermite, direct gravity in float64).

Without --output the file is ringbox-YYYYmmdd-HHMMSS.h5 in the current directory; the picture
is the same name with .png. Times are in orbits.
"""


@cli.command("run", help=RUN_HELP, no_args_is_help=False)
@click.argument("config_file", metavar="[CONFIG.toml]", required=False,
                type=click.Path(dir_okay=False, path_type=Path))
@click.option("--tau", type=float, help="Optical depth (n is derived, unless also given).")
@click.option("--epsilon", type=float, help="Coefficient of restitution, in [0, 1].")
@click.option("--rh-ratio", "rh_ratio", type=float, help="r_h / (2 r_p).")
@click.option("--lx", type=float, help="Radial box size [r_h].")
@click.option("--ly", type=float, help="Azimuthal box size [r_h].")
@click.option("--n", type=int, help="Number of particles.")
@click.option("--orbits", type=float, help="End of the run [orbits].")
@click.option("--seed", type=int, help="Seed of the initial conditions.")
@click.option("--gravity", type=click.Choice(GRAVITY_CHOICES), help="Self-gravity solver.")
@click.option("--collisions/--no-collisions", default=None, help="Inelastic collisions (on).")
@click.option("--integrator", type=click.Choice(INTEGRATOR_CHOICES),
              help="Integrator (the default run's: sei; RingConfig's: hermite, the paper's).")
@click.option("--restitution", type=click.Choice(RESTITUTION_CHOICES),
              help="Collision law (constant: epsilon at every impact speed; bridges, power: "
                   "falling with the impact speed, min(1, (v_n / v_c)^-exponent)).")
@click.option("--restitution-vc", "restitution_vc", type=float,
              help="v_c of the bridges and power laws [r_h Omega].")
@click.option("--restitution-exponent", "restitution_exponent", type=float,
              help="Exponent of the power law (0.234, Bridges').")
@click.option("--restitution-floor", "restitution_floor", type=float,
              help="Smallest epsilon of any law (0).")
@click.option("--gravity-precision", "gravity_precision",
              type=click.Choice(GRAVITY_PRECISION_CHOICES),
              help="Pair arithmetic of direct gravity under SEI (float64; float32 is 3-5x "
                   "faster, docs/validation/accuracy.md).")
@click.option("--far-every", "far_every", type=int,
              help="SEI only: kick with the far self-gravity (beyond --near-radius) every this "
                   "many steps, with the near part every step (1, the plain step; "
                   "docs/validation/far_every.md).")
@click.option("--near-radius", "near_radius", type=float,
              help="Radius of the near self-gravity with --far-every [r_h] (3).")
@click.option("--size-distribution", "size_distribution", type=click.Choice(SIZE_CHOICES),
              help="Particle sizes: equal (the paper's), or power (dN/dr ~ r^-q).")
@click.option("--size-ratio", "size_ratio", type=float,
              help="r_max / r_min of the power law (r_max = 1 / (2 rh_ratio) r_h).")
@click.option("--size-index", "size_index", type=float, help="q of the power law (3).")
@click.option("--physical", "physical", multiple=True, metavar="KEY=VALUE",
              help="A ring in SI, one key of the [physical] table each (repeat it): planet, "
                   "a [m], density [kg/m^3], radius or r_min, r_max [m], size_index, tau or "
                   "sigma [kg/m^2], lx, ly [m] or lx_lambda_cr, ly_lambda_cr, restitution, "
                   "epsilon, v_c [m/s], exponent, floor (docs/guide/physical-units.md).")
@click.option("--snapshot-every", "snapshot_every", type=float,
              help="Snapshot cadence [orbits].")
@click.option("--checkpoint-every", "checkpoint_every", type=float,
              help="Checkpoint cadence [orbits].")
@click.option("--sample-every", "sample_every", type=float,
              help="Timeseries cadence [orbits] (0.016, the paper's).")
@click.option("--output", "-o", type=click.Path(path_type=Path),
              help="Run file to write (default: a new timestamped name).")
@click.option("--force", is_flag=True, help="Overwrite an existing output file.")
def run_cmd(config_file, output, force, **flags):
    from .core.config import ConfigError, RingConfig, expand_physical

    inputs = _run_inputs(config_file, flags)
    is_default = _uses_default_run(config_file, flags)
    try:
        cfg = RingConfig(**expand_physical(inputs))
        from .core.memory import check_memory
        check_memory(cfg)  # before any output is touched or any array allocated
    except ConfigError as e:
        raise RingboxError(str(e)) from None

    from .core.runfile import default_output_path

    path = Path(output) if output is not None else default_output_path()
    _check_run_outputs(path, force)

    from .core.simulation import Simulation

    try:
        sim = Simulation(cfg)
    except ConfigError as e:
        raise RingboxError(str(e)) from None
    what = (f" (the default run: Daisaka & Ida 1999, Table 3, row 1, by {cfg.integrator}, "
            f"{cfg.gravity} gravity in {cfg.gravity_precision})" if is_default else "")
    sizes = ("" if cfg.sizes.uniform else f", radii {cfg.r_min:.3g}-{cfg.r_p:.3g} r_h "
             f"(q = {cfg.size_index:g})")
    law = (f"epsilon = {cfg.epsilon:g}" if cfg.restitution == "constant"
           else f"restitution {cfg.restitution}")
    click.echo(f"ringbox {__version__}: N = {cfg.n}, tau = {cfg.tau:.4g}, {law}, rh_ratio = "
               f"{cfg.rh_ratio:g}{sizes}, box {cfg.lx:g} x {cfg.ly:g} r_h, {cfg.orbits:g} "
               f"orbits{what} -> {path}")
    if cfg.scale is not None:
        click.echo(f"  in SI: {_scale_line(cfg)}")
    _run_to_the_end(sim, path, output=path, force=force)


def _scale_line(cfg) -> str:
    """The Hill units of a ring given in SI, in one line."""
    from .core.units import PhysicalScale

    sc = PhysicalScale.from_dict(cfg.scale)
    return (f"r_h = {sc.r_h:.4g} m, 1/Omega = {sc.time_unit:.4g} s (orbit {sc.orbit_s / 3600:.4g}"
            f" h), r_h Omega = {1e3 * sc.velocity_unit:.4g} mm/s, box {sc.length_m(cfg.lx):.4g} x "
            f"{sc.length_m(cfg.ly):.4g} m, Sigma = {sc.surface_density_si(cfg.sigma):.4g} kg/m^2")


# --- resume ---------------------------------------------------------------------------------


@cli.command("resume")
@click.argument("run_file", metavar="RUN.h5", type=click.Path(path_type=Path))
@click.option("--orbits", type=float,
              help="End in orbits, counted from the run's start (default: the run's own end).")
def resume_cmd(run_file, orbits):
    """Continue a run from its checkpoint up to --orbits in all, then redraw RUN.png.

    Timeseries rows and snapshots newer than the checkpoint (left by a kill) are dropped; the
    continued run takes the very steps the uninterrupted one would have.
    """
    from .core.config import ConfigError

    path = Path(run_file)
    run = _open(path)
    if run.checkpoint is None:
        raise RingboxError(f"'{path}' holds no checkpoint to resume from (it was stopped before "
                           "its first one); start the run again with 'ringbox run ... --force'.")
    from .core.state import State

    try:  # a damaged checkpoint or config: one sentence now, not a traceback later
        State.from_checkpoint(run.checkpoint, source=f"The checkpoint of '{path}'")
        run.ring_config()
    except ConfigError as e:
        raise RingboxError(str(e)) from None
    target = run.config.get("orbits") if orbits is None else orbits
    if target is None:
        raise RingboxError(f"'{path}' does not say where the run ends; give --orbits.")
    if not (_is_number(target) and target > 0):
        raise RingboxError(f"--orbits must be a positive number, got {target!r}.")
    t = float(run.checkpoint["t"])
    t_end = target * T_ORBIT
    if t >= t_end - 1e-9 * max(1.0, t_end):  # the slack Simulation.run allows its end
        click.echo(f"'{path}' already reached t = {t / T_ORBIT:.6g} orbits (asked for "
                   f"{target:g}); nothing to do.")
        return

    from .core.simulation import Simulation

    _check_output(_png_path(path), "picture")  # redrawn at the end
    try:
        sim = Simulation.resume(path)  # RunFileBusy if another process writes it
    except ConfigError as e:
        raise RingboxError(str(e)) from None
    click.echo(f"ringbox {__version__}: resuming '{path}' (N = {sim.n}) from t = "
               f"{t / T_ORBIT:.6g} to {target:g} orbits")
    _run_to_the_end(sim, path, orbits=target)


@cli.command("pack")
@click.argument("run_file", metavar="RUN.h5", type=click.Path(path_type=Path))
@click.option("--output", "-o", type=click.Path(path_type=Path),
              help="The carried file (default: RUN's place under runs/ mirrored under "
                   "docs/carried/).")
@click.option("--snapshots", default=None, metavar="K|all",
              help="Snapshots kept: at most K evenly spaced over the run from --after to its "
                   "end, and the last (8), or all.")
@click.option("--after", type=float, metavar="ORBITS",
              help="Start of the analysis (default: the MSER relaxation time of vx_rms).")
@click.option("--float64", "float64", is_flag=True,
              help="Keep the snapshots in float64 (default float32: |error| <= 2^-24 |x|).")
@click.option("--force", is_flag=True, help="Overwrite an existing carried file.")
def pack_cmd(run_file, output, snapshots, after, float64, force):
    """Write a compact copy of RUN.h5 to commit and resume on another machine (docs/carry.md).

    It is a run file: the config, the whole timeseries, the checkpoint (exact) and the
    particles, with only the snapshots the analysis uses, compressed. On the new machine copy
    it to runs/ and 'ringbox resume' the copy; 'ringbox reproduce' copies missing run files in
    from docs/carried/ itself.
    """
    from .core import carry
    from .core.config import ConfigError
    from .core.runfile import RunFileWriteError

    path = Path(run_file)
    run = _open(path)  # one line for a missing, damaged or foreign file
    if run.checkpoint is None:
        raise RingboxError(f"'{path}' holds no checkpoint, so a carried copy could not be "
                           "resumed; run it to its first checkpoint first.")
    if after is not None and not (_is_number(after) and after >= 0):
        raise RingboxError(f"--after must be a number of orbits >= 0, got {after!r}.")
    count = carry.DEFAULT_SNAPSHOTS
    if snapshots is not None:
        text = snapshots.strip().lower()
        if text != "all" and not (text.isdigit() and int(text) >= 1):
            raise RingboxError(f"--snapshots takes a whole number >= 1 or 'all', got "
                               f"{snapshots!r}.")
        count = "all" if text == "all" else int(text)
    out = output if output is not None else carry.carried_path(path)
    if out is None:
        raise RingboxError(f"'{path}' is not under {carry.RUNS_ROOT}/, so it has no carried "
                           "place of its own; give --output.")
    if output is None:
        out.parent.mkdir(parents=True, exist_ok=True)
    try:
        packed = carry.pack(path, out, snapshots=count, after_orbits=after,
                            dtype="float64" if float64 else "float32", force=force)
    except FileExistsError:
        raise RingboxError(f"'{out}' exists; give --force to overwrite it, or another "
                           "--output.") from None
    except ConfigError as e:
        raise RingboxError(str(e)) from None
    except RunFileWriteError as e:  # a full disk: not a user error
        reason = (e.strerror or "an I/O error").rstrip(".")
        click.echo(f"ringbox: error: cannot write the carried file '{out}' ({reason}); the run "
                   "file is untouched.", err=True)
        sys.exit(STORAGE_EXIT_STATUS)
    for line in carry.describe(packed):
        click.echo(line)


# --- analyze --------------------------------------------------------------------------------


def _format_value(key: str, value) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool) or isinstance(value, str):
        return str(value)
    if isinstance(value, int):
        return f"{value:,}" if key == "n" else str(value)
    if key == "ks_probability" or (value != 0 and abs(value) < 1e-3):
        return f"{value:.3g}"
    return f"{value:.4g}"


_SECTIONS = {"t_min": "equilibrium (timeseries)", "Q": "stability", "spectrum_peak_period":
             "spectrum of vx_rms (Fig. 6)", "ks_probability": "velocity distribution",
             "bulk_vx_rms": "bulk and local motion (snapshots)", "lambda_ob": "wakes",
             "ellipse_period": "velocity ellipse (Fig. 8b)", "n_snapshots_used": "sampling"}


def _print_table(path: Path, d: dict, unit_of: dict | None = None) -> None:
    import io

    from rich.console import Console
    from rich.table import Table

    from .paper.summary import QUANTITIES

    tty = sys.stdout.isatty()
    # Rendered to text and right-stripped, so a pipe or a file gets no padding or colour codes.
    console = Console(file=io.StringIO(), width=shutil.get_terminal_size((120, 24)).columns
                      if tty else 120, highlight=False, force_terminal=tty,
                      color_system="auto" if tty else None)
    table = Table(title=f"ringbox analyze {path}", title_justify="left", show_edge=False,
                  pad_edge=False)
    table.add_column("quantity", no_wrap=True)
    table.add_column("value", justify="right", no_wrap=True)
    table.add_column("unit", no_wrap=True)
    table.add_column("meaning (Daisaka & Ida 1999)")
    for key, unit, meaning in QUANTITIES:
        if key in _SECTIONS:
            table.add_section()
        table.add_row(key, _format_value(key, d.get(key)), (unit_of or {}).get(key, unit),
                      meaning)
    console.print(table)
    notes = d.get("notes") or {}
    for key, why in notes.items():
        console.print(f"{key}: {why}.", soft_wrap=True)
    text = console.file.getvalue()
    click.echo("\n".join(line.rstrip() for line in text.splitlines()))


@cli.command("analyze")
@click.argument("run_file", metavar="RUN.h5", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object (and nothing else) instead of the table.")
@click.option("--t-min", "t_min", type=float,
              help="Start of the equilibrium averages [orbits] (default: the relaxation time "
                   "of vx_rms, by MSER).")
@click.option("--units", "unit_system", type=click.Choice(UNIT_SYSTEMS), default="hill",
              show_default=True,
              help="hill: r_h, r_h Omega, orbits; si: m, mm/s, hours (a ring given in SI).")
def analyze_cmd(run_file, as_json, t_min, unit_system):
    """A summary of a run in the paper's quantities: equilibrium dispersions, Q, wavelengths,
    the spectral period, Gaussianity, bulk and local dispersions, wakes, the velocity ellipse.

    Hill units (r_h, 1/Omega, r_h Omega); times and periods in orbits (t_K); angles in degrees.
    With --units si (a run whose ring was given in SI), lengths in m, speeds in mm/s, times in
    hours, the surface density in kg/m^2.
    A quantity that does not apply to the run is '—' (null in --json), with the reason below
    the table (under "notes" in --json).
    """
    import json

    path = Path(run_file)
    run = _open(path)
    scale = _si_scale(run, path) if unit_system == "si" else None
    from .core.config import ConfigError
    from .paper.summary import AnalysisError, in_si, summarize

    show = sys.stderr.isatty()

    def progress(done, total):
        if show:
            click.echo(f"\ranalysing snapshot {done}/{total}", err=True,
                       nl=done == total)

    try:
        d = summarize(path, t_min, progress=progress)
    except (AnalysisError, ConfigError) as e:  # ConfigError: runfile.RunFileError, damage
        raise RingboxError(str(e)) from None
    except (OSError, KeyError) as e:
        raise RingboxError(f"Cannot analyse '{path}' ({e}).") from None
    unit_of = None
    if scale is not None:
        d, unit_of = in_si(d, scale)
        d["units"] = unit_of
    if as_json:
        click.echo(json.dumps(d, allow_nan=False))
    else:
        _print_table(path, d, unit_of)


def _si_scale(run, path: Path) -> dict:
    """The run's physical scale (its config's ``scale``), or a RingboxError: --units si needs
    a ring given in SI."""
    from .core.config import ConfigError
    from .core.units import PhysicalScale

    scale = run.config.get("scale")
    if scale is None:
        raise RingboxError(f"'{path}' was set up in Hill units and holds no physical scale; "
                           "--units si needs a ring given in SI (a [physical] table or "
                           "--physical).")
    try:
        PhysicalScale.from_dict(scale)
    except ConfigError as e:
        raise RingboxError(f"The physical scale of '{path}' is damaged: {e}") from None
    return scale


# --- plot -----------------------------------------------------------------------------------

PLOT_KINDS = (*plots.FIGURES, "movie")


def _option_error(e, run, path: Path, index: int) -> RingboxError:
    """A plots.PlotOptionError in the words of the command line."""
    if e.option == "index":
        k = run.n_snapshots
        return RingboxError(f"'{path}' has {k} snapshots; --snapshot must be in "
                            f"[{-k}, {k - 1}], got {index}.")
    return RingboxError(str(e))


def _parse_ids(text: str | None) -> list[int] | None:
    if text is None:
        return None
    try:
        ids = [int(v) for v in text.replace(" ", "").split(",") if v]
    except ValueError:
        raise RingboxError(f"--ids takes comma-separated particle ids, got {text!r}.") from None
    if not ids:
        raise RingboxError("--ids names no particle.")
    return ids


def _default_output(run, path: Path, kind: str, opts: dict) -> Path:
    """RUN-<kind>.png (RUN-snapshot-NNNNNN.png, RUN-movie.gif), next to the run file."""
    if kind == "movie":
        return path.with_name(f"{path.stem}-movie.gif")
    name = kind
    if kind == "snapshot" and run.n_snapshots:
        name = f"snapshot-{opts['index'] % run.n_snapshots:06d}"
    return path.with_name(f"{path.stem}-{name}.png")


def _write_kind(run, path: Path, kind: str, output: Path | None, opts: dict) -> Path:
    """One kind's file: output, or its default name (_default_output)."""
    if kind == "movie":
        try:
            return plots.write_movie(run, output or _default_output(run, path, kind, opts))
        except RuntimeError as e:  # .mp4 without ffmpeg
            raise RingboxError(f"{e}.") from None
    fig = plots.FIGURES[kind](run, **opts)
    return plots.save(fig, output or _default_output(run, path, kind, opts))


MOVIE_FORMATS = (".gif", ".mp4")


PLOT_HELP = """PNG figures of a run (the movie: an animated GIF).

\b
  snapshot     face-on and edge-on view of one snapshot (Fig. 2)
  timeseries   velocity dispersions in time, t_min and the mean marked (Fig. 4)
  spectrum     power spectrum of vx_rms(t) after t_min, the peak marked (Fig. 6)
  viscosity    the viscosity's parts (translational, collisional, gravitational) and their
               sum in time, and the energy balance
  velocity     (vx, vy + 1.5 x) of one snapshot, the major axis drawn (Fig. 8b)
  ks           cumulative distribution of vx / vx_rms against the Gaussian (Fig. 8c)
  tracks       x(t), vx(t) of a few particles, continuous across the boundary (Figs. 8d, 8e)
  bulk         bulk and local vx dispersions over the snapshots (Fig. 11)
  regions      three small regions of one snapshot marked in space and in the total, local
               and bulk velocity spaces (Figs. 10, 12)
  correlation  autocorrelation map and its cross sections, lambda_ob marked (Figs. 13, 14)
  movie        face-on view over all snapshots, RUN-movie.gif (.mp4 with -o, needs ffmpeg)
  all          every kind but movie (add --movie for it too)

Files are RUN-<kind>.png next to the run file (the snapshot: RUN-snapshot-NNNNNN.png) unless
-o names one. With --kind all, a kind that this run cannot give (too short a timeseries for a
spectrum, say) is skipped with a note on stderr.
"""


@cli.command("plot", help=PLOT_HELP)
@click.argument("run_file", metavar="RUN.h5", type=click.Path(path_type=Path))
@click.option("--kind", type=click.Choice([*PLOT_KINDS, "all"]), default="all",
              show_default=True, help="Which figure(s).")
@click.option("--snapshot", "index", type=int, default=-1, show_default=True,
              help="Snapshot index for snapshot, velocity, ks (the last of three), regions "
                   "and correlation (negative counts from the end).")
@click.option("--ids", help="Comma-separated particle ids for --kind tracks (default: three "
                            "spread over the ids).")
@click.option("--t-min", "t_min", type=float,
              help="Start of the equilibrium part [orbits] for timeseries, spectrum and "
                   "viscosity (default: the relaxation time of vx_rms).")
@click.option("--movie", "with_movie", is_flag=True, help="With --kind all, make the movie too.")
@click.option("--output", "-o", type=click.Path(dir_okay=False, path_type=Path),
              help="File to write (one kind only; default RUN-<kind>.png, RUN-movie.gif).")
@click.option("--units", "unit_system", type=click.Choice(UNIT_SYSTEMS), default="hill",
              show_default=True,
              help="si, for a ring given in SI: the snapshot in metres, the timeseries in mm/s, "
                   "every other figure with SI axes (m, mm/s, hours) beside its Hill-unit ones "
                   "(the movie stays in Hill units).")
def plot_cmd(run_file, kind, index, ids, t_min, with_movie, output, unit_system):
    if output is not None and kind == "all":
        raise RingboxError("--output names one file; give one --kind, not all.")
    if output is not None:  # before reading anything: the format, then a real attempt
        _check_figure_output(output, "--output", MOVIE_FORMATS if kind == "movie" else None)
    opts = {"index": index, "ids": _parse_ids(ids), "t_min": t_min, "units": unit_system}
    path = Path(run_file)
    run = _open(path)
    if unit_system == "si":
        _si_scale(run, path)
    from .core.config import ConfigError
    from .paper.summary import AnalysisError

    kinds = [k for k in PLOT_KINDS if k != "movie" or with_movie] if kind == "all" else [kind]
    if output is None:
        for k in kinds:
            _check_output(_default_output(run, path, k, opts), "picture")
    for k in kinds:
        try:
            written = _write_kind(run, path, k, output, opts)
        except (AnalysisError, ConfigError) as e:  # ConfigError: runfile.RunFileError, damage
            raise RingboxError(str(e)) from None
        except plots.PlotOptionError as e:
            raise _option_error(e, run, path, index) from None
        except plots.CannotPlot as e:
            if kind != "all":
                raise RingboxError(f"No {k} figure of '{path}': {e}.") from None
            click.echo(f"ringbox: note: skipped the {k} figure: {e}.", err=True)
            continue
        click.echo(f"picture: {written}")


# --- observe --------------------------------------------------------------------------------

# The defaults of paper/observe.py and analysis/occultation.py, repeated for --help, which must
# not import them (numba and scipy); tests/test_observe_cli.py checks that they agree.
OBSERVE_DEFAULT_ELEVATIONS = "3.45, 10, 20, 30, 45, 60, 90"
OBSERVE_DEFAULT_RAYS = 200_000
OBSERVE_MAX_SNAPSHOTS = 8

OBSERVE_HELP = f"""Look at a run's snapshots as Cassini's occultations look at the ring.

For each snapshot after t_min (at most --snapshots of them, evenly strided) rays are cast
through the shearing box along every direction of a fan: elevations B above the ring plane
(--elevation; default {OBSERVE_DEFAULT_ELEVATIONS} degrees) and azimuths phi
around the circle (--azimuth-step), phi measured in the ring plane from the radial
direction (+x, outward) toward the orbital motion (+y). The line rising toward phi + 180 is the
mirror image in the mid-plane of the one rising toward phi, so a ring symmetric about its
mid-plane has period 180 in the mean: both halves are observed and averaged. The transmission
T, averaged over the snapshots, gives the observed normal optical depth tau_obs = -sin B ln T
(Colwell et al. 2006; Hedman et al. 2007).

\b
The table: per elevation below 90 degrees, tau_obs of the most and the
least transparent azimuth (tau_min, tau_max; "opaque" when no ray gets
through there), of the mean T (tau_mean), the asymmetry amplitude
(tau_max - tau_min) / (tau_max + tau_min), phi_min, the azimuth of
the least tau_obs, and the significance of the m = 2 term of T(phi)
over its noise (about 3 or less without oriented structure). Then
the dynamical optical depth N pi r^2 / (Lx Ly),
the face-on tau_normal = -ln T(B = 90), the wakes' pitch angle (from
the autocorrelation, as analyze finds it) and phi_wake = 90 + pitch
(trailing wakes), the gaps and wakes of a face-on map of local optical
depth, and the opaque-wake model fitted to the whole fan (gap fraction
G, H / lambda, tau_gap, phi_wake). Errors (+-) are errors of the mean
over the snapshots; with one snapshot, the rays' sampling error.

--plot FIG.png writes two figures: FIG.png, tau_obs(phi) of each
elevation as a polar plot with the wake axes marked, and beside it
FIG_profile.png, a radial occultation scan of the last snapshot at
B = 30, phi = 0 (across trailing wakes) in 1 r_h bins, the face-on scan
overlaid. Any format matplotlib writes will do (FIG.pdf and
FIG_profile.pdf); existing files are replaced, as with ringbox plot.

Angles are in degrees, lengths in r_h, times in orbits.
"""


def _pm(value, err, fmt: str = ".4g") -> str:
    """value +- err as text ('—' for no value; the error left out when there is none)."""
    if value is None:
        return "—"
    text = f"{value:{fmt}}"
    return text if err is None else f"{text} ± {err:.2g}"


def _observation_rows(d: dict) -> list[tuple[str, str, str, str]]:
    """(quantity, value, unit, meaning) of the lines below the table of elevations."""
    pitch = d.get("pitch_angle_deg")
    model = d.get("wake_model") or {}
    pixel = d.get("pixel")
    where = f"{pixel:.3g} r_h pixels" if pixel is not None else "pixels"
    return [
        ("tau_dynamic", _pm(d.get("tau_dynamic"), None), "", "N pi r^2 / (Lx Ly)"),
        ("tau_normal", _pm(d.get("tau_normal"), d.get("tau_normal_err")), "",
         "face-on -ln T (B = 90)"),
        ("pitch_angle", _pm(pitch, d.get("pitch_angle_err"), ".3g"), "deg",
         "wakes' pitch from the azimuthal direction (autocorrelation, as analyze)"),
        ("phi_wake_from_pitch", _pm(d.get("phi_wake_from_pitch"),
                                    d.get("phi_wake_from_pitch_err"),
                                    ".3g"), "deg", "90 + pitch: the trailing wakes' axis"),
        ("map_tau_gap", _pm(d.get("map_tau_gap"), d.get("map_tau_gap_err")), "",
         f"gaps of the face-on map ({where}, Otsu's split): -ln <T>"),
        ("map_tau_wake", _pm(d.get("map_tau_wake"), d.get("map_tau_wake_err")), "",
         "wakes of the face-on map: -ln <T> ('—': opaque)"),
        ("map_gap_fraction", _pm(d.get("map_gap_fraction"), d.get("map_gap_fraction_err"),
                                 ".3g"), "", "the gaps' share of the map's area"),
        ("model_gap_fraction", _pm(model.get("gap_fraction"), model.get("gap_fraction_err"),
                                   ".3g"), "", "opaque-wake model fit: gap fraction G"),
        ("model_h_over_lambda", _pm(model.get("h_over_lambda"),
                                    model.get("h_over_lambda_err"), ".3g"), "",
         "wake height over spacing H / lambda"),
        ("model_tau_gap", _pm(model.get("tau_gap"), model.get("tau_gap_err"), ".3g"), "",
         "optical depth of the gaps tau_G"),
        ("model_phi_wake", _pm(model.get("phi_wake"), model.get("phi_wake_err"), ".3g"), "deg",
         "the model's wake axis phi_W"),
        ("model_rms_residual", _pm(model.get("rms_residual"), None, ".3g"), "",
         "rms of T - the model's T over the fan"),
    ]


def _print_observation(path: Path, d: dict) -> None:
    """The table of ``ringbox observe``: one row per elevation below 90 degrees, then the
    face-on, pitch, map and model lines; rendered as _print_table renders analyze's."""
    import io

    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    tty = sys.stdout.isatty()
    console = Console(file=io.StringIO(), width=shutil.get_terminal_size((120, 24)).columns
                      if tty else 120, highlight=False, force_terminal=tty,
                      color_system="auto" if tty else None)
    times = d.get("snapshot_times") or []
    span = f"{times[0]:.4g}" + (f" to {times[-1]:.4g}" if len(times) > 1 else "")
    title = (f"ringbox observe {escape(str(path))}: {len(times)} "
             f"snapshot{'s' * (len(times) != 1)}, t = {span} orbits, "
             f"{d['n_rays']:,} rays per direction, {len(d['azimuths'])} azimuths")
    table = Table(title=title, title_justify="left", show_edge=False, pad_edge=False)
    for name, justify in (("B [deg]", "right"), ("tau_min", "right"), ("tau_max", "right"),
                          ("tau_mean", "right"), ("amplitude", "right"),
                          ("phi_min [deg]", "right"), ("m2 signif.", "right")):
        table.add_column(escape(name), justify=justify, no_wrap=True)
    notes = []
    for row in d["asymmetry"]:
        b = row["elevation"]
        if b >= 90.0:
            continue
        if "note" in row:
            table.add_row(f"{b:g}", "opaque", "opaque", "opaque", "—", "—", "—")
            notes.append(f"B = {b:g}: {row['note']}")
            continue
        tau_max = ("opaque" if row.get("tau_max") is None
                   else _pm(row["tau_max"], row.get("tau_max_err")))
        table.add_row(f"{b:g}", _pm(row.get("tau_min"), row.get("tau_min_err")), tau_max,
                      _pm(row.get("tau_mean"), row.get("tau_mean_err")),
                      _pm(row.get("amplitude"), row.get("amplitude_err"), ".3g"),
                      _pm(row.get("phi_min"), row.get("phi_min_err"), ".3g"),
                      _pm(row.get("m2_significance"), None, ".3g"))
    console.print(table)
    for note in notes:
        console.print(f"{note}.", soft_wrap=True)
    console.print()
    lines = Table(show_edge=False, pad_edge=False)
    lines.add_column("quantity", no_wrap=True)
    lines.add_column("value", justify="right", no_wrap=True)
    lines.add_column("unit", no_wrap=True)
    lines.add_column("meaning")
    for k, row in enumerate(_observation_rows(d)):
        if k in (2, 4, 7):  # pitch, map, model
            lines.add_section()
        lines.add_row(*row)
    console.print(lines)
    if d.get("wake_model") is None:
        console.print("model_*: the fit needs at least 3 elevations and 3 azimuths.",
                      soft_wrap=True)
    text = console.file.getvalue()
    click.echo("\n".join(line.rstrip() for line in text.splitlines()))


def _profile_path(path: Path) -> Path:
    """Where ``observe --plot FIG.png`` writes the profile figure: FIG_profile.png."""
    return path.with_name(f"{path.stem}_profile{path.suffix}")


@cli.command("observe", help=OBSERVE_HELP)
@click.argument("run_file", metavar="RUN.h5", type=click.Path(path_type=Path))
@click.option("--elevation", "elevations", type=float, multiple=True, metavar="B",
              help="An elevation of the fan [deg], in (0, 90]; repeat it for several "
                   f"(default {OBSERVE_DEFAULT_ELEVATIONS}).")
@click.option("--azimuth-step", "azimuth_step", type=float, default=10.0, show_default=True,
              metavar="DEG", help="Azimuths 0, DEG, 2 DEG, ... < 360 [deg]; DEG must divide "
                                  "180 into at least 3 steps.")
@click.option("--rays", "n_rays", type=int, metavar="N",
              help=f"Rays per direction (default {OBSERVE_DEFAULT_RAYS:,}: T's sampling error "
                   "about 0.001).")
@click.option("--t-min", "t_min", type=float,
              help="Observe the snapshots from this time on [orbits] (default: the relaxation "
                   "time of vx_rms, by MSER, as analyze; all snapshots without a timeseries).")
@click.option("--snapshots", "max_snapshots", type=int, metavar="K",
              help=f"At most K snapshots after t_min, evenly strided (default "
                   f"{OBSERVE_MAX_SNAPSHOTS}).")
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object (and nothing else) instead of the table.")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False, path_type=Path),
              metavar="FIG.png",
              help="Also write the polar figure here and the profile figure beside it, "
                   "FIG_profile.png.")
def observe_cmd(run_file, elevations, azimuth_step, n_rays, t_min, max_snapshots, as_json,
                plot_path):
    import json

    for b in elevations:
        if not (0.0 < b <= 90.0):
            raise RingboxError(f"--elevation must be in (0, 90] degrees, got {b:g}.")
    steps = 180.0 / azimuth_step if math.isfinite(azimuth_step) and azimuth_step > 0 else 0.0
    if not (steps >= 3 - 1e-9 and abs(steps - round(steps)) < 1e-9 * steps):
        raise RingboxError(f"--azimuth-step must divide 180 degrees into at least 3 equal steps "
                           f"(60, 45, 30, 20, 10, 5, ...), got {azimuth_step:g}.")
    if n_rays is not None and n_rays < 1:
        raise RingboxError(f"--rays must be at least 1, got {n_rays}.")
    if max_snapshots is not None and max_snapshots < 1:
        raise RingboxError(f"--snapshots must be at least 1, got {max_snapshots}.")
    if plot_path is not None:  # before any work: the format, then a real attempt at each
        _check_figure_output(plot_path, "--plot file")
        _check_figure_output(_profile_path(plot_path), "profile figure")
    path = Path(run_file)
    run = _open(path)
    if run.n_snapshots == 0:
        raise RingboxError(f"'{path}' has no snapshots to observe.")
    from .core.config import ConfigError
    from .paper import observe
    from .paper.summary import AnalysisError

    options = {"azimuths": [k * azimuth_step for k in range(2 * round(steps))]}
    if elevations:
        options["elevations"] = list(elevations)
    if n_rays is not None:
        options["n_rays"] = n_rays
    if max_snapshots is not None:
        options["max_snapshots"] = max_snapshots
    show = sys.stderr.isatty()

    def progress(done, total):
        if show:
            click.echo(f"\robserving snapshot {done}/{total}", err=True, nl=done == total)

    try:
        d = observe.observe_run(path, t_min_orbits=t_min, progress=progress, **options)
    except (AnalysisError, ConfigError) as e:  # ConfigError: runfile.RunFileError, damage
        raise RingboxError(str(e).rstrip(".") + ".") from None
    except (OSError, KeyError) as e:
        raise RingboxError(f"Cannot observe '{path}' ({e}).") from None
    if as_json:
        click.echo(json.dumps(d, allow_nan=False))
    else:
        _print_observation(path, d)
    if plot_path is not None:
        try:
            written = [plots.save(plots.figure_observation(run, d), plot_path),
                       plots.save(plots.figure_occultation_profile(run), _profile_path(plot_path))]
        except plots.CannotPlot as e:
            raise RingboxError(f"No occultation profile of '{path}': {e}.") from None
        for p in written:
            click.echo(f"picture: {p}", err=as_json)



# --- bench ----------------------------------------------------------------------------------


@cli.command("bench")
@click.option("--quick", is_flag=True, help="A shorter version of the default table (fewer "
              "repeats and steps).")
@click.option("--full", is_flag=True, help="The whole table: N 1600, 5052, 21290, 42780, 1e5 "
              "and a full SEI step (tree, tree32) at 1e6 (tens of minutes).")
@click.option("--json", "json_path", type=click.Path(dir_okay=False),
              help="Also write the results here (JSON).")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False),
              help="Also draw s/orbit against N here (log-log PNG).")
@click.option("--no-rebound", is_flag=True, help="Skip the REBOUND column.")
@click.option("--n", "n_list", hidden=True, help="Comma-separated N (tests and custom sizes).")
@click.option("--steps", type=int, hidden=True, help="Timed steps per N.")
@click.option("--repeats", type=int, help="Interleaved rounds per N, median kept (default 1; "
              "--full: 3).")
@click.option("--viscosity", "viscosity", is_flag=True, help="Instead of the tables: whole "
              "runs with the viscosity's accumulation on and off (record_viscosity), and their "
              "ratio.")
def bench_cmd(quick, full, json_path, plot_path, no_rebound, n_list, steps, repeats,
              viscosity):
    """Time ringbox (Hermite, SEI x direct, tree, gpu) against REBOUND by N and print the tables.

    By default N 1600 and 5052 (a few minutes); --full runs the whole table. The gpu rows
    (gpu, gpu32) only where numba.cuda finds a GPU; elsewhere a note says they were not
    measured.
    """
    try:
        from .tools import bench
    except ModuleNotFoundError as e:
        if e.name != f"{__package__}.bench":
            raise
        raise RingboxError("ringbox bench is not available in this version.") from None
    ns = None
    if n_list is not None:
        try:
            ns = [int(x) for x in n_list.split(",") if x.strip()]
        except ValueError:
            raise RingboxError(f"--n must be comma-separated integers, got {n_list!r}.") from None
        if not ns or min(ns) < 2:
            raise RingboxError(f"--n must list integers >= 2, got {n_list!r}.")
    for name, value in (("--steps", steps), ("--repeats", repeats)):
        if value is not None and value < 1:
            raise RingboxError(f"{name} must be >= 1, got {value}.")
    # the tables take minutes: an output that cannot be written is found now, not after them
    if json_path is not None:
        _check_output(Path(json_path), "--json file")
    if plot_path is not None:
        _check_figure_output(Path(plot_path), "--plot file")
    if viscosity:
        import json

        click.echo(f"ringbox bench --viscosity: {bench.machine_line()}")
        rows = bench.transport_table(
            ns or (1600, 5052), repeats=repeats or bench.TRANSPORT_REPEATS,
            log=lambda r: click.echo(f"  done: N {r['n']} {r['integrator']} {r['gravity']}",
                                     err=True))
        click.echo(bench.format_transport(rows))
        if json_path is not None:
            Path(json_path).write_text(json.dumps({"machine": bench.machine_line(),
                                                   "transport": rows}, indent=2) + "\n")
        return
    bench.main(quick=quick, full=full, ns=ns, steps=steps, rebound=not no_rebound,
               json_path=json_path, plot_path=plot_path, echo=click.echo, repeats=repeats)


# --- reproduce ------------------------------------------------------------------------------

REPRODUCE_HELP = """Run one of the paper's experiments and compare it with the paper.

\b
  table1  vx_rms against tau (Table 1; --step-study adds the rows
          tau 0.1 and 0.4 with alpha, eta_coll and dt_max halved)
  table2  vx_rms against epsilon (Table 2)
  table3  vx_rms against N at tau 1.2 (Table 3)
  table4  the wavelengths lambda_ob, lambda_un (Table 4)
  fig4    the unstructured / structured pair (Figs. 4, 6, 8c, 9, 11;
          --n sets its size, 2460 by default, the paper's is 5052)
  fig7    the oscillation period against N, tau, epsilon, r_h/2r_p

Each run is its own file, DIR/<run>.h5 (DIR: --out, default
runs/reproduction/NAME, NAME-quick, NAME-tree-sei with --gravity tree
--integrator sei, or NAME-fastest with --fastest); a row of several seeds
(Table 3's N 2460 and 5054: 4) has DIR/<run>_seed<S>.h5 beside it, and
the report gives their means with the seeds' spread as the error of the
mean. Running again skips finished
runs and resumes killed ones from their checkpoints; an existing file
made with another configuration is an error. The runs go in parallel
through dask.distributed: by default a LocalCluster with one worker
process per core, each with one numba thread; --scheduler uses an
existing cluster instead. Start one by hand with

\b
  dask scheduler                       # prints its address, tcp://HOST:8786
  NUMBA_NUM_THREADS=1 dask worker tcp://HOST:8786 --nworkers 16 --nthreads 1

or on a batch system with dask-jobqueue (pip install dask-jobqueue):

\b
  from dask_jobqueue import SLURMCluster
  cluster = SLURMCluster(cores=16, processes=16, memory="32GB",
      job_script_prologue=["export NUMBA_NUM_THREADS=1"])
  cluster.scale(jobs=4); print(cluster.scheduler_address)

and pass that address to --scheduler. Workers must import the same
ringbox and see DIR (a shared file system).

The report: DIR/report.md (the table: paper, Salo 1995, ringbox, ratio,
within the combined uncertainty; the paper's stated trends as computed
checks), DIR/results.json (one object per run and quantity), and PNG
figures (--report-dir puts them elsewhere). --quick makes a CI-sized
version (fewer orbits, fewer particles), marked as such; --no-run
reports on the files as they are (partial runs so far), marked
as incomplete.
"""


class RunFailed(click.ClickException):
    """Runs of a sweep failed (not a user error): status 1."""

    exit_code = 1


def _made_line(done: dict) -> str:
    """What a sweep did (tools.sweep.sweep's results: each run's status before it)."""
    made = sorted(k for k, v in done.items() if v["before"] == "missing")
    resumed = sorted(k for k, v in done.items() if v["before"] == "partial")
    return (f"runs: {len(done) - len(made) - len(resumed)} already finished; made: "
            f"{', '.join(made) or 'none'}; resumed: {', '.join(resumed) or 'none'}")


@cli.command("reproduce", help=REPRODUCE_HELP)
@click.argument("name", metavar="NAME")
@click.option("--quick", is_flag=True, help="A CI-sized version: fewer orbits and particles.")
@click.option("--scheduler", metavar="ADDRESS",
              help="Address of a running dask scheduler (default: a LocalCluster here).")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path),
              help="Directory of the run files and the report (default "
                   "runs/reproduction/NAME[-GRAVITY-INTEGRATOR][-quick]).")
@click.option("--report-dir", "report_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Write report.md, results.json and the figures here instead of --out.")
@click.option("--workers", type=int,
              help="Worker processes of the LocalCluster (default: one per core).")
@click.option("--step-study", "step_study", is_flag=True,
              help="table1: also the rows tau 0.1 and 0.4 with halved step parameters.")
@click.option("--n", "n", type=int, help="fig4: the number of particles (boxes keep tau).")
@click.option("--gravity", type=click.Choice(["direct", "tree"]),
              help="Every run with this gravity solver (default: the experiment's, direct).")
@click.option("--integrator", type=click.Choice(INTEGRATOR_CHOICES),
              help="Every run with this integrator (default: the experiment's, hermite).")
@click.option("--fastest", is_flag=True,
              help="Every run by the fastest validated method at its N: SEI, float32 direct "
                   f"gravity below N {TREE_FASTER_N}, the tree above (not with --gravity, "
                   "--integrator).")
@click.option("--no-run", "no_run", is_flag=True,
              help="Run nothing: report on the run files as they are (unfinished ones measured "
                   "up to where they are, and listed as such).")
def reproduce_cmd(name, quick, scheduler, out, report_dir, workers, step_study, n, gravity,
                  integrator, fastest, no_run):
    from .core.config import ConfigError
    from .paper import experiments, reproduce
    from .tools.sweep import SweepError

    if workers is not None and workers < 1:
        raise RingboxError(f"--workers must be at least 1, got {workers}.")
    if workers is not None and scheduler:
        raise RingboxError("--workers applies to the local cluster; not with --scheduler.")
    try:
        exp = experiments.get(name, quick=quick, step_study=step_study, n=n, gravity=gravity,
                              integrator=integrator, fastest=fastest)
    except ConfigError as e:
        raise RingboxError(str(e)) from None
    out = Path(out) if out is not None else reproduce.default_out(exp)
    if out.exists() and not out.is_dir():
        raise RingboxError(f"--out '{out}' exists and is not a directory.")
    try:
        carried = reproduce.adopt_carried(exp, out)
    except ConfigError as e:
        raise RingboxError(str(e)) from None
    except OSError as e:
        raise RingboxError(f"Cannot copy in the carried run files: {e.strerror or e}.") from None
    if carried:
        click.echo(f"carried in from docs/carried/: {', '.join(carried)}", err=True)
    try:
        before = reproduce.check(exp, out)
    except ConfigError as e:
        raise RingboxError(str(e)) from None
    n_done = sum(s == "finished" for s in before.values())
    click.echo(f"ringbox {__version__}: {exp.title}{' (quick)' if exp.quick else ''}: "
               f"{len(before)} run files in {out}, {n_done} finished", err=True)
    if no_run:
        if all(s == "missing" for s in before.values()):
            raise RingboxError(f"--no-run: none of the {len(before)} run files is in "
                               f"'{out}'; nothing to report.")
    else:
        try:
            done = reproduce.run_experiment(exp, out, scheduler=scheduler, n_workers=workers,
                                            progress=f"ringbox reproduce {name}")
        except ConfigError as e:
            raise RingboxError(str(e)) from None
        except SweepError as e:
            raise RunFailed(f"{e}.") from None
        click.echo(_made_line(done), err=True)
    report = reproduce.write_report(exp, out, report_dir, partial=no_run)
    click.echo(f"report:  {report}")
    click.echo(f"results: {report.with_name('results.json')}")


# --- sweep ----------------------------------------------------------------------------------

SWEEP_HELP = """Run a grid of simulations, tabulate what ringbox analyze finds in each, and plot.

GRID.toml holds RingConfig keys, the base of every run (a [physical] table too, as for
ringbox run), and a [grid] table of lists: every combination of one value from each list is
a run (the Cartesian product). [[runs]] tables add runs one by one (their keys are swept
too), beside a [grid] or instead of it:

\b
  n = 400                 # the base: every run's
  lx = 40.0
  ly = 40.0
  integrator = "sei"
  orbits = 5.0
  [grid]
  epsilon = [0.1, 0.5]    # 2 x 2 = 4 runs
  rh_ratio = [0.7, 0.82]
  [[runs]]                # and a fifth
  epsilon = 0.9
  rh_ratio = 1.0

Each run is its own file DIR/<name>.h5, named after its swept values
(epsilon0.1_rh_ratio0.7.h5; DIR: --out, default runs/sweeps/<GRID's name>). Running the
same command again skips the finished runs and resumes the unfinished ones from their
checkpoints; a file made with another configuration is an error. The runs go in parallel
through dask.distributed, as for ringbox reproduce: a LocalCluster with one worker process
per core (--workers), or an existing cluster (--scheduler ADDRESS).

The summary table, --csv (default DIR/summary.csv), has one row per run: its name, its
status, the swept values, then every quantity of ringbox analyze (a swept quantity of the
same name, such as tau, is the asked value; the run's own is <key>_summary). Summaries are
kept in DIR/summaries.json and redone only for run files that changed. --plot QTY:PARAM
(repeat it) draws a quantity of the table against a swept parameter, one line per
combination of the other swept values, with the errors of the mean as bars where the table
has <QTY>_err: DIR/<QTY>-vs-<PARAM>.png. --no-run tabulates and plots the files as they
are. examples/grid.toml is Tables 1 and 2 of the paper in miniature.
"""


def _plot_specs(specs, grid, grid_file: Path) -> list[tuple[str, str]]:
    """--plot QTY:PARAM entries as (quantity, parameter), or a RingboxError for a bad one."""
    from .paper.summary import KEYS

    out = []
    for spec in specs:
        quantity, sep, param = (x.strip() for x in spec.partition(":"))
        if not sep or not quantity or not param:
            raise RingboxError(f"--plot takes QTY:PARAM, a quantity of ringbox analyze and a "
                               f"swept parameter (vx_rms:{grid.params[0]}), got {spec!r}.")
        if quantity not in KEYS:
            raise RingboxError(f"--plot {spec}: {quantity!r} is not a quantity of ringbox "
                               f"analyze; they are {', '.join(KEYS)}.")
        if param not in grid.params:
            raise RingboxError(f"--plot {spec}: {param!r} is not a swept parameter of "
                               f"'{grid_file}'; they are {', '.join(grid.params)}.")
        out.append((quantity, param))
    return out


def _sweep_figure_path(out: Path, quantity: str, param: str) -> Path:
    return out / f"{quantity}-vs-{param}.png"


@cli.command("sweep", help=SWEEP_HELP)
@click.argument("grid_file", metavar="GRID.toml", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path),
              help="Directory of the run files (default runs/sweeps/<GRID's name>).")
@click.option("--workers", type=int,
              help="Worker processes of the LocalCluster (default: one per core).")
@click.option("--scheduler", metavar="ADDRESS",
              help="Address of a running dask scheduler (default: a LocalCluster here).")
@click.option("--plot", "plot_specs", multiple=True, metavar="QTY:PARAM",
              help="Draw quantity QTY of the table against swept parameter PARAM, "
                   "DIR/QTY-vs-PARAM.png (repeat it for more).")
@click.option("--csv", "csv_path", type=click.Path(dir_okay=False, path_type=Path),
              help="The summary table (default DIR/summary.csv).")
@click.option("--t-min", "t_min", type=float,
              help="Start of the equilibrium averages [orbits] (default: each run's "
                   "relaxation time of vx_rms, by MSER).")
@click.option("--no-run", "no_run", is_flag=True,
              help="Run nothing: tabulate and plot the run files as they are.")
def sweep_cmd(grid_file, out, workers, scheduler, plot_specs, csv_path, t_min, no_run):
    from .core.config import ConfigError
    from .tools import sweep as S

    if workers is not None and workers < 1:
        raise RingboxError(f"--workers must be at least 1, got {workers}.")
    if workers is not None and scheduler:
        raise RingboxError("--workers applies to the local cluster; not with --scheduler.")
    if t_min is not None and not (_is_number(t_min) and t_min >= 0):
        raise RingboxError(f"--t-min must be a number of orbits >= 0, got {t_min!r}.")
    try:
        grid = S.Grid.from_toml(grid_file)
    except ConfigError as e:
        raise RingboxError(str(e)) from None
    specs = _plot_specs(plot_specs, grid, grid_file)
    out = Path(out) if out is not None else S.DEFAULT_SWEEP_ROOT / grid_file.stem
    if out.exists() and not out.is_dir():
        raise RingboxError(f"--out '{out}' exists and is not a directory.")
    tasks = grid.tasks(out)
    try:
        before = {t.name: S.status(t.path, r.config) for t, r in zip(tasks, grid.runs,
                                                                      strict=True)}
    except ConfigError as e:  # MismatchError: a file of another configuration
        raise RingboxError(str(e)) from None
    if no_run and all(s == "missing" for s in before.values()):
        raise RingboxError(f"--no-run: none of the {len(tasks)} run files is in '{out}'; "
                           "nothing to tabulate.")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise RingboxError(f"Cannot create --out '{out}': {e.strerror or e}.") from None
    csv_path = Path(csv_path) if csv_path is not None else out / "summary.csv"
    _check_figure_output(csv_path, "--csv file", {".csv"})
    for quantity, param in specs:
        _check_figure_output(_sweep_figure_path(out, quantity, param), "figure")
    n_done = sum(s == "finished" for s in before.values())
    click.echo(f"ringbox {__version__}: {len(tasks)} runs of '{grid_file}' over "
               f"{', '.join(grid.params)} in {out}, {n_done} finished", err=True)
    failure = None
    if not no_run:
        try:
            done = S.sweep(tasks, scheduler=scheduler, n_workers=workers,
                           progress=f"ringbox sweep {grid_file.name}")
        except ConfigError as e:
            raise RingboxError(str(e)) from None
        except S.SweepError as e:
            failure = e  # the table of the others first
        else:
            click.echo(_made_line(done), err=True)
    show = sys.stderr.isatty()

    def progress(k, total):
        if show:
            click.echo(f"\ranalysing run {k}/{total}", err=True, nl=k == total)

    from .paper.summary import QUANTITIES, AnalysisError

    try:
        rows = S.summary_table(grid, out, t_min_orbits=t_min, progress=progress)
    except (AnalysisError, ConfigError) as e:
        raise RingboxError(str(e)) from None
    S.write_csv(rows, csv_path, S.table_columns(grid))
    click.echo(f"table:   {csv_path}")
    units = {key: unit for key, unit, _ in QUANTITIES}
    for quantity, param in specs:
        path = _sweep_figure_path(out, quantity, param)
        unit = units[quantity]
        try:
            fig = plots.draw_sweep(rows, S.summary_column(grid, quantity), param,
                                   others=[p for p in grid.params if p != param],
                                   ylabel=f"{quantity} [{unit}]" if unit else quantity,
                                   title=f"{grid_file.name}: {quantity} against {param}")
        except plots.CannotPlot as e:
            click.echo(f"ringbox: note: no figure of {quantity} against {param}: {e}.",
                       err=True)
            continue
        click.echo(f"figure:  {plots.save(fig, path)}")
    if failure is not None:
        raise RunFailed(f"{failure}.")
