# SPDX-License-Identifier: BSD-3-Clause
"""The ``symfilter`` command line: a thin layer over the registry, chains and batch runner."""

from __future__ import annotations

import functools
import json
import math
import stat
import sys
from pathlib import Path

import click

from symfilter.cli.options import to_click
from symfilter.plugin import registry
from symfilter.plugin.batch import DEFAULT_TIMEOUT
from symfilter.plugin.io import DEFAULT_MAX_FILE_MB, DEFAULT_MAX_POINTS, INTRINSICS
from symfilter.plugin.mlx import ChainError, read_mlx, write_mlx

EXIT_SOME_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 1, 2, 130


def _fail(message: str) -> None:
    click.echo(f"symfilter: error: {message}", err=True)
    sys.exit(EXIT_USAGE)


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(package_name="symfilter")
def main():
    """Complete single-view depth scans into whole 3D objects by reflective symmetry.

    Filters compose in MeshLab filter scripts (.mlx) next to MeshLab's own filters.
    Start with `symfilter filters`, then `symfilter run CHAIN.mlx SCANS/`.
    """


def _parse_intrinsics(ctx, param, value):
    """``FX,FY,CX,CY`` (four positive pixel values) as a dict, or None."""
    if value is None:
        return None
    parts = value.replace(" ", "").split(",")
    try:
        numbers = [float(part) for part in parts]
    except ValueError:
        numbers = []
    if (len(numbers) != len(INTRINSICS) or not all(math.isfinite(x) for x in numbers)
            or not min(numbers[:2]) > 0):
        raise click.BadParameter(f"{value!r}: give four numbers FX,FY,CX,CY in pixels (focal lengths positive), "
                                 "e.g. 525,525,319.5,239.5")
    return dict(zip(INTRINSICS, numbers))


def _positive_finite(ctx, param, value):
    if value is not None and not (math.isfinite(value) and value > 0):
        raise click.BadParameter(f"{value!r}: give a positive number, e.g. 1000 (millimetres) or 5000 (TUM)")
    return value


@main.command(epilog="Exit status: 0 all scans ok (or up to date), 1 some scans failed (the others are "
                     "written), 2 bad chain or usage (nothing is run), 130 interrupted by SIGINT, SIGTERM "
                     "or SIGHUP (finished scans are kept, nothing half-written is left).")
