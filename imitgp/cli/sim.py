"""``imitgp sim``: look at the built-in simulator's worlds (pictures, list)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from imitgp.cli._console import info
from imitgp.errors import WorldError

app = typer.Typer(help="The built-in simulated worlds: list them, draw maps and camera views.",
                  no_args_is_help=True)


@app.command()
def render(
    world: Annotated[str, typer.Argument(help="A built-in world name (see 'imitgp sim list') or a world file.")],
    map_png: Annotated[Path | None, typer.Option(
        "--map", help="Write the top-down map (walls, obstacles, courses) to this PNG.",
        show_default=False)] = None,
    view_png: Annotated[Path | None, typer.Option(
        "--view", help="Write the camera view at a course's start to this PNG (needs --course).",
        show_default=False)] = None,
    course: Annotated[str | None, typer.Option(help="Course for --view (default: the first).",
                                                  show_default=False)] = None,
    expert: Annotated[bool, typer.Option(help="Draw the expert's trajectories on the map.")] = False,
    width: Annotated[int, typer.Option(help="Camera image width in pixels (1-8192).")] = 320,
    height: Annotated[int, typer.Option(help="Camera image height in pixels (1-8192).")] = 160,
    hfov: Annotated[float, typer.Option(help="Horizontal field of view in degrees, in (0, 180).")] = 100.0,
    force: Annotated[bool, typer.Option("--force", "-f", help="Replace existing --map / --view files.")] = False,
) -> None:
    """Draw a world: a top-down map and/or what the camera sees at a course's start.

    Examples:

      imitgp sim render bookshelves --map map.png --view view.png --course a
    """
    if map_png is None and view_png is None:
        raise WorldError("sim render: give --map FILE and/or --view FILE")
    from imitgp._files import check_output
    from imitgp.cli._console import checked, finite_range
    from imitgp.data.camera import MAX_SIDE, check_hfov
    from imitgp.sim.render import check_image_path, render_map, render_view
    from imitgp.sim.world import load_world

    for option, value in (("--width", width), ("--height", height)):
        finite_range(value, option, low=1, high=MAX_SIDE, low_open=False)
    checked(check_hfov, hfov, "--hfov")
    for option, path in (("--map", map_png), ("--view", view_png)):
        if path is not None:
            check_output(path, force=force, what=option)
            check_image_path(path)

    w = load_world(world)
    if map_png is not None:
        render_map(w, map_png, expert=expert)
        info(f"wrote {map_png}")
    if view_png is not None:
        name = course or (w.courses[0].name if w.courses else None)
        if name is None:
            raise WorldError(f"world {w.name}: has no courses; --view needs one")
        render_view(w, name, view_png, size=(width, height), hfov_deg=hfov)
        info(f"wrote {view_png} (course {name})")


@app.command(name="list")
def list_worlds() -> None:
    """List the built-in worlds and their courses."""
    from imitgp.sim.world import load_world, world_names

    for name in world_names():
        w = load_world(name)
        print(f"{name:18s} {', '.join(c.name for c in w.courses):40s} {w.description}")
