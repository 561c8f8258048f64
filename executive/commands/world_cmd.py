"""``navexec world``: generate simulator worlds with a QR tour (:mod:`hardware.sim.worldgen`).

Sub-commands:

* ``generate --kind office|warehouse|corridors --seed N --out DIR [--force]``: draw a
  building from the seed and write ``<kind>_<seed>_map.pgm/.yaml``, the world
  ``<kind>_<seed>.yaml`` and the mission ``<kind>_<seed>_mission.yaml`` into DIR (the
  same kind and seed give the same bytes).
* ``from-map MAP.yaml --seed N --out DIR [--name NAME] [--goals K] [--people K]
  [--min-leg M] [--image pgm|png] [--force]``: the same tour, people and obstacles on
  an existing map_server map, copied into DIR as ``<NAME>_map.*`` (NAME defaults to
  the map's name and the seed; ``--image`` re-encodes the copy, e.g. a 1-2 MB PGM of a
  building as a 30-45 KB PNG with the same cells; ``--min-leg`` spreads the tour over
  a large building).

Both print the files written and a one-line summary, and exit 0; bad input (an
output folder that is a file, a map that does not load, a map without room for the
tour, a file that cannot be written) exits 2 with one message. Files shipped under
the repository's ``missions/`` folder are not overwritten without ``--force``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

EXIT_OK = 0
EXIT_BAD_INPUT = 2

#: :data:`hardware.sim.worldgen.KINDS` and the width ranges, repeated here so that
#: building the parser does not import the generator (a test checks they agree).
KINDS = ("office", "warehouse", "corridors")
CORRIDOR_WIDTH = (1.1, 3.0)
DOOR_WIDTH = (0.8, 1.6)
#: :data:`hardware.sim.worldgen.MIN_LEG` and :data:`~hardware.sim.worldgen.MAX_LEG`, m.
MIN_LEG = 4.0
MAX_LEG = 20.0
#: ``from-map --image`` formats (:data:`hardware.sim.worldgen.IMAGE_SUFFIXES`).
IMAGES = ("pgm", "png")


def guard_outputs(paths: tuple[Path, ...], force: bool) -> None:
    """Check that every output file can be written (:func:`nav_stack.outputs.
    check_output_path`) and is not a shipped file under ``missions/`` (unless ``force``)."""
    from navexec import missions
    from navexec.nav_stack.errors import InputError
    from navexec.nav_stack.outputs import check_output_path

    root = missions.ROOT.resolve()
    for p in paths:
        check_output_path(p, "--out")
        rp = p.resolve()
        if not force and rp.exists() and rp.is_relative_to(root):
            raise InputError(
                f"--out {p}: is a shipped file under {root}; refusing to overwrite it "
                "(use --force)"
            )


def _out_dir(text: str) -> Path:
    from navexec.nav_stack.errors import InputError

    if str(text) == "":
        raise InputError("--out: the path is empty")
    if "\x00" in text:
        raise InputError(f"--out {text!r}: not a usable folder name: a NUL byte")
    out = Path(text)
    try:
        if out.exists() and not out.is_dir():
            raise InputError(f"--out {out}: is a file, not a folder")
    except (OSError, ValueError) as exc:  # a NUL byte, a name too long, ...
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise InputError(f"--out {text!r}: not a usable folder name: {why}") from None
    return out


def _report(result: Any) -> None:
    for p in result.paths:
        print(f"wrote {p}")
    print(result.describe())
    for note in result.notes:
        print(f"note: {note}")


def run_generate(args: argparse.Namespace) -> int:
    """``world generate``: draw a building and write its map, world and mission."""
    from navexec.hardware.sim import worldgen

    out = _out_dir(args.out)
    name = f"{args.kind}_{args.seed}"
    if out.is_dir():
        guard_outputs(worldgen.output_paths(out, name), args.force)
    result = worldgen.generate(args.kind, args.seed, out)
    _report(result)
    return EXIT_OK


def run_from_map(args: argparse.Namespace) -> int:
    """``world from-map``: a tour, people and obstacles on an existing map."""
    from navexec.hardware.sim import worldgen
    from navexec.nav_stack.errors import InputError
    from navexec.nav_stack.maps import load_map, read_map_yaml

    out = _out_dir(args.out)
    if not 1 <= args.goals <= 20:
        raise InputError(f"--goals: must be in [1, 20], got {args.goals}")
    if not 0 <= args.people <= 10:
        raise InputError(f"--people: must be in [0, 10], got {args.people}")
    if not 0.0 <= args.min_leg <= MAX_LEG:
        raise InputError(f"--min-leg: must be in [0, {MAX_LEG:g}] m, got {args.min_leg:g}")
    map_yaml = Path(args.map)
    meta = read_map_yaml(map_yaml)  # MapError (exit 2) names the file and the problem
    load_map(meta)
    name = worldgen.check_name(args.name or f"{map_yaml.stem}_{args.seed}")
    image = None if args.image is None else f".{args.image}"
    suffix = worldgen.map_image_suffix(meta, image)
    paths = worldgen.output_paths(out, name, suffix)
    sources = {map_yaml.resolve(), meta.image.resolve()}
    for p in paths:
        if p.resolve() in sources:
            raise InputError(f"--out {p}: would overwrite the input map; choose another "
                             "--name or --out")
    if out.is_dir():
        guard_outputs(paths, args.force)
    result = worldgen.from_map(map_yaml, args.seed, out, name, n_goals=args.goals,
                               n_people=args.people, min_leg=args.min_leg,
                               image_suffix=image)
    _report(result)
    return EXIT_OK


def register(subparsers: Any) -> None:
    """Add ``world generate`` and ``world from-map`` to the ``navexec`` command line."""
    parser = subparsers.add_parser(
        "world",
        help="generate simulator worlds with a QR tour (office, warehouse, corridors)",
        description="Generate reproducible simulator worlds (map, world, QR-tour mission) "
        f"or put a tour on an existing map. Corridors {CORRIDOR_WIDTH[0]}-{CORRIDOR_WIDTH[1]}"
        f" m wide, doors {DOOR_WIDTH[0]}-{DOOR_WIDTH[1]} m (hardware/sim/worldgen.py).",
    )
    sub = parser.add_subparsers(dest="world_command", metavar="WORLD_COMMAND")

    g = sub.add_parser("generate", help="draw a building from a seed and write its files",
                       description="Draw an office, warehouse or corridor network from a seed "
                       "and write <kind>_<seed>_map.pgm/.yaml, <kind>_<seed>.yaml (the world) "
                       "and <kind>_<seed>_mission.yaml (a QR tour) into DIR.")
    g.add_argument("--kind", required=True, choices=KINDS, help="the kind of building")
    g.add_argument("--seed", required=True, type=int, help="seed (the same seed: the same files)")
    g.add_argument("--out", required=True, metavar="DIR", help="folder to write into")
    g.add_argument("--force", action="store_true",
                   help="overwrite files shipped under missions/")
    g.set_defaults(func=run_generate)

    m = sub.add_parser("from-map", help="a QR tour, people and obstacles on an existing map",
                       description="Choose a QR tour the robot can drive, people and unmapped "
                       "obstacles on a map_server map, and write the map (copied), the world "
                       "and the mission into DIR.")
    m.add_argument("map", metavar="MAP.yaml", help="map_server YAML file")
    m.add_argument("--seed", required=True, type=int, help="seed of the choices")
    m.add_argument("--out", required=True, metavar="DIR", help="folder to write into")
    m.add_argument("--name", help="name of the files (default: the map's name and the seed)")
    m.add_argument("--goals", type=int, default=4, help="goal poses of the tour (default 4)")
    m.add_argument("--people", type=int, default=2, help="people walking (default 2)")
    m.add_argument("--min-leg", type=float, default=MIN_LEG, metavar="M",
                   help=f"least straight-line distance between consecutive poses, m "
                   f"(default {MIN_LEG:g}; at most {MAX_LEG:g}, the longest drive of a leg)")
    m.add_argument("--image", choices=IMAGES,
                   help="image format of the copied map (default: the input's); png "
                   "re-encodes an 8-bit grayscale map with the same cells, far smaller")
    m.add_argument("--force", action="store_true",
                   help="overwrite files shipped under missions/")
    m.set_defaults(func=run_from_map)

    def no_subcommand(args: argparse.Namespace) -> int:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT

    parser.set_defaults(func=no_subcommand)
