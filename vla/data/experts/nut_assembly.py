"""NutAssemblyRound: grasp the round nut by its handle, carry the ring over the round peg, drop it on.

robosuite counts the nut as assembled once its centre is within 3 cm of the peg's axis and less than
5 cm above the table, with the gripper more than ~4.3 cm away: the ring has 1.1 cm of play around
the peg, so the expert steers the ring's centre (not the handle it holds) over the peg and lets go
just above the peg's top; the nut slides down by itself.
"""

from __future__ import annotations

import numpy as np

from vla.data.experts.base import CLOSE, register_expert
from vla.data.experts.geometry import gripper_yaw, nearest_yaw, quat_yaw, rotate_towards, top_down, within
from vla.data.experts.phases import GRASP_PHASES, PhasedExpert

PEG_TOP_Z = 0.95  # the round peg: a 2 cm radius cylinder from below the table up to here
NUT_HALF = 0.01  # half height of the nut's ring and handle


@register_expert("NutAssemblyRound")
class NutAssemblyRoundExpert(PhasedExpert):
    """hover -> descend -> close -> lift -> carry -> align -> lower -> release -> retreat.

    Random per episode: where along the handle the fingers close, hover height and offset, wrist angle
    off square to the handle, carry height, how low the ring goes before release, pauses. A missed
    grasp, or a nut dropped beside the peg, restarts from the hover phase.
    """

    hover_tolerance = 0.015
    grasp_tolerance = 0.007

    def plan(self, env, obs: dict) -> None:
        self.begin("hover")
        nut = env.nuts[env.nut_id]
        self.handle_site = env.sim.model.site_name2id(nut.important_sites["handle"])
        self.peg = np.array(env.sim.data.body_xpos[env.peg2_body_id][:2])  # peg2 is the round one
        self.along = float(self.rng.uniform(-0.012, 0.012))  # from the handle site, along the handle
        self.hover_height = float(self.rng.uniform(0.05, 0.12))
        self.hover_offset = self.jitter() * np.array([1.0, 1.0, 0.0])
        self.grasp_depth = float(self.rng.uniform(-0.006, 0.004))
        self.close_steps = 8 + self.pause()
        self.carry_height = float(self.rng.uniform(0.03, 0.1))  # ring bottom above the peg's top
        self.release_depth = float(self.rng.uniform(0.0, 0.03))  # ring centre below the peg's top
        self.release_steps = 5 + self.pause()
        self.ring_offset = self.rng.uniform(-0.003, 0.003, 2)
        nut_yaw = quat_yaw(obs["RoundNut_quat"])  # the handle sticks out along the nut's x axis
        self.handle_dir = np.array([np.cos(nut_yaw), np.sin(nut_yaw), 0.0])
        self.handle_spread = float(self.rng.uniform(0.5, 1.2))  # rad off the line to the base
        grasp, self.turn = self.wrist_plan(env, obs, nut_yaw, float(self.rng.uniform(-0.2, 0.2)))
        self.wrist_yaw = gripper_yaw(env)  # unwrapped, tracked every step: turns may exceed half a turn
        self.yaw = self.wrist_yaw + grasp

    def wrist_plan(self, env, obs: dict, nut_yaw: float, offset: float) -> tuple[float, float]:
        """Yaw turns (from now) to grasp the handle and then to point it back at the robot's base.

        The peg stands 0.8 m from the Panda's base, at the edge of its reach: the hand, 6 cm out on
        the handle, can only be over the ring's far side if the handle points back towards the base
        (within this episode's spread). The fingers close across the handle, either way round, and
        the handle can be turned either way round: of the four combinations, the least turning that
        keeps the last wrist joint (limit 2.9 rad, about -1.1 rad per rad of yaw) off its stops.
        """
        to_base = np.asarray(env.robots[0].base_pos[:2]) - self.peg
        rel = nut_yaw - np.arctan2(to_base[1], to_base[0])
        rel = (rel + np.pi) % (2 * np.pi) - np.pi
        short = float(np.clip(rel, -self.handle_spread, self.handle_spread) - rel)
        long = short - np.sign(short) * (2 * np.pi - 2 * self.handle_spread)  # the other way round
        turns = [short] if short == 0.0 else [short, long]
        wrist = float(obs["robot0_joint_pos"][6])
        lo, hi = -(2.5 - wrist) / 1.1, (2.5 + wrist) / 1.1  # reachable yaw, relative to now
        current = gripper_yaw(env)
        options = []
        for flip in (0.0, np.pi):
            grasp = nearest_yaw(current, nut_yaw + np.pi / 2 + offset + flip, 2 * np.pi) - current
            for turn in turns:
                over = max(lo - min(grasp, grasp + turn), max(grasp, grasp + turn) - hi, 0.0)
                options.append((over, abs(grasp) + abs(turn), grasp, turn))
        _, _, grasp, turn = min(options)
        return grasp, turn

    def wrist_ready(self, env) -> bool:
        return abs(self.yaw - self.wrist_yaw) < 0.06

    def grasped(self) -> None:
        self.yaw += self.turn  # point the handle back at the base for the carry

    def step(self, env, obs: dict) -> np.ndarray:
        eef, nut = obs["robot0_eef_pos"], obs["RoundNut_pos"]
        self.wrist_yaw = nearest_yaw(self.wrist_yaw, gripper_yaw(env), 2 * np.pi)
        # lead the wrist by at most 1 rad, so the shortest rotation to the target is the planned one
        lead = self.wrist_yaw + float(np.clip(self.yaw - self.wrist_yaw, -1.0, 1.0))
        rot = rotate_towards(env, top_down(lead), self.speed)
        if self.phase in GRASP_PHASES:
            grasp = env.sim.data.site_xpos[self.handle_site] + self.handle_dir * self.along
            grasp = grasp + np.array([0.0, 0.0, self.grasp_depth])
            return self.grasp_step(env, obs, eef, grasp, grasp, rot)
        hold = eef - nut  # the eef, seen from the ring's centre
        on_table = nut[2] < env.table_offset[2] + NUT_HALF + 0.01
        if self.phase in ("lift", "carry", "align", "lower") and on_table and eef[2] > nut[2] + 0.04:
            return self.start_over(env, obs, eef, rot)  # slipped out of the fingers
        carry_z = PEG_TOP_Z + NUT_HALF + self.carry_height + hold[2]
        above = np.append(self.peg + self.ring_offset + hold[:2], carry_z)
        if self.phase == "lift":
            return self.rise(eef, carry_z, rot, margin=0.02, then="carry")
        if self.phase == "carry":
            there = within(eef, above, 0.02) and self.wrist_ready(env)
            return self.go(eef, above, CLOSE, rot, until=there, then="align")
        if self.phase == "align":  # settle the swinging ring right over the peg
            settled = np.linalg.norm(nut[:2] - self.peg - self.ring_offset) < 0.004
            return self.go(eef, above, CLOSE, rot, until=settled or self.steps_in_phase > 40, then="lower")
        if self.phase == "lower":
            target = above.copy()
            target[2] = PEG_TOP_Z - self.release_depth + hold[2]
            down = nut[2] < PEG_TOP_Z - self.release_depth + 0.003
            return self.go(eef, target, CLOSE, rot, until=down, then="release")
        fell_beside = on_table and np.linalg.norm(nut[:2] - self.peg) > 0.03 and eef[2] > nut[2] + 0.06
        if self.phase == "retreat" and fell_beside:  # pick it up again
            return self.start_over(env, obs, eef, rot)
        return self.release_step(eef, rot)