@click.argument("chain_file", metavar="CHAIN", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("inputs", metavar="INPUT...", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("symfilter-out"), show_default=True, help="Folder for the results.")
@click.option("-j", "--jobs", type=click.IntRange(1, 256), default=1, show_default=True,
              help="Worker processes (at most one per scan and per CPU); with --dask local, the LocalCluster's.")
@click.option("--dask", "dask_address", metavar="ADDRESS",
              help="Run the scans on a dask.distributed cluster: a scheduler address (tcp://HOST:8786) or "
                   "`local` (a LocalCluster of --jobs processes). Same outputs as without; inputs and -o must be "
                   "on a file system the workers share, at the same path. Needs `pip install 'symfilter[dask]'`.")
@click.option("--timeout", type=click.FloatRange(min=0), default=DEFAULT_TIMEOUT, show_default=True,
              help="Seconds one scan may take before its worker is stopped and the scan fails (0: no limit).")
@click.option("--resume", is_flag=True,
              help="Skip scans whose complete outputs record the same input and chain (SHA-256); run the rest.")
@click.option("--reproducible", is_flag=True,
              help="Leave timings out of the JSON reports, so every output is byte-identical across runs.")
@click.option("--max-file-mb", type=click.FloatRange(min=0.001), default=DEFAULT_MAX_FILE_MB, show_default=True,
              help="Refuse input files larger than this.")
@click.option("--max-points", type=click.IntRange(min=1), default=DEFAULT_MAX_POINTS, show_default=True,
              help="Refuse scans with more points than this.")
@click.option("--intrinsics", metavar="FX,FY,CX,CY", callback=_parse_intrinsics,
              help="Pinhole intrinsics of depth images, in pixels, over any camera_params.json; with them every "
                   "16-bit greyscale PNG but NAME-color.png is a depth image (a TUM depth/ folder; 8-bit PNGs "
                   "found in folders are passed over).")
@click.option("--depth-scale", type=float, callback=_positive_finite, metavar="UNITS",
              help="Depth image units per metre, over camera_params.json: 1000 for millimetres (RealSense, "
                   "Kinect; the default), 5000 for TUM.")
def run(chain_file, inputs, out_dir, jobs, dask_address, timeout, resume, reproducible, max_file_mb, max_points,
        intrinsics, depth_scale):
    """Apply the filter script CHAIN (.mlx) to every scan in INPUT (files and/or folders).

    For each scan STEM it writes OUT/STEM.ply (all final layers merged, with `object` and
    `synthesized` vertex properties), OUT/STEM.mlp + OUT/STEM/NN-LAYER.ply (a MeshLab project of
    every layer) and OUT/STEM.json (per filter: parameters, seconds, layers, what it found; the
    input's and chain's SHA-256). The four appear together or not at all. STEM is the file's
    stem; scans sharing a stem get `-` and 8 hex digits of their path. Each scan runs in a worker
    process: a crash, a hang (--timeout) or a killed worker fails that scan only.
    """
    from symfilter.plugin.batch import BatchInterrupted, discover, run_batch, summary_table

    chain = _read_chain(chain_file)
    _warn_changes(chain_file, chain)
    missing = [str(p) for p in inputs if not p.exists()]
    if missing:
        _fail(f"no such input: {', '.join(missing)}")
    special = [p for p in inputs if not p.is_dir() and not p.is_file()]
    if special:
        _fail(f"{special[0]}: not a regular file or folder ({_file_kind(special[0])}); give scans as files")
    camera = {**(intrinsics or {}), **({} if depth_scale is None else {"depth_scale": depth_scale})} or None
    paths = discover(inputs, camera)
    if not paths:
        _fail(f"no scans found in {', '.join(map(str, inputs))} (known extensions: ply pcd xyz pts obj off stl e57 ..., "
              "and NAME-depth.png beside a camera_params.json, or any PNG with --intrinsics)")
    executor = _dask_executor(dask_address, jobs, len(paths)) if dask_address is not None else None
    try:
        outcomes = run_batch(chain, paths, out_dir, jobs=jobs, timeout=timeout, resume=resume, executor=executor,
                             reproducible=reproducible, max_file_mb=max_file_mb, max_points=max_points,
                             camera=camera)
    except ValueError as error:
        _fail(str(error))
    except BatchInterrupted as interrupt:
        if interrupt.outcomes:
            click.echo(summary_table(interrupt.outcomes))
        click.echo(f"symfilter: {interrupt}; {len(interrupt.outcomes)} of {len(paths)} scans finished, "
                   f"their results are in {out_dir}/", err=True)
        sys.exit(EXIT_INTERRUPTED)
    except KeyboardInterrupt:  # before the workers started: nothing was written
        click.echo("symfilter: interrupted by SIGINT; no scan started", err=True)
        sys.exit(EXIT_INTERRUPTED)
    finally:
        if executor is not None:
            executor.close()
    click.echo(summary_table(outcomes))
    _record_failures(out_dir, outcomes)
    click.echo(f"results in {out_dir}/")
    if not all(o.ok for o in outcomes):
        sys.exit(EXIT_SOME_FAILED)


def _read_chain(chain_file: Path):
    """The validated chain, its order checked against the filters' declared contracts; exit 2 with
    one line naming the file, the filter and what it lacks, before any scan is read."""
    from symfilter.plugin.engine import ContractError, Engine

    try:
        chain = read_mlx(chain_file)
        Engine(chain).check()
    except ChainError as error:
        _fail(str(error))
    except ContractError as error:
        _fail(f"{chain.source}: {error}")
    return chain


def _dask_executor(address: str, jobs: int, scans: int):
    """Connect to the cluster before anything is written: a missing dask or scheduler exits 2."""
    from symfilter.plugin.cluster import ClusterUnavailable, DaskExecutor

    if address != "local" and click.get_current_context().get_parameter_source("jobs").name != "DEFAULT":
        _fail(f"--jobs is for local workers and --dask local; the cluster at {address} has its own workers")
    try:
        return DaskExecutor.connect(address, workers=min(jobs, scans))
    except ClusterUnavailable as error:
        _fail(str(error))


def _file_kind(path: Path) -> str:
    mode = path.stat().st_mode
    for test, kind in ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return kind
    return "a special file"


@main.command("filters")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable catalogue.")
@click.option("--meshlab/--no-meshlab", default=True, show_default=True,
              help="Also list the MeshLab built-ins available through pymeshlab.")
def list_filters(as_json, meshlab):
    """List symfilter's filters and the MeshLab built-ins a chain can use."""
    from symfilter.plugin import meshlab as bridge

    ours = [spec.to_dict() for spec in registry.specs()]
    builtins = bridge.python_to_gui() if meshlab else {}
    if as_json:
        click.echo(json.dumps({"symfilter": ours, "meshlab": [{"label": gui, "python_name": py}
                                                              for py, gui in builtins.items()]}, indent=1))
        return
    click.echo(f"symfilter filters ({len(ours)}):")
    width = max(len(s["name"]) for s in ours)
    for spec in ours:
        click.echo(f"  {spec['name']:<{width}}  {spec['label']!r} [{spec['category']}]  {spec['summary']}")
    if meshlab:
        click.echo(f"\nMeshLab built-ins through pymeshlab ({len(builtins)}), by the GUI name .mlx files use:")
        for py, gui in sorted(builtins.items(), key=lambda item: item[1].lower()):
            click.echo(f"  {gui}  ({py})")
    click.echo("\n`symfilter describe NAME` shows a filter's parameters.")


@main.command()
@click.argument("name")
def describe(name):
    """Show one filter: label, category, parameters with defaults, ranges and units."""
    from symfilter.plugin import meshlab as bridge

    spec = registry.find(name)
    if spec is not None:
        click.echo(f"{spec.name}  ({spec.label!r} in .mlx, {spec.python_name}() in Python)  [{spec.category}]")
        click.echo(f"  {spec.summary}\n\nparameters:")
        for p in spec.params:
            info = p.to_dict()
            extra = f" range [{p.range[0]:g}, {p.range[1]:g}]" if p.range else ""
            extra += f" one of {list(p.choices)}" if p.choices else ""
            unit = f" [{p.unit}]" if p.unit else ""
            click.echo(f"  --{p.name.replace('_', '-')}  {info['type']} = {info['default']}{extra}{unit}\n      {p.doc}")
        if not spec.params:
            click.echo("  (none)")
        flow = [(title, keys) for title, keys in (
            ("requires", spec.contract.requires), ("uses when present", spec.contract.uses),
            ("provides", spec.contract.provides), ("provides when found", spec.contract.may_provide)) if keys]
        if flow:
            click.echo("\ndata flow:")
            for title, keys in flow:
                click.echo(f"  {title}: {' '.join(keys)}")
        return
    python_name = bridge.find_builtin(name)
    if python_name is None:
        _fail(str(registry.UnknownFilter(f"unknown filter {name!r}; see `symfilter filters`")))
    click.echo(f"{bridge.python_to_gui()[python_name]!r}  MeshLab built-in (pymeshlab {python_name})")
    click.echo("parameters (pymeshlab name = default on a unit cube):")
    for key, value in bridge.builtin_defaults(python_name).items():
        click.echo(f"  {key} = {value!r}")


@main.command()
@click.argument("chain_file", metavar="CHAIN", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--upgrade", is_flag=True,
              help="Translate a script of an older MeshLab release (renamed filters and parameters, "
                   "<xmlfilter>/<xmlparam>, removed parameters) to today's forms and list every change.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              help="With --upgrade: write the modern script here (without it, only the changes are listed).")
def check(chain_file, upgrade, output):
    """Validate a filter script without running it; print its steps."""
    from symfilter.plugin.mlx import upgrade_mlx_file

    if output is not None and not upgrade:
        _fail("-o is for --upgrade: `symfilter check --upgrade OLD.mlx -o NEW.mlx`")
    try:
        if upgrade:
            changes = upgrade_mlx_file(chain_file, output) if output is not None else _upgrade_changes(chain_file)
            for change in changes:
                click.echo(f"{chain_file}: {change}")
            if output is not None:
                click.echo(f"{output}: written, {len(changes)} change(s)")
        chain = _read_chain(output if upgrade and output is not None else chain_file)
    except ChainError as error:
        _fail(str(error))
    except OSError as error:
        _fail(f"{output}: cannot write: {error.strerror or error}")
    if not upgrade:
        _warn_changes(chain_file, chain)
    for index, step in enumerate(chain.steps, start=1):
        click.echo(f"{index}. {step.label} ({step.name})")
    click.echo(f"{chain_file}: ok, {len(chain)} filters")


@main.group(chain=True, invoke_without_command=False)
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              help="Write the .mlx here (default: print it).")
def chain(output):
    """Build a filter script from chained filters, e.g.

    symfilter chain -o c.mlx voxelize --voxel-size 2% add-noise --seed 3
    """


@chain.result_callback()
def _write_chain(steps, output):
    text = write_mlx(steps)
    if output is None:
        click.echo(text, nl=False)
    else:
        from symfilter.plugin.io import atomic_write

        try:
            atomic_write(output, text)
        except OSError as error:
            blocking = next((p for p in output.parents if p.exists() and not p.is_dir()), None)
            _fail(f"cannot write {output}: " + (f"{blocking} is a file, not a folder" if blocking
                                                 else str(error.strerror or error)))
        click.echo(f"wrote {output} ({len(steps)} filters)", err=True)


def _bind(spec, **args):
    from symfilter.plugin.params import ParamError

    try:
        return spec.bind(**args)
    except ParamError as error:  # a value the option's type lets through (nan): one line, exit 2
        _fail(str(error))


for _spec in registry.specs():
    chain.add_command(click.Command(_spec.name, params=[to_click(p) for p in _spec.params],
                                    help=_spec.summary, callback=functools.partial(_bind, _spec)))


@main.command()
@click.argument("out_dir", metavar="OUT", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--html", "html_path", is_flag=False, flag_value="", default=None, metavar="[REPORT.html]",
              help="Also write one self-contained HTML page with pictures of every result (default OUT/report.html).")
@click.option("--no-images", is_flag=True, help="With --html: numbers only (huge folders).")
@click.option("--jobs", "-j", type=click.IntRange(1, 64), default=1, show_default=True,
              help="With --html: processes drawing the pictures.")
def report(out_dir, html_path, no_images, jobs):
    """Summarize the JSON reports of a `symfilter run` folder: one row per scan and object.

    With --html, also a page to look at: per scan the result from the camera, from behind and from
    the side (observed grey, synthesized red, the table faint, kept mirror planes translucent), its
    numbers and the evidence of every judged plane; failed scans and scans with no symmetry apart."""
    rows = [("scan", "layer", "in", "out", "planes", "corners", "candidates", "accepted", "seconds per stage")]
    bad = 0
    for path in sorted(out_dir.glob("*.json")):
        if not path.with_suffix(".ply").is_file():
            continue  # an incomplete output set (an older version's interrupted run): not a result
        try:
            rows += _report_rows(path)
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError) as error:
            reason = "invalid JSON" if isinstance(error, ValueError) else \
                "not an object" if isinstance(error, _NotAnObject) else f"{type(error).__name__}: {error}"
            click.echo(f"symfilter: error: {path}: not a symfilter report ({reason})", err=True)
            bad += 1
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    for row in rows:
        click.echo("  ".join(cell.ljust(w) for cell, w in zip(row, widths)) + "  " + row[-1])
    if html_path is not None:
        from symfilter.plugin.html_report import write_report

        try:
            page = write_report(out_dir, html_path or None, images=not no_images, jobs=jobs)
        except OSError as error:
            _fail(f"{html_path or out_dir / 'report.html'}: cannot write the page: {error.strerror or error}")
        click.echo(f"wrote {page}")
    if bad:
        sys.exit(EXIT_SOME_FAILED)


