"""A small fake cell for the controller's tests (tests only): it speaks the cell's side of the
message protocol (GRANT → steps → ARM_STATUS, TRUTH, TICK; camera requests → frames; arm
commands) with straight-line kinematics and bright bars for parts, so that the executive and
the cycle can be tested quickly and exactly. Its camera projection is private to it (the
controller must calibrate), and `handedness` chooses whether image rows run along robot −y
(a camera seen from above, the sim's) or +y (a mirrored image)."""

from __future__ import annotations

import math

import numpy as np

from holdsite import _core, msg

STEP_US = 1000
SIZE = 128
FLOOR_Z = 0.02
TARGET_MOUNT = (0.0, -0.30, -0.08)  # held calibration target's dot grid centre from the TCP, m


class FakeCell:
    def __init__(self, bus, *, seed=0, parts_per_bin=6, handedness=-1, yaw=(0.02, -0.015), tilt=(0.01, -0.008),
                 move_speed=0.5, settle_s=0.15, gripper_s=0.25, bin_centers=((0.35, 0.35), (0.85, 0.35)),
                 wall_y=None, wall_top=0.0, beam_blind_above=None):
        # wall_y, wall_top: a held part (hanging below the fingers) that crosses y = wall_y with
        # the hand lower than wall_top hits the wall there: the MOVE stops with an overload.
        # beam_blind_above: the grasp beam misses a held part while the hand is higher than this
        # (it has swung in the pads); the jaws stay apart on it.
        self.bus = bus
        self.rng = np.random.default_rng(seed)
        self.t = 2_000_000  # µs, as after loading
        self.pos = np.array([0.6, 0.5, 0.4])
        self.wrist = 0.0
        self.gap = 0.03
        self.handedness = handedness
        self.yaw, self.tilt = yaw, tilt
        self.centers = [np.array(c) for c in bin_centers]
        self.move_speed, self.settle_s, self.gripper_s = move_speed, settle_s, gripper_s
        self.scale = SIZE / 0.36  # px per m
        self.parts = []  # dicts: bin, x, y, axis (rad, robot frame), top (z)
        for b in (0, 1):
            for _ in range(parts_per_bin):
                self.parts.append(dict(bin=b, x=self.centers[b][0] + self.rng.uniform(-0.12, 0.12),
                                       y=self.centers[b][1] + self.rng.uniform(-0.12, 0.12),
                                       axis=self.rng.uniform(0, math.pi), top=FLOOR_Z + 0.012, where="bin"))
        self.wall_y, self.wall_top, self.beam_blind_above = wall_y, wall_top, beam_blind_above
        self.wall_hits = 0
        self.held = None
        self.cmd = None  # dict(id, kind, end_us, result, ...)
        self.last_seq = -1
        self.frames = [[0, 0], [0, 0]]
        self.finished = False
        self.commands = []
        self.grasps = []

    # --- the private camera ---------------------------------------------------------------
    def project(self, b, x, y, z):
        """Robot point → pixel (u, v) of bin b's camera (orthographic, tilted, turned)."""
        c = self.centers[b]
        dx, dy = x - c[0] + self.tilt[0] * (z - FLOOR_Z), y - c[1] + self.tilt[1] * (z - FLOOR_Z)
        ca, sa = math.cos(self.yaw[b]), math.sin(self.yaw[b])
        ex, ey = ca * dx - sa * dy, sa * dx + ca * dy
        return SIZE / 2 - 0.5 + self.scale * ex, SIZE / 2 - 0.5 + self.handedness * self.scale * ey

    def render(self, b, calib_z=None, held=False):
        """A bin frame, or with calib_z the target level over the bin's centre at that height (a
        fixture, for the model's tests); held: the target in the hand, as the controller asks for
        it — on the sim's bracket (the controller's default [calibration] mount), where the hand
        is, whatever calib_z says."""
        vv, uu = np.mgrid[0:SIZE, 0:SIZE].astype(float)
        if calib_z is not None:
            if held:
                cx, cy, cz = self.pos[0] + TARGET_MOUNT[0], self.pos[1] + TARGET_MOUNT[1], self.pos[2] + TARGET_MOUNT[2]
            else:
                cx, cy, cz = self.centers[b][0], self.centers[b][1], calib_z
            img = np.full((SIZE, SIZE), 230.0)
            for j in range(7):
                for i in range(7):
                    u, v = self.project(b, cx + (i - 3) * 0.04, cy + (j - 3) * 0.04, cz)
                    img[(uu - u) ** 2 + (vv - v) ** 2 <= 2.6 ** 2] = 20.0
        else:
            img = np.full((SIZE, SIZE), 60.0)
            for p in self.parts:
                if p["bin"] != b or p["where"] != "bin":
                    continue
                u0, v0 = self.project(b, p["x"], p["y"], p["top"])
                u1, v1 = self.project(b, p["x"] + math.cos(p["axis"]), p["y"] + math.sin(p["axis"]), p["top"])
                au = np.array([u1 - u0, v1 - v0])
                au /= np.linalg.norm(au)
                along = (uu - u0) * au[0] + (vv - v0) * au[1]
                across = -(uu - u0) * au[1] + (vv - v0) * au[0]
                img[(np.abs(along) <= 0.04 * self.scale) & (np.abs(across) <= 0.01 * self.scale)] = 200.0
            # The arm occludes the view if it is over the bin (the controller must avoid that).
            hu, hv = self.project(b, self.pos[0], self.pos[1], self.pos[2])
            img[(uu - hu) ** 2 + (vv - hv) ** 2 <= 8 ** 2] = 255.0
        img += self.rng.normal(0, 2.0, img.shape)
        return np.clip(img, 0, 255).astype(np.uint8)

    # --- protocol ---------------------------------------------------------------------------
    def publish_state(self, seq):
        s = msg.arm_status_t()
        s.utime = self.t
        c = self.cmd
        s.command_id = c["id"] if c else 0
        s.done = bool(c and self.t >= c["end_us"])
        s.stop_reason = c["result"] if s.done else 0
        s.done_utime = c["end_us"] if s.done else 0
        s.position = list(map(float, self.pos))
        s.wrist_rad = self.wrist
        s.gripper_gap = self.gap
        s.grasp = self.held is not None and not (self.beam_blind_above is not None and self.pos[2] > self.beam_blind_above)
        s.num_held = 1 if self.held is not None else 0
        s.held_part_ids = [self.parts.index(self.held)] if self.held is not None else []
        s.sequence = seq
        s.hand = "pj"  # the fake's jaws are the default hand's: the controller refuses another
        self.bus.publish("HOLDSITE_ARM_STATUS", s.encode())
        tr = msg.cell_truth_t()
        tr.utime = self.t
        tr.in_bin = [sum(p["where"] == "bin" and p["bin"] == b for p in self.parts) for b in (0, 1)]
        tr.in_hand = s.num_held
        tr.delivered = sum(p["where"] == "site" for p in self.parts)
        tr.parts_total = len(self.parts)
        self.bus.publish("HOLDSITE_TRUTH", tr.encode())
        k = msg.clock_t()
        k.utime, k.kind, k.sequence, k.step_utime = self.t, msg.clock_t.TICK, seq, STEP_US
        self.bus.publish("HOLDSITE_CLOCK", k.encode())

    def start(self):
        self.last_seq = 0
        self.publish_state(0)

    def on_command(self, c):
        self.commands.append(c)
        kind = c.kind
        result = msg.arm_status_t.STOP_REACHED
        dur = 0.0
        if kind == msg.arm_command_t.MOVE:
            target = np.array(c.position)
            if not (0.05 <= target[0] <= 1.15 and 0.05 <= target[1] <= 0.95 and 0.015 <= target[2] <= 0.6):
                result = msg.arm_status_t.STOP_REJECTED
            else:
                dur = np.linalg.norm(target - self.pos) / self.move_speed + abs(c.wrist_rad - self.wrist) / 3.0 + self.settle_s
                crossing = self.wall_y is not None and self.held is not None and (self.pos[1] - self.wall_y) * (target[1] - self.wall_y) < 0
                if crossing:
                    f = (self.wall_y - self.pos[1]) / (target[1] - self.pos[1])
                    hit = self.pos + f * (target - self.pos)
                    if hit[2] < self.wall_top:
                        self.wall_hits += 1
                        result = msg.arm_status_t.STOP_OVERLOAD
                        target = hit - 0.005 * np.sign(target - self.pos) * np.array([0, 1, 0])
                self.pos, self.wrist = target, c.wrist_rad
        elif kind == msg.arm_command_t.GUARDED_MOVE:
            d = np.array(c.direction)
            travel, result = c.max_distance, msg.arm_status_t.STOP_LIMIT
            for p in self.parts:
                if p["where"] != "bin":
                    continue
                t = (p["top"] + 0.03 - self.pos[2]) / d[2]  # proximity trips 30 mm above the part's top
                if 0 <= t <= travel:
                    q = self.pos + t * d
                    if math.hypot(q[0] - p["x"], q[1] - p["y"]) < 0.03:
                        travel, result = t, msg.arm_status_t.STOP_PROXIMITY
            dur = travel / c.max_speed + 0.05
            self.pos = self.pos + travel * d
        elif kind == msg.arm_command_t.OPEN:
            dur = self.gripper_s
            if self.held is not None:
                self.held["where"] = "site" if self.pos[1] > 0.7 else "bin"
                self.held = None
            self.gap = c.gripper_width
        elif kind == msg.arm_command_t.CLOSE:
            dur = self.gripper_s
            for p in self.parts:
                if p["where"] != "bin":
                    continue
                # A grasp holds if the jaws straddle the bar: within 6 mm of its axis, not past
                # its ends, and closing across the axis within 20 degrees.
                dx, dy = self.pos[0] - p["x"], self.pos[1] - p["y"]
                along = abs(dx * math.cos(p["axis"]) + dy * math.sin(p["axis"]))
                off = abs(-dx * math.sin(p["axis"]) + dy * math.cos(p["axis"])) + max(0.0, along - 0.035) * 10
                closing = (p["axis"] + math.pi / 2) % math.pi
                dw = abs((self.wrist - closing + math.pi / 2) % math.pi - math.pi / 2)
                if off < 0.006 and dw < math.radians(20):
                    self.held = p
                    p["where"] = "hand"
                    break
            self.gap = 0.02 if self.held is not None else 0.0
        self.cmd = dict(id=c.command_id, end_us=self.t + int(math.ceil(dur * 1e6 / STEP_US)) * STEP_US, result=result)

    def on_request(self, r):
        calib = r.kind == msg.image_t.KIND_CALIBRATION
        img = self.render(r.bin, r.calibration_z if calib else None, held=calib)
        im = msg.image_t()
        im.utime, im.request_id, im.bin, im.kind = self.t, r.request_id, r.bin, r.kind
        im.image_index = self.frames[r.bin][int(calib)]
        self.frames[r.bin][int(calib)] += 1
        im.calibration_z = r.calibration_z if calib else 0.0
        im.width = im.height = SIZE
        im.size = SIZE * SIZE
        im.data = img.tobytes()
        self.bus.publish(("HOLDSITE_CAMERA_A", "HOLDSITE_CAMERA_B")[r.bin], im.encode())

    def on_grant(self, g):
        if g.sequence <= self.last_seq:
            return
        until = g.until_utime
        if g.stop_on_event and self.cmd and self.t < self.cmd["end_us"] <= until:
            until = self.cmd["end_us"]
        steps = max(0, -(-(until - self.t) // STEP_US))
        self.t += steps * STEP_US
        self.last_seq = g.sequence
        self.publish_state(g.sequence)

    def pump(self, max_rounds=1_000_000):
        """Runs the protocol until the controller finishes (or max_rounds bus deliveries)."""
        rounds = 0
        while rounds < max_rounds:
            rounds += 1
            if self.bus.drain() == 0:
                return False
            for ch, data in self.bus.take():
                if ch == "HOLDSITE_ARM_COMMAND":
                    self.on_command(msg.arm_command_t.decode(data))
                elif ch == "HOLDSITE_CAMERA_REQUEST":
                    self.on_request(msg.camera_request_t.decode(data))
                elif ch == "HOLDSITE_CLOCK":
                    c = msg.clock_t.decode(data)
                    if c.kind == msg.clock_t.GRANT:
                        self.on_grant(c)
                elif ch == "HOLDSITE_GRASP":
                    self.grasps.append(msg.grasp_result_t.decode(data))
                elif ch == "HOLDSITE_STATS":
                    if msg.cycle_stats_t.decode(data).finished:
                        self.finished = True
            if self.finished:
                self.bus.drain()
                return True
        return False


def fake_camera_config(config=""):
    """``config`` for the fake cell's cameras: SIZE pixels square, its field the floor (the cell's
    are wider: [session] image_width/height say the fake's unless the configuration does)."""
    if "image_width" in config:
        return config
    size = f"image_width = {SIZE}\nimage_height = {SIZE}\n"
    return config.replace("[session]\n", "[session]\n" + size, 1) if "[session]\n" in config else f"[session]\n{size}" + config


def run_fake(config="", cell_class=None, **kw):
    """A controller on a memq bus against a FakeCell (or ``cell_class``, a subclass); returns
    (controller, cell)."""
    bus = _core.Bus("memq://")
    ctl = _core.Controller(bus, fake_camera_config(config))
    cell = (cell_class or FakeCell)(bus, **kw)
    cell.start()
    cell.pump()
    return ctl, cell
