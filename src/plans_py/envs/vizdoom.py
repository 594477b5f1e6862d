"""The ViZDoom environment of demo2program (`vizdoom_env/vizdoom_env.py`), on the stock `vizdoom` engine from PyPI.

* The room and its spawn scripts are ours (`vizdoom_map`); an episode is set up exactly as in the
  original: `new_episode()`, the `puke` commands for player, demons, revenants, hell knights and ammo
  in that order, one NONE tic, then the first frame (`vizdoom_env.py`). Stored positions are the
  requested ones; the engine decides which spawns fail.
* An action holds its button for some tics, then nothing for some tics, and captures the frame after
  the hold (ATTACK) or after the idle period (everything else) (`vizdoom_env.py` `state_transition`).
* Frames: the 160x120 RGB screen with its status bar, downsized to 80x80 by area averaging (like
  OpenCV's INTER_AREA), stored as uint8 (`vizdoom_env.py`).
* Perceptions: the six 'simple' ones, from the labels buffer of the captured frame
  (`vizdoom_env.py` `get_perception_vector_simple`).
* Determinism: the stock engine draws random numbers (blood, animations) that the demo2program fork
  replaced by constants. Seeding the engine with the same constant before every episode makes the
  same initial state and actions give bit-identical frames, in one process and across processes
  (docs/vizdoom.md); frames are not those of the published dataset.

The engine is imported lazily: everything but `DoomWorld` works without it.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from plans_py.dsl.vocab import VIZDOOM
from plans_py.envs.vizdoom_map import MAX_PER_CLASS, PLAYER_SCRIPT, SPAWN_SCRIPTS, map_path
from plans_py.runtime.processes import child_pids, kill_when_gone

# -- the room and the initial-state sampler (`vizdoom_env.py`) ----------------------------------------

X_RANGE = (-480, 64)  # randint bounds, upper exclusive
Y_RANGE = (64, 480)
COUNT_RANGE = (4, 6)  # randint(4, 6): 4 or 5 objects per class
POSITION_KEYS = ("player_pos", "demon_pos", "hellknight_pos", "revenant_pos", "ammo_pos")
MONSTERS = ("Demon", "HellKnight", "Revenant")  # perception order (`vizdoom_env.py` `get_perception_vector_simple`)
SPAWNED_CLASSES = ("Demon", "HellKnight", "Revenant", "MyAmmo")  # requested: init groups 1..4
ENGINE_SEED = 0  # set before every episode: see the module docstring


@dataclass(frozen=True)
class DoomInit:
    """An initial state: requested integer positions of the player and of every object."""

    player: tuple[int, int]
    demons: tuple[tuple[int, int], ...] = ()
    hellknights: tuple[tuple[int, int], ...] = ()
    revenants: tuple[tuple[int, int], ...] = ()
    ammo: tuple[tuple[int, int], ...] = ()

    def __post_init__(self) -> None:
        for key, positions in zip(POSITION_KEYS[1:], self.groups()[1:], strict=True):
            if len(positions) > MAX_PER_CLASS:
                raise ValueError(f"{key}: at most {MAX_PER_CLASS} positions (the map has 5 spawn scripts per class)")

    def groups(self) -> tuple[tuple[tuple[int, int], ...], ...]:
        """Position lists in `POSITION_KEYS` order (the stored `vizdoom_init_pos` order)."""
        return ((self.player,), self.demons, self.hellknights, self.revenants, self.ammo)

    def console_commands(self) -> list[str]:
        """The original's `puke` commands, in the original's order (`vizdoom_env.py`)."""
        commands = [f"puke {PLAYER_SCRIPT} {self.player[0]} {self.player[1]}"]
        for actor, positions in (("Demon", self.demons), ("Revenant", self.revenants),
                                 ("HellKnight", self.hellknights), ("MyAmmo", self.ammo)):
            first = SPAWN_SCRIPTS[actor]
            commands += [f"puke {first + i} {x} {y}" for i, (x, y) in enumerate(positions)]
        return commands

    def to_arrays(self, width: int) -> tuple[np.ndarray, np.ndarray]:
        """([5, width, 2] int32 positions, zero padded; [5] int32 counts) as stored in the dataset."""
        positions = np.zeros((len(POSITION_KEYS), width, 2), dtype=np.int32)
        lengths = np.zeros(len(POSITION_KEYS), dtype=np.int32)
        for k, group in enumerate(self.groups()):
            lengths[k] = len(group)
            if group:
                positions[k, : len(group)] = group
        return positions, lengths

    @classmethod
    def from_arrays(cls, positions: np.ndarray, lengths: Sequence[int]) -> DoomInit:
        groups = [
            tuple((int(x), int(y)) for x, y in positions[k, : int(lengths[k])]) for k in range(len(POSITION_KEYS))
        ]
        if len(groups[0]) != 1:
            raise ValueError(f"player_pos must hold exactly one position, got {len(groups[0])}")
        return cls(groups[0][0], *groups[1:])


def sample_init(rng: np.random.RandomState) -> DoomInit:
    """`DoomStateGenerator.generate_initial_state`: player, then counts (ammo, demon, hellknight,
    revenant), then revenant, hell-knight, demon and ammo positions, each redrawn only if it equals
    an already used position exactly (`vizdoom_env.py`)."""

    def position() -> tuple[int, int]:
        return int(rng.randint(*X_RANGE)), int(rng.randint(*Y_RANGE))

    player = position()
    used = {player}
    counts = {key: int(rng.randint(*COUNT_RANGE)) for key in ("ammo", "demon", "hellknight", "revenant")}
    placed: dict[str, tuple[tuple[int, int], ...]] = {}
    for key in ("revenant", "hellknight", "demon", "ammo"):
        positions = []
        for _ in range(counts[key]):
            spot = position()
            while spot in used:
                spot = position()
            used.add(spot)
            positions.append(spot)
        placed[key] = tuple(positions)
    return DoomInit(player, placed["demon"], placed["hellknight"], placed["revenant"], placed["ammo"])


# -- actions and their timing (`vizdoom_env/asset/default.cfg`, `vizdoom_env.py`) ------------------------

ENGINE_EXECUTABLE = "vizdoom"  # the engine binary the vizdoom package starts for each DoomGame
BUTTONS = (
    "MOVE_FORWARD", "MOVE_BACKWARD", "MOVE_LEFT", "MOVE_RIGHT", "TURN_LEFT", "TURN_RIGHT", "ATTACK",
    "SELECT_WEAPON1", "SELECT_WEAPON2", "SELECT_WEAPON3", "SELECT_WEAPON4", "SELECT_WEAPON5",
    "SELECT_WEAPON6", "SELECT_NEXT_WEAPON", "SELECT_PREV_WEAPON",
)


@dataclass(frozen=True)
class Timing:
    hold: int  # tics with the button pressed
    idle: int  # tics with nothing pressed afterwards
    capture_after_hold: bool  # the frame is taken after the hold (ATTACK) instead of after the idle


MOVE, TURN, SELECT = Timing(5, 30, False), Timing(5, 5, False), Timing(40, 1, False)
TIMINGS: dict[str, Timing] = {
    "MOVE_FORWARD": MOVE, "MOVE_BACKWARD": MOVE, "MOVE_LEFT": MOVE, "MOVE_RIGHT": MOVE,
    "TURN_LEFT": TURN, "TURN_RIGHT": TURN,
    "SELECT_WEAPON1": SELECT, "SELECT_WEAPON3": SELECT, "SELECT_WEAPON4": SELECT, "SELECT_WEAPON5": SELECT,
}
ATTACK_HOLD = {1: 10, 2: 5, 3: 2, 4: 2, 5: 9}  # by SELECTED_WEAPON, read before acting
ATTACK_IDLE = 40
DEFAULT_ATTACK_HOLD = ATTACK_HOLD[2]
ACTION_BUTTON = {name: BUTTONS.index(name) for name in VIZDOOM.actions}


def action_timing(action: str, selected_weapon: int) -> Timing:
    if action == "ATTACK":
        return Timing(ATTACK_HOLD.get(selected_weapon, DEFAULT_ATTACK_HOLD), ATTACK_IDLE, True)
    return TIMINGS[action]


# -- frames and perceptions (`vizdoom_env.py`) -----------------------------------------------------

SCREEN_HEIGHT, SCREEN_WIDTH = 120, 160
FRAME_SIZE = 80
SCREEN_CENTRE = (SCREEN_WIDTH // 2, SCREEN_HEIGHT // 2)


def downsize(screen: np.ndarray) -> np.ndarray:
    """[120, 160, 3] uint8 screen -> [80, 80, 3] uint8 frame by area averaging (OpenCV's INTER_AREA).

    Each output pixel covers 2 input columns and 1.5 input rows: output row 2k averages rows 3k
    (weight 1) and 3k+1 (weight 1/2), row 2k+1 averages rows 3k+1 (1/2) and 3k+2 (1). In integers the
    value is S / 6 with S = 2 * (full-weight pixels) + (half-weight pixels); it is rounded half to even,
    exactly, so no floating-point summation order can change a frame.
    """
    if screen.shape != (SCREEN_HEIGHT, SCREEN_WIDTH, 3):
        raise ValueError(f"expected a {SCREEN_HEIGHT}x{SCREEN_WIDTH} RGB screen, got shape {screen.shape}")
    wide = screen.astype(np.int32)
    pairs = wide[:, 0::2] + wide[:, 1::2]  # [120, 80, 3]
    triples = pairs.reshape(FRAME_SIZE // 2, 3, FRAME_SIZE, 3)
    total = np.empty((FRAME_SIZE // 2, 2, FRAME_SIZE, 3), dtype=np.int32)
    total[:, 0] = 2 * triples[:, 0] + triples[:, 1]
    total[:, 1] = triples[:, 1] + 2 * triples[:, 2]
    quotient, remainder = np.divmod(total.reshape(FRAME_SIZE, FRAME_SIZE, 3), 6)
    round_up = (remainder > 3) | ((remainder == 3) & (quotient % 2 == 1))
    return (quotient + round_up).astype(np.uint8)


@dataclass(frozen=True)
class Label:
    """One entry of the labels buffer: an object with at least one drawn pixel."""

    name: str
    x: int
    y: int
    width: int
    height: int
    pixels: int = 0  # its drawn pixels in the 160x120 labels buffer (0 where not counted)


def perceive(labels: Sequence[Label]) -> tuple[bool, ...]:
    """[ISTHERE Demon, HellKnight, Revenant, INTARGET Demon, HellKnight, Revenant]
    (`vizdoom_env.py` `get_perception_vector_simple`).

    A killed monster's label is `Dead<Name>`, so it counts for neither.
    """
    cx, cy = SCREEN_CENTRE
    there = tuple(any(label.name == monster for label in labels) for monster in MONSTERS)
    target = tuple(
        any(
            label.name == monster and label.x < cx < label.x + label.width and label.y < cy < label.y + label.height
            for label in labels
        )
        for monster in MONSTERS
    )
    return there + target


@dataclass(frozen=True)
class Observation:
    """What one captured frame gives: the network's 80x80 frame and the six perceptions."""

    frame: np.ndarray  # [80, 80, 3] uint8
    perceptions: tuple[bool, ...]
    labels: tuple[Label, ...]
    screen: np.ndarray  # [120, 160, 3] uint8, before downsizing
    objects: tuple[str, ...] = ()  # names of all actors in the level (first frame only)

    def count(self, name: str) -> int:
        return sum(1 for obj in self.objects if obj == name)


# -- the engine -----------------------------------------------------------------------------------------


class EngineUnavailable(RuntimeError):
    """The vizdoom package is missing or its engine does not start here."""


def _vizdoom():
    try:
        import vizdoom
    except ImportError as error:
        raise EngineUnavailable(
            f"the ViZDoom engine is not installed ({error}); install it with `pip install vizdoom==1.3.2`"
        ) from None
    return vizdoom


def engine_problem() -> str | None:
    """Why the engine cannot run here, or None if it can (used by tests to skip with a reason)."""
    try:
        game = DoomGame()
    except Exception as error:  # noqa: BLE001 - any failure to start means "cannot run here"
        return f"{type(error).__name__}: {error}"
    game.close()
    return None


class DoomGame:
    """One headless engine instance with the benchmark's configuration (`vizdoom_env/asset/default.cfg`).

    `reset(init)` starts an episode and returns the first observation; `step(action)` does one DSL
    action (an index into VIZDOOM.actions) and returns the captured observation, or None when
    `capture=False` (for fast replays of prefixes).
    """

    def __init__(self) -> None:
        vzd = _vizdoom()
        self._vzd = vzd
        game = vzd.DoomGame()
        game.set_doom_scenario_path(str(map_path()))
        # The bundled Freedoom IWAD, named explicitly: a stray doom2.wad in the working directory
        # would otherwise be picked (ViZDoom 1.3.2 then crashes in `init()`).
        game.set_doom_game_path(os.path.join(os.path.dirname(vzd.__file__), "freedoom2.wad"))
        game.set_doom_map("map01")
        # The engine writes its ini file; keep it out of the user's working directory.
        self._config_dir = tempfile.mkdtemp(prefix="plans-vizdoom-")
        game.set_doom_config_path(os.path.join(self._config_dir, "_vizdoom.ini"))
        game.set_screen_resolution(vzd.ScreenResolution.RES_160X120)
        game.set_screen_format(vzd.ScreenFormat.RGB24)
        game.set_render_hud(True)
        game.set_render_minimal_hud(False)
        game.set_render_crosshair(False)
        game.set_render_weapon(True)
        game.set_render_decals(False)
        game.set_render_particles(False)
        game.set_window_visible(False)
        game.set_sound_enabled(False)
        game.set_labels_buffer_enabled(True)
        game.set_objects_info_enabled(True)  # every actor of the level, to count successful spawns
        game.set_episode_start_time(14)
        game.set_episode_timeout(1000)
        game.set_living_reward(0)
        game.set_mode(vzd.Mode.PLAYER)
        game.set_doom_skill(3)
        game.set_available_buttons([getattr(vzd.Button, name) for name in BUTTONS])
        game.set_available_game_variables([vzd.GameVariable.SELECTED_WEAPON])
        try:
            game.init()
        except Exception as error:
            shutil.rmtree(self._config_dir, ignore_errors=True)
            raise EngineUnavailable(f"the ViZDoom engine did not start: {error}") from None
        self.game = game
        # The library starts the engine as our child but out of our reach: have it killed with us.
        self._reaper = kill_when_gone(child_pids(ENGINE_EXECUTABLE))
        self._idle = [0] * len(BUTTONS)
        self._press = {
            index: [1 if b == ACTION_BUTTON[name] else 0 for b in range(len(BUTTONS))]
            for index, name in enumerate(VIZDOOM.actions)
        }

    def close(self) -> None:
        self.game.close()  # the engine writes its ini file here, so remove the directory afterwards
        if self._reaper is not None:
            self._reaper.release()
        shutil.rmtree(self._config_dir, ignore_errors=True)

    def __enter__(self) -> DoomGame:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def reset(self, init: DoomInit, capture: bool = True) -> Observation | None:
        self.game.set_seed(ENGINE_SEED)
        self.game.new_episode()
        for command in init.console_commands():
            self.game.send_game_command(command)
        self.game.make_action(self._idle, 1)  # the NONE tic that runs the scripts
        return self.observe(with_objects=True) if capture else None

    def selected_weapon(self) -> int:
        return int(self.game.get_game_variable(self._vzd.GameVariable.SELECTED_WEAPON))

    def step(self, action: int, capture: bool = True) -> Observation | None:
        name = VIZDOOM.actions[action]
        timing = action_timing(name, self.selected_weapon())
        self.game.make_action(self._press[action], timing.hold)
        observation = self.observe() if capture and timing.capture_after_hold else None
        self.game.make_action(self._idle, timing.idle)
        if capture and not timing.capture_after_hold:
            observation = self.observe()
        return observation

    def observe(self, with_objects: bool = False) -> Observation:
        state = self.game.get_state()
        if state is None:
            raise RuntimeError("the ViZDoom episode ended unexpectedly (episode_timeout reached?)")
        screen = np.asarray(state.screen_buffer, dtype=np.uint8)
        drawn = np.bincount(np.asarray(state.labels_buffer, dtype=np.uint8).ravel(), minlength=256)
        labels = tuple(
            Label(label.object_name, int(label.x), int(label.y), int(label.width), int(label.height),
                  int(drawn[label.value]))
            for label in state.labels
        )
        objects = tuple(obj.name for obj in state.objects) if with_objects else ()
        return Observation(downsize(screen), perceive(labels), labels, screen, objects)


@dataclass(frozen=True)
class Rollout:
    """A demonstration: len(actions) + 1 frames and perception vectors."""

    init: DoomInit
    actions: tuple[int, ...]
    frames: np.ndarray  # [T, 80, 80, 3] uint8
    perceptions: np.ndarray  # [T, 6] bool
    spawned: tuple[int, ...] = ()  # actors that exist after the spawn tic, in SPAWNED_CLASSES order

    @property
    def num_states(self) -> int:
        return len(self.actions) + 1


def rollout(game: DoomGame, init: DoomInit, actions: Sequence[int]) -> Rollout:
    """Replay `actions` from `init`, capturing every frame."""
    observations = [game.reset(init)]
    observations += [game.step(int(a)) for a in actions]
    return Rollout(
        init, tuple(int(a) for a in actions),
        np.stack([o.frame for o in observations]),
        np.array([o.perceptions for o in observations], dtype=bool),
        tuple(observations[0].count(name) for name in SPAWNED_CLASSES),
    )


class DoomWorld:
    """The interpreter's view (`World`) of one demonstration being recorded in a live engine.

    `start` puts the engine into the world's current state: a fresh episode from the initial state,
    then a replay of the actions done so far (without capturing frames), so one engine serves any
    number of worlds. `act` / `sense` then extend the demonstration.
    """

    def __init__(self, init: DoomInit) -> None:
        self.init = init
        self.actions: list[int] = []
        self.frames: list[np.ndarray] = []
        self.perceptions: list[tuple[bool, ...]] = []
        self.game: DoomGame | None = None
        self.spawned: tuple[int, ...] = ()

    def start(self, game: DoomGame) -> None:
        self.game = game
        first = game.reset(self.init, capture=not self.frames)
        if first is not None:
            self.frames.append(first.frame)
            self.perceptions.append(first.perceptions)
            self.spawned = tuple(first.count(name) for name in SPAWNED_CLASSES)
        for action in self.actions:
            game.step(action, capture=False)

    def act(self, action: int) -> None:
        observation = self.game.step(action)
        self.actions.append(action)
        self.frames.append(observation.frame)
        self.perceptions.append(observation.perceptions)

    def sense(self, percept: int) -> bool:
        return bool(self.perceptions[-1][percept])

    def truncate(self, num_actions: int) -> None:
        """Forget the actions after the first `num_actions` (an aborted statement)."""
        del self.actions[num_actions:]
        del self.frames[num_actions + 1 :]
        del self.perceptions[num_actions + 1 :]

    def to_rollout(self) -> Rollout:
        return Rollout(
            self.init, tuple(self.actions), np.stack(self.frames), np.array(self.perceptions, dtype=bool),
            self.spawned,
        )