def _record_failures(out_dir: Path, outcomes) -> None:
    """The run's failed scans in ``OUT/.symfilter-failures.json`` (the HTML report lists them; gone
    when none failed); a folder the batch could not write keeps its failures on the terminal only."""
    from symfilter.plugin.html_report import FAILURES_FILE
    from symfilter.plugin.io import atomic_write

    failed = [{"input": o.path, "stem": o.stem, "message": o.message} for o in outcomes if not o.ok]
    record = Path(out_dir) / FAILURES_FILE
    data = (json.dumps(failed, indent=1) + "\n").encode()
    try:
        if not failed:
            record.unlink(missing_ok=True)
        elif not (record.is_file() and record.read_bytes() == data):  # a rerun that changes nothing writes nothing
            atomic_write(record, data)
    except OSError:
        pass


def _warn_changes(chain_file: Path, chain) -> None:
    """What reading an older MeshLab script translated or dropped, one warning line each."""
    for change in getattr(chain, "changes", ()):
        click.echo(f"symfilter: warning: {chain_file}: {change}", err=True)


def _upgrade_changes(chain_file: Path) -> list[str]:
    """What ``check --upgrade`` would change, without writing anything."""
    import tempfile

    from symfilter.plugin.mlx import upgrade_mlx_file

    with tempfile.TemporaryDirectory() as scratch:
        return upgrade_mlx_file(chain_file, Path(scratch) / "upgraded.mlx")


