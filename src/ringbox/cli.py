"""The ``ringbox`` command (DESIGN.md section 3): run, resume, plot, bench.

Every error a user can cause (a bad parameter, a missing or malformed file, an output that
exists) ends the program with status 2 and one line on stderr, ``ringbox: error: ...``, before
anything is written. Heavy modules (numba, h5py, matplotlib) are imported only by the commands
that need them, so ``--help`` and ``--version`` are quick.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import fields
from pathlib import Path

import click

from . import __version__

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

TWO_PI = 2.0 * math.pi

# The run of ``ringbox run`` with no arguments: Daisaka & Ida (1999), Table 3, first row
# (tau ~ 1.2, epsilon = 0.4, r_h / 2 r_p = 0.675, a 60 x 60 r_h box): wakes within a few orbits.
DEFAULT_RUN = {"n": 2460, "lx": 60.0, "ly": 60.0, "epsilon": 0.4, "rh_ratio": 0.675,
               "orbits": 10.0}
# Giving any of these (or a config file) replaces DEFAULT_RUN by RingConfig's own defaults.
PHYSICS_KEYS = ("tau", "n", "lx", "ly", "epsilon", "rh_ratio")


class RingboxError(click.ClickException):
    """A user error: reported as one line on stderr, exit status 2."""

    exit_code = 2


class _Group(click.Group):
    """Reports every click and ringbox error as ``ringbox: error: ...`` (status 2)."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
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

    Times you type are in orbits; run files are HDF5 (see the README for their layout).
    """


def main(argv=None):
    """Entry point of the ``ringbox`` script and of ``python -m ringbox``."""
    cli.main(args=argv, prog_name="ringbox")


# --- helpers --------------------------------------------------------------------------------


def _config_keys() -> list[str]:
    from .config import RingConfig

    return [f.name for f in fields(RingConfig) if f.init]


def _read_toml(path: Path) -> dict:
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise RingboxError(f"The config file '{path}' does not exist.") from None
    except (OSError, UnicodeDecodeError) as e:
        reason = getattr(e, "strerror", None) or str(e)
        raise RingboxError(f"Cannot read the config file '{path}': {reason}.") from None
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise RingboxError(f"The config file '{path}' is not valid TOML: {e}.") from None
    valid = _config_keys()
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
    """RingConfig inputs: DEFAULT_RUN or nothing, then the TOML's keys, then the flags given."""
    given = {k: v for k, v in flags.items() if v is not None}
    inputs = dict(DEFAULT_RUN) if _uses_default_run(config_file, flags) else {}
    if config_file is not None:
        inputs.update(_read_toml(config_file))
    inputs.update(given)
    return inputs


def _png_path(run_path: Path) -> Path:
    return run_path.with_suffix(".png")


def _open(path: Path):
    """The run file at path, or a RingboxError that says why it cannot be read."""
    from .runfile import open_run

    if not path.exists():
        raise RingboxError(f"The run file '{path}' does not exist.")
    if path.is_dir():
        raise RingboxError(f"'{path}' is a directory, not a run file.")
    try:
        return open_run(path)
    except (OSError, KeyError, ValueError, TypeError) as e:
        raise RingboxError(f"Cannot read '{path}' as a ringbox run file ({e}).") from None


def _r_p(config: dict) -> float:
    from .units import particle_radius

    return float(particle_radius(config["rh_ratio"]))


def _plot_snapshot(run, index: int, png: Path) -> Path:
    from . import plots

    snap = run.snapshot(index)
    cfg = run.config
    title = (f"tau = {cfg['tau']:.3g}, epsilon = {cfg['epsilon']:.3g}, "
             f"r_h/2r_p = {cfg['rh_ratio']:.3g}")
    return plots.plot_snapshot(snap.pos, cfg["lx"], cfg["ly"], _r_p(cfg), png, t=snap.t,
                               title=title)


def _summary(run, wall: float) -> str:
    import numpy as np

    cfg = run.config
    ts = run.timeseries
    t_end = run.snapshot_times[-1] if run.n_snapshots else 0.0
    text = (f"N = {cfg['n']}, tau = {cfg['tau']:.4g}, t = {t_end / TWO_PI:.4g} orbits, "
            f"wall time {wall:.1f} s")
    half = ts.t >= 0.5 * t_end if ts.n_rows else []
    if np.any(half):
        mean = float(np.mean(ts.vx_rms[half]))
        text += f", mean vx_rms of the second half = {mean:.4g} r_h Omega"
    return text


