"""The `biped-workbench` command line."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from robot_description import (
    BipedWorkbenchError,
    default_parameters,
    generate_urdf,
    load_parameters,
)
from server import __version__

# Scene processes `serve` starts: one per core, at most two (each idles at about 330 MiB).
SCENE_PROCESSES = max(1, min(2, os.cpu_count() or 1))


def freeze_startup_objects() -> None:
    """Solve the default walk once, then keep what exists from the collector's full scans.

    Under a class's load the cyclic garbage collector's full collections paused every
    thread for 70–250 ms each, about ten times a minute, scanning the libraries' objects
    (pinocchio, numba, viser, pydantic, …) that live as long as the process: those pauses
    were the slowest edits. Frozen objects are never scanned (nor freed, which they would
    not be anyway); the warm-up solve loads the compiled kernels and the default robot's
    models first, so they are frozen too and the first student does not wait for them.
    """
    import gc

    from server.gait_spec import default_gait
    from server.scene import SCENE_RATE_HZ
    from server.solver import solve_gait

    solve_gait(default_parameters(), default_gait(), SCENE_RATE_HZ)
    gc.collect()
    gc.freeze()


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from server.api import create_app
    from server.scene_processes import SceneProcesses

    # The scene's own servers bind the same host as the page (they are relayed at /viser/).
    scenes = SceneProcesses(args.host, SCENE_PROCESSES)
    app = create_app(scene_ports=scenes.ports)
    freeze_startup_objects()
    shown_host = "localhost" if args.host in ("127.0.0.1", "localhost") else args.host
    print(f"Biped Workbench {__version__}: open http://{shown_host}:{args.port}/", flush=True)
    try:
        # viser's batches are zstd-compressed already: deflating them again costs the relay
        # more CPU than anything else under a classroom's load.
        uvicorn.run(
            app, host=args.host, port=args.port, log_level="warning", ws_per_message_deflate=False
        )
    finally:
        scenes.stop()
    return 0


def _urdf(args: argparse.Namespace) -> int:
    params = load_parameters(args.params) if args.params else default_parameters()
    description = generate_urdf(params)
    if args.output:
        description.write(args.output)
        print(
            f"wrote {args.output} and {len(description.meshes)} meshes under "
            f"{Path(args.output).parent / description.mesh_prefix}",
            file=sys.stderr,
        )
    else:
        sys.stdout.write(description.urdf_xml)
    return 0


def _setpoints(args: argparse.Namespace) -> int:
    from server.gait_spec import default_gait, load_gait
    from server.setpoints import to_c_header, to_csv, walk_setpoint_table

    spec = load_gait(args.gait) if args.gait else default_gait()
    table = walk_setpoint_table(default_parameters(), spec, args.period_ms, args.method)
    text = to_c_header(table) if args.format == "c" else to_csv(table)
    flash = table.flash
    if flash.warning:
        print(f"biped-workbench: warning: {flash.warning}", file=sys.stderr)
    if args.output:
        Path(args.output).write_text(text, encoding="utf-8")
        print(
            f"wrote {args.output}: {table.entries} setpoints per joint every {args.period_ms:g} ms "
            f"({args.method}), {flash.bytes_per_joint} B per joint table",
            file=sys.stderr,
        )
    else:
        sys.stdout.write(text)
    return 0


def _progress_bar(done: int, total: int, name: str) -> None:
    width = 30
    filled = width * done // total
    end = "\n" if done == total else ""
    print(
        f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {name:<48}",
        end=end,
        file=sys.stderr,
        flush=True,
    )


def _figures(args: argparse.Namespace) -> int:
    import time

    from server.figures import write_figures
    from server.gait_spec import default_gait, load_gait

    params = load_parameters(args.params) if args.params else default_parameters()
    spec = load_gait(args.gait) if args.gait else default_gait()
    start = time.perf_counter()
    written = write_figures(params, spec, args.output, progress=_progress_bar)
    print(
        f"wrote {len(written)} figures under {args.output} in {time.perf_counter() - start:.1f} s",
        file=sys.stderr,
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="biped-workbench",
        description="Workbench for the 7-DOF biped of Li (2007). Without a command: serve.",
    )
    parser.add_argument("--version", action="version", version=__version__)
    commands = parser.add_subparsers(dest="command")

    serve = commands.add_parser("serve", help="start the workbench and print the URL to open")
    serve.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    serve.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    serve.set_defaults(run=_serve)

    urdf = commands.add_parser("urdf", help="write the URDF generated from the parameter table")
    urdf.add_argument(
        "-o", "--output", help="URDF file to write (meshes go beside it); default stdout"
    )
    urdf.add_argument(
        "--params", help="parameter table (TOML or JSON); default: the thesis's robot"
    )
    urdf.set_defaults(run=_urdf)

    table = commands.add_parser(
        "setpoints", help="write the setpoint table for the joint controllers"
    )
    table.add_argument("-o", "--output", help="file to write; default stdout")
    table.add_argument("--gait", help="gait specification (TOML or JSON); default: Table 4-1")
    table.add_argument(
        "--period-ms", type=float, default=20.0, help="setpoint period in ms (default 20)"
    )
    table.add_argument(
        "--method",
        choices=("round", "floor", "ceil"),
        default="round",
        help="sampling method of equations (6.1.1)-(6.1.3) (default round)",
    )
    table.add_argument(
        "--format", choices=("csv", "c"), default="csv", help="CSV or AVR C header (default csv)"
    )
    table.set_defaults(run=_setpoints)

    figures = commands.add_parser(
        "figures", help="render the thesis's figures from the live model as PNG files"
    )
    figures.add_argument("-o", "--output", required=True, help="directory to write the PNGs to")
    figures.add_argument(
        "--params", help="parameter table (TOML or JSON); default: the thesis's robot"
    )
    figures.add_argument("--gait", help="gait specification (TOML or JSON); default: Table 4-1")
    figures.set_defaults(run=_figures)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        args = parser.parse_args(["serve", *(argv or [])])
    try:
        return args.run(args)
    except BipedWorkbenchError as error:
        print(f"biped-workbench: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"biped-workbench: {error}", file=sys.stderr)
        return 2
    except UnicodeDecodeError as error:
        # A binary file given as a table or gait: refused as data, never interpreted.
        print(f"biped-workbench: not a UTF-8 text file (JSON or TOML): {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
