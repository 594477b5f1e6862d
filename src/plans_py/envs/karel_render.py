"""Pictures of Karel states and demonstrations (PNG strips, animated GIFs), drawn with Pillow.

Like demo2program's `state2image`: walls black, cells with markers show a marker (here with its
count), the agent is a triangle pointing where it faces.
"""

from __future__ import annotations

from collections.abc import Sequence

from PIL import Image, ImageDraw

from plans_py.envs.karel import EAST, NORTH, SOUTH, KarelState

CELL = 24
WALL = (40, 40, 40)
FLOOR = (245, 245, 240)
GRID = (200, 200, 200)
MARKER = (70, 130, 220)
AGENT = (220, 60, 40)
TEXT = (20, 20, 20)
LABEL_HEIGHT = 14


def render_state(state: KarelState, cell: int = CELL) -> Image.Image:
    image = Image.new("RGB", (state.width * cell, state.height * cell), FLOOR)
    draw = ImageDraw.Draw(image)
    for row in range(state.height):
        for col in range(state.width):
            box = (col * cell, row * cell, (col + 1) * cell - 1, (row + 1) * cell - 1)
            index = row * state.width + col
            if state.walls[index]:
                draw.rectangle(box, fill=WALL)
                continue
            draw.rectangle(box, outline=GRID)
            count = state.markers[index]
            if count:
                inset = cell // 5
                draw.ellipse((box[0] + inset, box[1] + inset, box[2] - inset, box[3] - inset), fill=MARKER)
                if count > 1:
                    draw.text((box[0] + cell // 2 - 3, box[1] + cell // 2 - 6), str(count), fill=FLOOR)
    x0, y0 = state.col * cell, state.row * cell
    m, c = cell // 6, cell // 2
    points = {
        NORTH: [(x0 + c, y0 + m), (x0 + cell - m, y0 + cell - m), (x0 + m, y0 + cell - m)],
        EAST: [(x0 + cell - m, y0 + c), (x0 + m, y0 + cell - m), (x0 + m, y0 + m)],
        SOUTH: [(x0 + c, y0 + cell - m), (x0 + m, y0 + m), (x0 + cell - m, y0 + m)],
    }.get(state.facing, [(x0 + m, y0 + c), (x0 + cell - m, y0 + m), (x0 + cell - m, y0 + cell - m)])
    draw.polygon(points, fill=AGENT, outline=TEXT)
    return image


def _labelled(frame: Image.Image, label: str) -> Image.Image:
    """The frame with `label` underneath (one line per '\\n'-separated part)."""
    lines = label.split("\n")
    out = Image.new("RGB", (frame.width, frame.height + LABEL_HEIGHT * len(lines)), (255, 255, 255))
    out.paste(frame, (0, 0))
    draw = ImageDraw.Draw(out)
    for i, line in enumerate(lines):
        draw.text((2, frame.height + 1 + LABEL_HEIGHT * i), line, fill=TEXT)
    return out


def render_strip(frames: Sequence[Image.Image], labels: Sequence[str], gap: int = 4) -> Image.Image:
    """Frames side by side, each with its label underneath."""
    tiles = [_labelled(f, label) for f, label in zip(frames, labels, strict=True)]
    width = sum(t.width for t in tiles) + gap * (len(tiles) - 1)
    strip = Image.new("RGB", (width, max(t.height for t in tiles)), (255, 255, 255))
    x = 0
    for tile in tiles:
        strip.paste(tile, (x, 0))
        x += tile.width + gap
    return strip


def demo_labels(action_names: Sequence[str]) -> list[str]:
    """Label of frame t: the action that led to it (the first frame is the start)."""
    return ["start", *action_names]


def save_gif(path, frames: Sequence[Image.Image], labels: Sequence[str], ms_per_frame: int = 600) -> None:
    tiles = [_labelled(f, label) for f, label in zip(frames, labels, strict=True)]
    # The format is named: callers write to a temporary name (files.atomic_path) without the suffix.
    tiles[0].save(path, format="GIF", save_all=True, append_images=tiles[1:], duration=ms_per_frame, loop=0)
