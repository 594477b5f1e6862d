"""The ViZDoom room, built from this file: a PWAD with a UDMF map, DECORATE actors and ACS bytecode.

demo2program ships `vizdoom_env/asset/scenarios/doom_state.wad`; we rebuild an equivalent map instead of
shipping theirs. Everything is written here in Python, with no external tool:

* `TEXTMAP` (UDMF, `zdoom` namespace): the one-sector room x in [-512, 128], y in [64, 512], floor 0,
  ceiling 104, light 210, flats CRATOP1, walls BRICK12, player 1 start at (-480, 288) facing east.
  The engine builds the BSP nodes itself when a UDMF map has none.
* `DECORATE`: `MyPlayer` (DoomPlayer, +DONTTHRUST), `MyAmmo` (replaces RocketAmmo, amount 2) and the
  three custom weapons in slots 3, 4, 5 that use it.
* `ZMAPINFO`: the player class is `MyPlayer`.
* `BEHAVIOR`: no ACS compiler is available from a package registry (Debian 12 has no `acc`), so
  the few scripts are assembled here into the original Hexen ACS object format ("ACS\\0": 32-bit
  p-codes and arguments, a script directory and a string table), which every ZDoom engine loads.

The scripts have the numbers and arguments of the original, so episodes are set up with the same
console commands (`puke 20 x y` for the player, 21-25 demons, 5-9 revenants, 15-19 hell knights,
10-14 ammo) and inherit the engine's own spawn semantics (docs/vizdoom.md: reverse order within a
tic, silent failure when an actor does not fit).

`map_path()` builds the file on first use into a cache directory (keyed by a hash of its bytes, so
a changed builder gives a new file); `make vizdoom-map` does the same from the command line.
"""

from __future__ import annotations

import hashlib
import os
import struct
from pathlib import Path

from plans_py.runtime.files import atomic_path

# -- the room (`vizdoom_env/asset/scenarios/doom_state.wad`) ---------------------------------------------

ROOM_POLYGON = ((0, 512), (128, 512), (128, 64), (0, 64), (-512, 64), (-512, 512), (-160, 512))
PLAYER_START = (-480, 288)
ROOM_CENTRE = (-208, 272)
FLOOR_HEIGHT, CEILING_HEIGHT, LIGHT_LEVEL = 0, 104, 210
FLAT, WALL_TEXTURE = "CRATOP1", "BRICK12"

# Script numbers of the original map: first script of each class; five consecutive scripts per class.
PLAYER_SCRIPT = 20
SPAWN_SCRIPTS = {"Demon": 21, "Revenant": 5, "HellKnight": 15, "MyAmmo": 10}
MAX_PER_CLASS = 5
MONSTER_TID_BASE = 1000  # spawned actor of script n gets tid 1000 + n

# -- ACS (`vizdoom_env/asset/scenarios/doom_state.wad`) --------------------------------------------------

# ZDoom p-code numbers (p_acs.h), the only ones used here.
PCD_TERMINATE = 1
PCD_PUSHNUMBER = 3
PCD_ADD = 14
PCD_SUBTRACT = 15
PCD_PUSHSCRIPTVAR = 28
PCD_DROP = 54
PCD_RANDOMDIRECT = 58
PCD_LSHIFT = 76
PCD_GIVEINVENTORY = 143
PCD_SPAWN = 149
PCD_VECTORANGLE = 222
PCD_SETWEAPON = 224
PCD_SETACTORPROPERTY = 245
PCD_SETACTORANGLE = 276
PCD_SETACTORPOSITION = 283

APROP_HEALTH, APROP_SPEED, APROP_INVULNERABLE, APROP_FRIENDLY = 0, 1, 11, 16
SCRIPT_CLOSED, SCRIPT_ENTER = 0, 4
BYTE_ANGLE_WEST = 128


class _Script:
    """Bytecode of one script: a list of 32-bit words, strings interned in a shared table."""

    def __init__(self, strings: list[str]) -> None:
        self.words: list[int] = []
        self.strings = strings

    def op(self, pcode: int, *immediate: int) -> _Script:
        self.words.extend((pcode, *immediate))
        return self

    def push(self, value: int) -> _Script:
        return self.op(PCD_PUSHNUMBER, value)

    def push_string(self, text: str) -> _Script:
        if text not in self.strings:
            self.strings.append(text)
        return self.push(self.strings.index(text))

    def push_arg(self, index: int) -> _Script:
        return self.op(PCD_PUSHSCRIPTVAR, index)

    def push_fixed_arg(self, index: int) -> _Script:
        """Script argument `index` as a fixed-point map coordinate (arg << 16)."""
        return self.push_arg(index).push(16).op(PCD_LSHIFT)