def _finish(path: Path, wall: float) -> None:
    """Picture of the final state next to the run file, and where everything is."""
    from .runfile import open_run

    run = open_run(path)
    png = _plot_snapshot(run, -1, _png_path(path))
    click.echo(f"run file: {path}")
    click.echo(f"picture:  {png}")
    click.echo(_summary(run, wall))


def _interrupted(path: Path) -> None:
    from .runfile import open_run

    where = "its last checkpoint"
    try:
        where = f"its last checkpoint, t = {open_run(path).checkpoint['t'] / TWO_PI:.4g} orbits"
    except Exception:  # noqa: BLE001 - the message is a courtesy; the exit status is what counts
        pass
    click.echo(f"\nringbox: interrupted; '{path}' holds the run up to {where}: continue with "
               f"'ringbox resume {path}'.", err=True)
    sys.exit(130)


# --- run ------------------------------------------------------------------------------------


_D = DEFAULT_RUN
RUN_HELP = f"""Run a simulation and write its run file (HDF5) and a picture of the end.

CONFIG.toml holds RingConfig keys (tau, epsilon, rh_ratio, lx, ly, n, seed, gravity,
collisions, integrator, orbits, sample_every, snapshot_every, checkpoint_every and the
numerical parameters); flags override its keys. Of n, tau, lx and ly give at most three: the
rest is derived (tau = n pi r_p^2 / (lx ly)).

\b
With no config file and none of --tau, --n, --lx, --ly, --epsilon,
--rh-ratio, this is the DEFAULT run, the first row of Daisaka & Ida
(1999) Table 3: n = {_D['n']}, lx = ly = {_D['lx']:g} r_h, epsilon = {_D['epsilon']},
rh_ratio = {_D['rh_ratio']} (tau ~ 1.2), {_D['orbits']:g} orbits: it shows wakes.
As soon as a config file or one of those physics flags is given,
whatever is not given takes RingConfig's defaults instead (tau = 0.4,
epsilon = 0.5, rh_ratio = 0.82, a 68.3 x 68.3 r_h box, 10 orbits).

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
@click.option("--gravity", type=click.Choice(["direct", "tree", "none"]),
              help="Self-gravity solver.")
@click.option("--collisions/--no-collisions", default=None, help="Inelastic collisions (on).")
@click.option("--integrator", type=click.Choice(["hermite", "sei"]), help="Integrator.")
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
    from .config import ConfigError, RingConfig

    inputs = _run_inputs(config_file, flags)
    is_default = _uses_default_run(config_file, flags)
    try:
        cfg = RingConfig(**inputs)
    except ConfigError as e:
        raise RingboxError(str(e)) from None

    from .runfile import default_output_path

    path = Path(output) if output is not None else default_output_path()
    if path.is_dir():
        raise RingboxError(f"--output '{path}' is a directory; give a file name.")
    if not path.parent.is_dir():
        raise RingboxError(f"The directory of --output '{path}' does not exist.")
    if _png_path(path) == path:
        raise RingboxError(f"--output '{path}' ends in .png, the picture's name; use .h5.")
    if path.exists() and not force:
        raise RingboxError(f"'{path}' exists; give --force to overwrite it, or another --output.")

    from .simulation import Simulation

    try:
        sim = Simulation(cfg)
    except ConfigError as e:
        raise RingboxError(str(e)) from None
    what = " (the default run: Daisaka & Ida 1999, Table 3, row 1)" if is_default else ""
    click.echo(f"ringbox {__version__}: N = {cfg.n}, tau = {cfg.tau:.4g}, epsilon = "
               f"{cfg.epsilon:g}, rh_ratio = {cfg.rh_ratio:g}, box {cfg.lx:g} x {cfg.ly:g} r_h, "
               f"{cfg.orbits:g} orbits{what} -> {path}")
    wall0 = time.perf_counter()
    try:
        sim.run(output=path, force=force, progress=True)
    except FileExistsError as e:
        raise RingboxError(f"{e}.") from None
    except KeyboardInterrupt:
        _interrupted(path)
    _finish(path, time.perf_counter() - wall0)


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
    from .config import ConfigError

    path = Path(run_file)
    run = _open(path)
    if run.checkpoint is None:
        raise RingboxError(f"'{path}' holds no checkpoint to resume from (it was stopped before "
                           "its first one); start the run again with 'ringbox run ... --force'.")
    target = run.config.get("orbits") if orbits is None else orbits
    if target is None:
        raise RingboxError(f"'{path}' does not say where the run ends; give --orbits.")
    if not (math.isfinite(target) and target > 0):
        raise RingboxError(f"--orbits must be a positive number, got {target!r}.")
    t = float(run.checkpoint["t"])
    t_end = target * TWO_PI
    if t >= t_end - 1e-9 * max(1.0, t_end):  # the slack Simulation.run allows its end
        click.echo(f"'{path}' already reached t = {t / TWO_PI:.6g} orbits (asked for "
                   f"{target:g}); nothing to do.")
        return

    from .simulation import Simulation

    try:
        sim = Simulation.resume(path)
    except ConfigError as e:
        raise RingboxError(str(e)) from None
    click.echo(f"ringbox {__version__}: resuming '{path}' (N = {sim.n}) from t = "
               f"{t / TWO_PI:.6g} to {target:g} orbits")
    wall0 = time.perf_counter()
    try:
        sim.run(orbits=target, progress=True)
    except ConfigError as e:
        raise RingboxError(str(e)) from None
    except KeyboardInterrupt:
        _interrupted(path)
    _finish(path, time.perf_counter() - wall0)


# --- plot -----------------------------------------------------------------------------------


@cli.command("plot")
@click.argument("run_file", metavar="RUN.h5", type=click.Path(path_type=Path))
@click.option("--kind", type=click.Choice(["snapshot", "timeseries", "all"]), default="all",
              show_default=True, help="Which figure(s).")
@click.option("--snapshot", "index", type=int, default=-1, show_default=True,
              help="Snapshot index for --kind snapshot (negative counts from the end).")
@click.option("--output", "-o", type=click.Path(dir_okay=False, path_type=Path),
              help="PNG to write (one figure only; default RUN-snapshot-NNNNNN.png, "
                   "RUN-timeseries.png).")
def plot_cmd(run_file, kind, index, output):
    """PNG figures of a run: a face-on/edge-on snapshot, the velocity dispersions in time."""
    if output is not None and kind == "all":
        raise RingboxError("--output names one file; give --kind snapshot or --kind timeseries.")
    if output is not None and not output.parent.is_dir():
        raise RingboxError(f"The directory of --output '{output}' does not exist.")
    path = Path(run_file)
    run = _open(path)
    written = []
    if kind in ("snapshot", "all"):
        k = run.n_snapshots
        if not -k <= index < k:
            raise RingboxError(f"'{path}' has {k} snapshots; --snapshot must be in "
                               f"[{-k}, {k - 1}], got {index}.")
        i = index % k
        png = output or path.with_name(f"{path.stem}-snapshot-{i:06d}.png")
        written.append(_plot_snapshot(run, i, png))
    if kind in ("timeseries", "all"):
        from . import plots

        ts = run.timeseries
        if ts.n_rows == 0:
            raise RingboxError(f"'{path}' has no timeseries rows yet.")
        png = output or path.with_name(f"{path.stem}-timeseries.png")
        written.append(plots.plot_timeseries(ts.t, ts.vx_rms, png, vy_rms=ts.get("vy_rms"),
                                             vz_rms=ts.get("vz_rms")))
    for png in written:
        click.echo(f"picture: {png}")


# --- bench ----------------------------------------------------------------------------------


@cli.command("bench")
@click.option("--quick", is_flag=True, help="A short version (seconds, not minutes).")
def bench_cmd(quick):
    """Time the kernels and the integrator and print a table."""
    try:
        from . import bench
    except ModuleNotFoundError as e:
        if e.name != f"{__package__}.bench":
            raise
        raise RingboxError("ringbox bench is not available in this version.") from None
    bench.main(quick=quick)