class _NotAnObject(TypeError):
    pass


def _report_rows(path: Path) -> list[tuple[str, ...]]:
    rows = []
    data = json.loads(path.read_text())
    if not isinstance(data, dict):
        raise _NotAnObject()
    per_layer: dict[str, dict] = {}
    for entry in data.get("filters", []):
        for item in entry.get("explain", []):
            info = per_layer.setdefault(item.get("layer", "?"), {})
            if entry["filter"] == "split-planes":
                info["planes"] = len(item.get("planes", []))
            if entry["filter"] == "make-corners":
                info["corners"] = item.get("corners", 0)
            if entry["filter"] == "mirror-complete":
                info.update(candidates=len(item.get("candidates", [])), accepted=len(item.get("accepted", [])),
                            points_out=item.get("points_out"))
            if entry["filter"] == "symmetry-complete":
                rotated = bool(item.get("rotation", {}).get("accepted"))
                info.update(candidates=item.get("candidates", "-"), points_out=item.get("points_out"),
                            points_in=item.get("points_in"),
                            accepted=f"{len(item.get('accepted', []))}" + (" + axis" if rotated else ""))
    stages = " ".join(f"{e['filter']}={e['seconds']:.3f}" for e in data.get("filters", []) if "seconds" in e)
    for layer, info in sorted(per_layer.items()) or [("-", {})]:
        rows.append((path.stem, layer, str(info.get("points_in", data.get("points_in", ""))),
                     str(info.get("points_out", data.get("points_out", ""))),
                     str(info.get("planes", "-")), str(info.get("corners", "-")), str(info.get("candidates", "-")),
                     str(info.get("accepted", "-")), stages))
        stages = ""
    return rows


from symfilter.cli import measure as _measure  # noqa: E402,F401  (registers `scan` and `eval`)