def _enter_script(strings: list[str]) -> _Script:
    """Player invulnerable, 40 more bullets, the three custom weapons, pistol in hand."""
    s = _Script(strings)
    s.push(0).push(APROP_INVULNERABLE).push(1).op(PCD_SETACTORPROPERTY)
    s.push_string("Clip").push(40).op(PCD_GIVEINVENTORY)
    for weapon in ("RocketLauncher_Custom", "Chaingun_Custom", "PlasmaRifle_Custom"):
        s.push_string(weapon).push(1).op(PCD_GIVEINVENTORY)
    s.push_string("Pistol").op(PCD_SETWEAPON).op(PCD_DROP)
    return s.op(PCD_TERMINATE)


def _player_script(strings: list[str]) -> _Script:
    """Script 20 (x, y): teleport the player, then face the room centre.

    As in the original, VectorAngle gets plain integers rather than fixed-point values, so the
    facing snaps to the diagonal of the quadrant holding the centre (the scripts of `doom_state.wad`); the unused
    random(10, 15) draw is kept too.
    """
    s = _Script(strings)
    s.push(0).push_fixed_arg(0).push_fixed_arg(1).push(0).push(0).op(PCD_SETACTORPOSITION).op(PCD_DROP)
    s.push(0)
    s.push(ROOM_CENTRE[0]).push_arg(0).op(PCD_SUBTRACT)
    s.push(ROOM_CENTRE[1]).push_arg(1).op(PCD_SUBTRACT)
    s.op(PCD_VECTORANGLE).op(PCD_SETACTORANGLE)
    s.op(PCD_RANDOMDIRECT, 10, 15).op(PCD_DROP)
    return s.op(PCD_TERMINATE)


def _spawn_script(strings: list[str], actor: str, tid: int, monster: bool) -> _Script:
    """Spawn `actor` at (x, y, 0) facing west; monsters become friendly, immobile and 1 HP."""
    s = _Script(strings)
    s.push_string(actor).push_fixed_arg(0).push_fixed_arg(1).push(0).push(tid).push(BYTE_ANGLE_WEST)
    s.op(PCD_SPAWN).op(PCD_DROP)
    if monster:
        for prop, value in ((APROP_FRIENDLY, 1), (APROP_SPEED, 0), (APROP_HEALTH, 1)):
            s.push(tid).push(prop).push(value).op(PCD_SETACTORPROPERTY)
    return s.op(PCD_TERMINATE)


def build_behavior() -> bytes:
    """The BEHAVIOR lump: Hexen ACS format, header 'ACS\\0' + directory offset, code, directory."""
    strings: list[str] = []
    scripts: list[tuple[int, int, int, _Script]] = [(1, SCRIPT_ENTER, 0, _enter_script(strings))]
    scripts.append((PLAYER_SCRIPT, SCRIPT_CLOSED, 2, _player_script(strings)))
    for actor, first in SPAWN_SCRIPTS.items():
        for number in range(first, first + MAX_PER_CLASS):
            script = _spawn_script(strings, actor, MONSTER_TID_BASE + number, monster=actor != "MyAmmo")
            scripts.append((number, SCRIPT_CLOSED, 2, script))
    code = bytearray()
    addresses = []
    for _, _, _, script in scripts:
        addresses.append(8 + len(code))
        code += struct.pack(f"<{len(script.words)}i", *script.words)
    string_data = bytearray()
    directory_size = 4 + 12 * len(scripts) + 4 + 4 * len(strings)
    strings_start = 8 + len(code) + directory_size
    offsets = []
    for text in strings:
        offsets.append(strings_start + len(string_data))
        string_data += text.encode("ascii") + b"\0"
    directory = struct.pack("<i", len(scripts))
    for (number, kind, args, _), address in zip(scripts, addresses, strict=True):
        directory += struct.pack("<iii", kind * 1000 + number, address, args)
    directory += struct.pack(f"<i{len(offsets)}i", len(offsets), *offsets)
    return b"ACS\0" + struct.pack("<i", 8 + len(code)) + bytes(code) + directory + bytes(string_data)


