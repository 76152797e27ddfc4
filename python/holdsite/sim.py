"""The simulated bin-picking cell (C++ on ODE in ``holdsite._core``), with NumPy in and out.

    >>> from holdsite.sim import Cell
    >>> cell = Cell(seed=1, parts={"connecting_rod": 20})      # loads both bins and settles them
    >>> img = cell.render("A")                                  # (128, 128) uint8
    >>> sites = holdsite.detect(img)

Robot frame = world frame, metres and radians: x, y horizontal, z up from the cell floor; the
robot's pose is its tool centre point (between the fingertips). The cell executes robot-frame
commands only; turning a pixel into a motion is the controller's business (it calibrates the
cameras itself from images of the calibration target). Every command returns a CommandReply
(truthy when accepted, ``reason`` when refused); progress shows in ``status()``. Simulated time
passes only in ``step``, ``advance`` and ``wait``. docs/sim.md has every size, mass and limit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from . import _core

if not hasattr(_core, "SimCell"):
    raise ImportError("holdsite was built without the simulated cell: ODE was not found at build time "
                      "(apt-get install libode-dev, then reinstall holdsite)")

BINS = ("A", "B")
PART_TYPES = tuple(_core.sim_part_types())
LOCATIONS = ("bin_A", "bin_B", "hand", "site_1", "site_2", "out")
MAX_PARTS_PER_LOAD = int(_core.SIM_MAX_PARTS_PER_LOAD)  # per bin, all types together (robot_spec.hpp)


def defaults() -> dict:
    """Every tunable parameter of the cell (dotted names) with its default, SI units."""
    return dict(_core.sim_defaults())


def ranges() -> dict:
    """The documented range of every number of defaults(), checked when a Cell is made:
    {name: {min, max, min_open, max_open, range}} (``range`` as the docs write it)."""
    return dict(_core.sim_ranges())


def _bin(bin) -> str:
    if bin not in BINS:
        raise ValueError(f"bin must be 'A' or 'B', got {bin!r}")
    return bin


def _flag(name: str, value) -> bool:
    # bool("false") is True: only a real truth value is taken.
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ValueError(f"{name} must be True or False, got {value!r}")


def _finite(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def _part_list(parts, where: str) -> list[tuple[str, int]]:
    if not isinstance(parts, Mapping):
        raise ValueError(f"{where}: parts must be a mapping of part type to count, e.g. {{'connecting_rod': 20}}, got {parts!r}")
    out = []
    for name, n in parts.items():
        if name not in PART_TYPES:
            raise ValueError(f"{where}: unknown part type {name!r}; expected one of {', '.join(PART_TYPES)}")
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
            raise ValueError(f"{where}: count of {name!r} must be an integer, got {n!r}")
        if n < 0:
            raise ValueError(f"{where}: count of {name!r} must be >= 0, got {n}")
        out.append((name, int(n)))
    total = sum(n for _, n in out)
    if total > MAX_PARTS_PER_LOAD:
        raise ValueError(f"{where}: {total} parts: out of range; expected at most {MAX_PARTS_PER_LOAD} parts per bin in all")
    return out


def parse_parts(specs) -> dict[str, int]:
    """``"connecting_rod:10,yoke:3"`` (or a list of such) → ``{"connecting_rod": 10, "yoke": 3}``; a clear
    error naming the item otherwise (the command lines' ``--parts``)."""
    if isinstance(specs, str):
        specs = [specs]
    specs = [s.strip() for group in specs for s in group.split(",") if s.strip()]
    parts: dict[str, int] = {}
    for spec in specs:
        name, sep, count = spec.partition(":")
        if not sep:
            raise ValueError(f"--parts {spec!r}: expected TYPE:COUNT, e.g. connecting_rod:20")
        if name not in PART_TYPES:
            raise ValueError(f"--parts {spec!r}: unknown part type {name!r}; expected one of {', '.join(PART_TYPES)}")
        try:
            n = int(count)
        except ValueError:
            raise ValueError(f"--parts {spec!r}: count {count!r} is not an integer") from None
        if n < 0:
            raise ValueError(f"--parts {spec!r}: count must be >= 0, got {n}")
        parts[name] = parts.get(name, 0) + n
        if sum(parts.values()) > MAX_PARTS_PER_LOAD:
            raise ValueError(f"--parts {spec!r}: {sum(parts.values())} parts: out of range; expected at most "
                             f"{MAX_PARTS_PER_LOAD} parts per bin in all")
    return parts


def parse_mark(spec: str) -> tuple[int, float, float, float]:
    """``--mark BIN[:DX,DY,DEG]`` → (bin, dx m, dy m, degrees); a clear error naming the input otherwise."""
    where, _, rest = spec.partition(":")
    vals = rest.split(",") if rest else ["0", "0", "30"]
    try:
        if where.upper() not in ("A", "B") or len(vals) != 3:
            raise ValueError
        dx, dy, deg = (float(v) for v in vals)
        if not (abs(dx) <= 0.15 and abs(dy) <= 0.15 and math.isfinite(deg)):
            raise ValueError
    except ValueError:
        raise ValueError(f"--mark {spec!r}: expected BIN[:DX,DY,DEG], BIN A or B, |DX|, |DY| <= 0.15 m, e.g. A:0.05,-0.03,30") from None
    return "AB".index(where.upper()), dx, dy, deg


def mark_params(spec: str | None) -> dict:
    """The cell parameters (Cell params) of ``--mark``: a bright bar on a bin's floor."""
    if not spec:
        return {}
    b, dx, dy, deg = parse_mark(spec)
    pre = "mark_" + "ab"[b] + "."
    return {pre + "on": True, pre + "dx": dx, pre + "dy": dy, pre + "angle": math.radians(deg)}


def check_frame_faults(spec: str) -> None:
    """``--frame-faults`` items BIN INDEX:KIND (the cell server spoils those frames); ValueError names a bad one."""
    import re

    for item in filter(None, spec.split(",")):
        if not re.fullmatch(r"[ABab]\d+:(blank|saturated|size|missing)", item):
            raise ValueError(f"--frame-faults item {item!r}: expected BIN INDEX:KIND, e.g. A3:blank "
                             "(bin A or B, bin image index >= 0, kind blank, saturated, size or missing)")


class Cell:
    """Two bins (A, B), two receiving sites (1, 2), a Cartesian robot with a parallel-jaw hand.

    ``parts``: ``{"connecting_rod": 20}`` loads that into both bins; ``{"A": {...}, "B": {...}}``
    loads each bin with its own mapping; None loads nothing (call ``load`` later).
    ``params``: overrides by dotted name (see ``defaults()``), e.g. ``{"camera.noise_sigma": 0}``.
    """

    def __init__(self, seed: int = 0, parts: Mapping | None = None, *, image_size: int | None = None,
                 params: Mapping | None = None):
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        if image_size is not None and (isinstance(image_size, bool) or not isinstance(image_size, (int, np.integer))
                                       or image_size == 0):
            raise ValueError(f"image_size must be an integer (None: the cell's camera), got {image_size!r}")
        self._c = _core.SimCell(int(seed), 0 if image_size is None else int(image_size), dict(params or {}))
        self.load_reports: list[dict] = []
        if parts:
            per_bin = parts if set(parts) <= set(BINS) else {b: parts for b in BINS}
            for b in BINS:
                if b in per_bin and per_bin[b]:
                    self.load(b, per_bin[b])

    # --- world ---------------------------------------------------------------------------------
    def load(self, bin: str, parts: Mapping, pile: int = 0) -> dict:
        """Drops the parts into ``bin`` from random (seeded) poses and steps until they settle.

        Each call draws the next pile of the seed's sequence; ``pile`` >= 1 draws that one instead
        (the first load's bins A and B are piles 1 and 2), as ``holdsite-sim --same-pile`` does.
        Returns the report: dropped, settled, settle_time (simulated s), wall_seconds, max_penetration (m)."""
        if isinstance(pile, bool) or not isinstance(pile, int) or pile < 0:
            raise ValueError(f"load(pile={pile!r}): expected an integer >= 0 (0: the next pile of the seed's sequence)")
        rep = self._c.load(_bin(bin), _part_list(parts, f"load({bin!r})"), pile)
        self.load_reports.append(rep)
        return rep

    def freeze(self, bin: str) -> None:
        """Puts the parts in ``bin`` to sleep until something awake touches them (speed only)."""
        self._c.freeze(_bin(bin))

    def save_state(self) -> bytes:
        """The whole cell between two steps (what holdsite-sim --checkpoint writes): poses and
        velocities to the bit, the robot's servos and sensors, the sleep counters, the clock. A
        cell restored from it reports the same and steps the same, to the bit."""
        return self._c.save_state()

    def restore_state(self, state: bytes, source: str = "state") -> int:
        """Puts ``save_state()``'s bytes into this cell, which must have loaded nothing and have the
        same seed; ValueError names ``source`` otherwise. Returns the bodies whose orientation came
        back only to within an ulp (0 in every case seen)."""
        return self._c.restore_state(state, source)

    def serve(self, bus):
        """A cell server (``_core.CellServer``, not yet started) that serves this cell on ``bus``
        to a controller, exactly as holdsite-sim does over UDP."""
        return _core.CellServer(bus, self._c)

    def step(self) -> None:
        """One physics step (1 ms)."""
        self._c.step()

    def advance(self, seconds: float) -> None:
        s = _finite("seconds", seconds)
        if s < 0:
            raise ValueError(f"seconds must be >= 0, got {s}")
        self._c.advance(s)

    def wait(self, timeout: float = 10.0) -> bool:
        """Steps until no command is running (True) or ``timeout`` simulated seconds pass (False)."""
        t = _finite("timeout", timeout)
        if t < 0:
            raise ValueError(f"timeout must be >= 0, got {t}")
        return self._c.wait(t)

    @property
    def time(self) -> float:
        """Simulated seconds since the cell was made (loading included)."""
        return self._c.time

    # --- robot -----------------------------------------------------------------------------------
    def move_to(self, x: float, y: float, z: float, wrist: float = 0.0, abort_on_overload: bool = True):
        """Straight-line move of the TCP to (x, y, z) m with the jaws' closing direction at ``wrist`` rad.
        An overload stops it (reason "overload") unless ``abort_on_overload`` is False: then the
        motors push on at their limits and the overload is only reported (status()["overload"])."""
        return self._c.move_to(_finite("x", x), _finite("y", y), _finite("z", z), _finite("wrist", wrist), _flag("abort_on_overload", abort_on_overload))

    def guarded_move(self, direction, max_travel: float, speed: float = 0.05, abort_on_overload: bool = True):
        """Moves along the unit ``direction`` (robot frame) until the proximity sensor trips (or an
        overload stops it, unless ``abort_on_overload`` is False; see move_to)."""
        d = np.asarray(direction, dtype=float).ravel()
        if d.shape != (3,) or not np.all(np.isfinite(d)):
            raise ValueError(f"direction must be 3 finite numbers, got {direction!r}")
        n = float(np.linalg.norm(d))
        if n == 0:
            raise ValueError("direction must not be zero")
        d = d / n
        return self._c.guarded_move([float(v) for v in d], _finite("max_travel", max_travel), _finite("speed", speed),
                                    _flag("abort_on_overload", abort_on_overload))

    def guarded_move_down(self, max_travel: float, speed: float = 0.05):
        return self._c.guarded_move_down(_finite("max_travel", max_travel), _finite("speed", speed))

    def open(self, gap: float | None = None):
        """Opens the jaws to ``gap`` m (default: the maximum opening); the vacuum cup: suction off."""
        return self._c.open(self._c.max_opening if gap is None else _finite("gap", gap))

    def close(self, force: float | None = None):
        """Closes the jaws with ``force`` N per finger (default: limits.grip_force_default); the
        vacuum cup: turns the suction on (``force`` unused)."""
        return self._c.close(self._c.grip_force_default if force is None else _finite("force", force))

    def stop(self):
        return self._c.stop()

    def change_tool(self, tool: str):
        """The tool changer (a cell made with ``params={"hand": "both"}``): at the tool stand
        (``TOOL_STATION``, wrist 0, idle, nothing held) puts the mounted tool into its nest and takes
        ``tool`` ("pj" or "vacuum"), on the gripper channel, in TOOL_CHANGE_SECONDS; refused otherwise
        (the reply says why)."""
        return self._c.change_tool(str(tool))

    @property
    def mounted_tool(self) -> str:
        """The tool on the wrist: "pj" or "vacuum" with the tool changer, else the hand."""
        return self._c.mounted_tool

    @property
    def tool_changes(self) -> int:
        return self._c.tool_changes

    def status(self) -> dict:
        """time, x, y, z, wrist, gap, moving, proximity, grasp, vacuum (the cup's seal), overload, hand_force, overload_detail,
        palm_contact, finger_contact (two bools), and the arm and gripper channels
        ({id, state: idle|running|done|failed, reason})."""
        return self._c.status()

    # --- parts -----------------------------------------------------------------------------------
    def parts(self) -> list[dict]:
        """Every part: id, type, location (bin_A|bin_B|hand|site_1|site_2|out), loaded_bin, position, quaternion,
        awake, and ground truth for tests and analysis only (feature_centre, feature_axis: a rod's shaft)."""
        return self._c.parts()

    def parts_in_hand(self) -> list[int]:
        """Ids of the parts the hand holds (more than one: a double pick)."""
        return list(self._c.parts_in_hand())

    @property
    def parts_in_world(self) -> int:
        """Parts with a body in the physics world. One carried off by a site's conveyor, or at rest out of the
        cell, leaves it (parts() keeps its record), so stepping costs no more after many loads than after one."""
        return int(self._c.parts_in_world)

    def work(self) -> dict:
        """The physics' work so far: ``steps``, ``contact_joints`` (made by the steps) and ``awake_part_steps``
        (parts awake and touching something, summed over the steps). A step's cost follows these, so CPU time
        divided by them tells a slower step from more work. ``steps`` is the clock's (a restored checkpoint's
        included); the other two count from this Cell's making or restore."""
        return dict(self._c.work())

    def census(self) -> dict:
        """Number of parts per location; the counts always add up to the parts loaded."""
        return dict(self._c.census())

    def fallen_by_cause(self) -> dict:
        """Parts out of the cell per cause (docs/sim.md, "Bookkeeping"); the counts add up to census()["out"]."""
        return dict(self._c.fallen_by_cause())

    def max_penetration(self) -> tuple[float, str]:
        """Deepest overlap now between two parts or a part and the cell (m), and who."""
        return tuple(self._c.max_penetration())

    # --- cameras ---------------------------------------------------------------------------------
    def render(self, bin: str, *, depth: bool = False, size: int | None = None):
        """The camera image of ``bin``: (size, size) uint8; with ``depth=True`` also a float32 depth image
        (distance from the camera plane along the optical axis, m; inf where a ray hits nothing)."""
        gray, dep, _ = self._c.render(_bin(bin), 0 if size is None else self._size(size))
        return (gray, dep) if depth else gray

    def render_depth(self, bin: str, *, size: int | None = None) -> np.ndarray:
        """What the depth camera of ``bin`` gives (whatever ``camera.kind``; docs/sim.md, "Depth
        camera"): (size, size) uint16 distance along the optical axis in counts of
        ``camera.depth_mm_per_count`` mm, with the sensor's noise; 0 = no data (steep slope or
        occlusion shadow). A frame of its own (the noise differs from frame to frame)."""
        _, _, counts = self._c.render(_bin(bin), 0 if size is None else self._size(size), True)
        return counts

    @property
    def camera_kind(self) -> str:
        """"intensity" or "depth" (the cell parameter camera.kind): what the cell server sends."""
        return self._c.camera_kind

    def layers(self, bin: str, *, size: int | None = None) -> np.ndarray:
        """Number of parts each pixel's ray crosses (0 = bare floor)."""
        return self._c.layers(_bin(bin), 0 if size is None else self._size(size))

    def pile_share(self, bin: str, min_layers: int = 2) -> float:
        """Share of the bin floor's pixels over which at least ``min_layers`` parts lie."""
        return float((self.layers(bin) >= min_layers).mean())

    def place_calibration_target(self, bin: str, height: float) -> np.ndarray:
        """Places the dot-plate target level over ``bin``, its top ``height`` m above the bin floor;
        returns the dots' centres in robot coordinates, (49, 3), row-major 7×7 at 40 mm pitch."""
        self._c.place_calibration_target(_bin(bin), _finite("height", height))
        return self.calibration_points(bin)

    def remove_calibration_target(self, bin: str) -> None:
        self._c.place_calibration_target(_bin(bin), -1.0)

    def calibration_points(self, bin: str) -> np.ndarray:
        return np.array(self._c.calibration_points(_bin(bin)), dtype=float).reshape(-1, 3)

    def hold_calibration_target(self, bin: str, hold: bool = True) -> None:
        """The same target held by the hand (as the controller calibrates): while held for ``bin``,
        its camera sees the plate where the hand is, the dot grid's centre (its top face) at the
        TCP + ``calibration_target_mount``, turned with the wrist. Render-only: it touches nothing."""
        self._c.hold_calibration_target(_bin(bin), bool(hold))

    @property
    def calibration_target_mount(self) -> tuple[float, float, float]:
        """Where the held target's dot grid centre is from the TCP, hand frame (wrist 0: robot axes), m."""
        return tuple(_core.SimCell.calibration_target_mount)

    def camera_fingerprint(self, bin: str) -> str:
        """What the cell publishes about ``bin``'s camera (camera_info_t.pose_fingerprint): its pose,
        field and image size, hashed; a calibration file made for another camera does not fit."""
        return self._c.camera_fingerprint(_bin(bin))

    # --- geometry --------------------------------------------------------------------------------
    def bin_floor_centre(self, bin: str) -> tuple[float, float, float]:
        return tuple(self._c.bin_floor_centre(_bin(bin)))

    def site_centre(self, site: int) -> tuple[float, float, float]:
        if site not in (1, 2):
            raise ValueError(f"site must be 1 or 2, got {site!r}")
        return tuple(self._c.site_centre(site - 1))

    @property
    def bin_floor_size(self) -> float:
        return self._c.bin_floor_size

    @property
    def shaft_width(self) -> float:
        return self._c.shaft_width

    @property
    def max_opening(self) -> float:
        return self._c.max_opening

    @property
    def hand(self) -> str:
        """The hand model the cell is built with: "pj", "pj-wide" or "vacuum" (params["hand"]); with
        the tool changer (hand "both") "both/pj" or "both/vacuum", the tool mounted after the slash."""
        return self._c.hand

    @property
    def seed(self) -> int:
        return self._c.seed

    @property
    def image_size(self) -> int:
        return self._c.image_size

    @property
    def camera_field(self) -> float:
        """The side of each camera's square field of view, m (params["camera.field"])."""
        return self._c.camera_field

    @staticmethod
    def _size(size) -> int:
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or not 16 <= size <= 4096:
            raise ValueError(f"size must be an integer in 16..4096, got {size!r}")
        return int(size)