# -- text lumps --------------------------------------------------------------------------------------


def build_textmap() -> str:
    lines = ['namespace = "zdoom";', ""]
    for x, y in ROOM_POLYGON:
        lines.append(f"vertex {{ x = {x:.1f}; y = {y:.1f}; }}")
    # Vertices go clockwise, so each line's right (front) side faces into the room.
    count = len(ROOM_POLYGON)
    for i in range(count):
        lines.append(f"linedef {{ v1 = {i}; v2 = {(i + 1) % count}; sidefront = {i}; blocking = true; }}")
    for _ in range(count):
        lines.append(f'sidedef {{ sector = 0; texturemiddle = "{WALL_TEXTURE}"; }}')
    lines.append(
        f"sector {{ heightfloor = {FLOOR_HEIGHT}; heightceiling = {CEILING_HEIGHT}; "
        f'texturefloor = "{FLAT}"; textureceiling = "{FLAT}"; lightlevel = {LIGHT_LEVEL}; }}'
    )
    skills = " ".join(f"skill{n} = true;" for n in range(1, 6))
    lines.append(
        f"thing {{ x = {PLAYER_START[0]:.1f}; y = {PLAYER_START[1]:.1f}; angle = 0; type = 1; "
        f"{skills} single = true; coop = true; dm = true; class1 = true; }}"
    )
    return "\n".join(lines) + "\n"


DECORATE = """\
actor MyPlayer : DoomPlayer
{
  +DONTTHRUST
}

actor MyAmmo : RocketAmmo replaces RocketAmmo
{
  Inventory.Amount 2
}

actor RocketLauncher_Custom : RocketLauncher
{
  Weapon.SlotNumber 5
  Weapon.AmmoType "MyAmmo"
}

actor Chaingun_Custom : Chaingun
{
  Weapon.SlotNumber 3
  Weapon.AmmoType "MyAmmo"
}

actor PlasmaRifle_Custom : PlasmaRifle
{
  Weapon.SlotNumber 4
  Weapon.AmmoType "MyAmmo"
}
"""

ZMAPINFO = """\
gameinfo
{
  playerclasses = "MyPlayer"
}
"""


# -- the WAD -----------------------------------------------------------------------------------------


def build_wad() -> bytes:
    """A PWAD: MAP01 marker, TEXTMAP, BEHAVIOR, ENDMAP, then the global DECORATE and ZMAPINFO lumps."""
    lumps = [
        ("MAP01", b""),
        ("TEXTMAP", build_textmap().encode("ascii")),
        ("BEHAVIOR", build_behavior()),
        ("ENDMAP", b""),
        ("DECORATE", DECORATE.encode("ascii")),
        ("ZMAPINFO", ZMAPINFO.encode("ascii")),
    ]
    data = bytearray()
    directory = bytearray()
    for name, content in lumps:
        directory += struct.pack("<ii8s", 12 + len(data), len(content), name.encode("ascii"))
        data += content
    return b"PWAD" + struct.pack("<ii", len(lumps), 12 + len(data)) + bytes(data) + bytes(directory)


def cache_dir() -> Path:
    """Where built files go: $PLANS_CACHE, else $XDG_CACHE_HOME/plans-py, else ~/.cache/plans-py."""
    if os.environ.get("PLANS_CACHE"):
        return Path(os.environ["PLANS_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "plans-py"


def map_path(directory: str | Path | None = None) -> Path:
    """The room's WAD file, built on first use (and again whenever this builder changes)."""
    wad = build_wad()
    digest = hashlib.sha256(wad).hexdigest()[:12]
    path = Path(directory) if directory is not None else cache_dir()
    path = path / f"plans_vizdoom_room_{digest}.wad"
    if not path.exists() or path.read_bytes() != wad:
        with atomic_path(path) as tmp:
            tmp.write_bytes(wad)
    return path


def main() -> None:  # `python -m plans_py.envs.vizdoom_map [DIR]`, used by `make vizdoom-map`
    import sys

    print(map_path(sys.argv[1] if len(sys.argv) > 1 else None))


if __name__ == "__main__":
    main()
