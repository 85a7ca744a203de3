"""Kinematic world of the synthetic task families (synthetic tasks, not CALVIN).

A batch of B independent scenes, stepped together at 30 Hz. The end effector follows the
executed actions exactly (policy/actions.py conventions); the robot's dynamics are the
accelerator's business, not this simulator's. Each scene holds one task:

    0 reach        move the tool centre point to a goal pose           success: |ee - goal| < 2 cm
    1 pick_place   grasp a block, carry it, release it on a goal spot  success: released, < 3 cm
    2 push         push a block across the table to a goal spot        success: < 3 cm
    3 slide        grasp a drawer-like handle on a rail, slide it      success: |s - s_goal| < 1.5 cm
    4 rotate       grasp a knob and turn it to a goal angle            success: |angle err| < 0.1 rad

Object models, deliberately simple and documented:
- grasp: closing the gripper with the tool centre point within GRASP_RADIUS of the object (block,
  handle or knob) grasps it; opening releases it; drifting more than LOSE_RADIUS away while
  closed loses a handle or knob (the block is rigidly held, so it cannot be lost).
- block held: rigidly attached (position offset and yaw follow the tool); released: drops to the
  table at its resting height.
- push: below PUSH_HEIGHT above the block centre the tool is a disc of radius PUSH_RADIUS that
  pushes the block radially out of it.
- handle: moves by the tool's displacement projected on the rail, clipped to [0, rail_len].
- knob: turns by the tool's yaw change.

Observation (OBS_DIM floats, one fixed-size token standing in for the VLM's):
    ee_p 3 | ee_R[:, 0] 3 | ee_R[:, 1] 3 | gripper 1 | obj_p 3 | cos, sin obj_yaw 2 | goal_p 3 |
    cos, sin goal_yaw 2 | obj_p - ee_p 3 | goal_p - obj_p 3 | wrap(goal_yaw - obj_yaw) 1 | task 5
Object and goal positions can carry Gaussian perception noise (OBS_NOISE metres).
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from policy.actions import CLOSED, OPEN, POS_SCALE, apply, matrix_to_euler, wrap, yaw_of

FAMILIES = ("reach", "pick_place", "push", "slide", "rotate")
REACH, PICK_PLACE, PUSH, SLIDE, ROTATE = range(5)
OBS_DIM = 32
OBJ_HEIGHT = 0.05       # m, block / handle / knob centre above the table (world z = 0)
GRASP_RADIUS = 0.025
LOSE_RADIUS = 0.05
PUSH_RADIUS = 0.035
PUSH_HEIGHT = 0.03
OBS_NOISE = 0.002
TABLE_Z = 0.005         # the tool cannot go below this (table collision), a clamp
TOLERANCE = {REACH: 0.02, PICK_PLACE: 0.03, PUSH: 0.03, SLIDE: 0.015, ROTATE: 0.1}


@dataclass
class Tasks:
    """Task parameters of B scenes (arrays with leading dimension B)."""
    family: np.ndarray      # (B,) int
    obj_p: np.ndarray       # (B, 3) block / handle / knob start position
    obj_yaw: np.ndarray     # (B,) block yaw, rail direction angle, knob angle
    goal_p: np.ndarray      # (B, 3) goal position (reach: tool; others: object)
    goal_yaw: np.ndarray    # (B,) goal yaw (reach: tool yaw; rotate: knob angle)
    rail_s: np.ndarray      # (B,) slide: handle position along its rail at start
    rail_len: np.ndarray    # (B,) slide: rail length

    def __len__(self):
        return len(self.family)

    def take(self, idx) -> "Tasks":
        return Tasks(**{f.name: np.asarray(getattr(self, f.name))[idx] for f in fields(self)})

    @staticmethod
    def concat(parts) -> "Tasks":
        return Tasks(**{f.name: np.concatenate([getattr(p, f.name) for p in parts])
                        for f in fields(Tasks)})

    def as_dict(self):
        return {f.name: getattr(self, f.name) for f in fields(self)}


def rail_dir(yaw):
    return np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=-1)


class World:
    """B scenes. `step(actions)` executes one 7-D scaled action per scene."""

    def __init__(self, tasks: Tasks, ee_p, ee_R, gripper=None):
        B = len(tasks)

        self.family = np.array(tasks.family, dtype=int)
        self.ee_p = np.array(ee_p, dtype=float).reshape(B, 3)
        self.ee_R = np.array(ee_R, dtype=float).reshape(B, 3, 3)
        self.gripper = np.full(B, OPEN) if gripper is None else np.array(gripper, dtype=float)
        self.obj_p = np.array(tasks.obj_p, dtype=float)
        self.obj_yaw = np.array(tasks.obj_yaw, dtype=float)
        self.goal_p = np.array(tasks.goal_p, dtype=float)
        self.goal_yaw = np.array(tasks.goal_yaw, dtype=float)
        self.rail_s = np.array(tasks.rail_s, dtype=float)
        self.rail_len = np.array(tasks.rail_len, dtype=float)
        self.rail_base = self.obj_p - self.rail_s[:, None] * rail_dir(self.obj_yaw)
        self.grasped = np.zeros(B, dtype=bool)
        self.offset = np.zeros((B, 3))

    def __len__(self):
        return len(self.family)

    def set_tasks(self, which, tasks: Tasks):
        """Give the scenes `which` (bool (B,)) new tasks; the tool keeps its pose and gripper."""
        idx = np.flatnonzero(which)
        if len(idx) != len(tasks):
            raise ValueError(f"set_tasks: {len(idx)} scenes selected, {len(tasks)} tasks given")
        self.family[idx] = tasks.family
        self.obj_p[idx], self.obj_yaw[idx] = tasks.obj_p, tasks.obj_yaw
        self.goal_p[idx], self.goal_yaw[idx] = tasks.goal_p, tasks.goal_yaw
        self.rail_s[idx], self.rail_len[idx] = tasks.rail_s, tasks.rail_len
        self.rail_base[idx] = tasks.obj_p - tasks.rail_s[:, None] * rail_dir(tasks.obj_yaw)
        self.grasped[idx] = False
        self.offset[idx] = 0.0

    def step(self, actions, active=None):
        """Execute actions (B, 7) (scaled, clipped inside) on the scenes where `active` is True."""
        actions = np.asarray(actions, dtype=float)
        if actions.shape != (len(self), 7) or not np.all(np.isfinite(actions)):
            raise ValueError(f"World.step: actions must be finite ({len(self)}, 7), got {actions.shape}")
        p_new, R_new = apply(self.ee_p, self.ee_R, actions[:, :6])
        self.move(p_new, R_new, actions[:, 6], active)

    def move(self, p_new, R_new, gripper_action, active=None):
        """Put the tool at poses (B, 3), (B, 3, 3) (lifted to TABLE_Z if below it) with the
        gripper commands (B,) (> 0 open) on the scenes where `active` is True, and let the
        objects follow. `step` moves it to where its actions say; a robot in the loop moves it
        to where the robot's tool is (sim/policy_loop.py)."""
        p_new, R_new = np.array(p_new, dtype=float), np.asarray(R_new, dtype=float)
        if (p_new.shape != (len(self), 3) or R_new.shape != (len(self), 3, 3)
                or not (np.all(np.isfinite(p_new)) and np.all(np.isfinite(R_new)))):
            raise ValueError(f"World.move: poses must be finite ({len(self)}, 3), "
                             f"({len(self)}, 3, 3), got {p_new.shape}, {R_new.shape}")
        act = np.ones(len(self), bool) if active is None else np.asarray(active, bool)
        p_new[:, 2] = np.maximum(p_new[:, 2], TABLE_Z)
        dp = np.where(act[:, None], p_new - self.ee_p, 0.0)
        dyaw = np.where(act, wrap(yaw_of(R_new) - yaw_of(self.ee_R)), 0.0)
        self.ee_p = np.where(act[:, None], p_new, self.ee_p)
        self.ee_R = np.where(act[:, None, None], R_new, self.ee_R)
        grip_new = np.where(np.asarray(gripper_action) > 0, OPEN, CLOSED)
        grip_new = np.where(act, grip_new, self.gripper)
        closing = (self.gripper == OPEN) & (grip_new == CLOSED)
        opening = (self.gripper == CLOSED) & (grip_new == OPEN)
        self.gripper = grip_new
        fam = self.family
        graspable = (fam == PICK_PLACE) | (fam == SLIDE) | (fam == ROTATE)

        # Objects move with the tool as it was before this step's grasp change.
        held = self.grasped & act
        blk = held & (fam == PICK_PLACE)
        self.obj_p[blk] = self.ee_p[blk] + self.offset[blk]
        self.obj_yaw[blk] += dyaw[blk]
        sld = held & (fam == SLIDE)
        if np.any(sld):
            u = rail_dir(self.obj_yaw[sld])
            s = np.clip(self.rail_s[sld] + np.sum(dp[sld] * u, axis=1), 0.0, self.rail_len[sld])
            self.rail_s[sld] = s
            self.obj_p[sld] = self.rail_base[sld] + s[:, None] * u
        rot = held & (fam == ROTATE)
        self.obj_yaw[rot] += dyaw[rot]
        psh = act & (fam == PUSH) & (self.ee_p[:, 2] < self.obj_p[:, 2] + PUSH_HEIGHT)
        if np.any(psh):
            d = self.obj_p[psh, :2] - self.ee_p[psh, :2]
            dist = np.linalg.norm(d, axis=1)
            inside = dist < PUSH_RADIUS
            safe = np.where(dist > 1e-9, dist, 1.0)
            pushed = self.ee_p[psh, :2] + d / safe[:, None] * PUSH_RADIUS
            self.obj_p[psh, :2] = np.where(inside[:, None], pushed, self.obj_p[psh, :2])

        near = np.linalg.norm(self.obj_p - self.ee_p, axis=1)
        grab = closing & graspable & (near < GRASP_RADIUS) & act
        self.grasped |= grab
        self.offset[grab] = self.obj_p[grab] - self.ee_p[grab]
        lost = self.grasped & (fam != PICK_PLACE) & (near > LOSE_RADIUS)
        release = (opening & act & self.grasped) | lost
        drop = release & (fam == PICK_PLACE)
        self.obj_p[drop, 2] = OBJ_HEIGHT
        self.grasped &= ~release

    def success(self):
        fam = self.family
        ee_err = np.linalg.norm(self.ee_p - self.goal_p, axis=1)
        obj_err = np.linalg.norm(self.obj_p[:, :2] - self.goal_p[:, :2], axis=1)
        slide_err = np.linalg.norm(self.obj_p - self.goal_p, axis=1)
        rot_err = np.abs(wrap(self.obj_yaw - self.goal_yaw))
        tol = np.array([TOLERANCE[f] for f in range(5)])[fam]
        err = np.select([fam == REACH, fam == PICK_PLACE, fam == PUSH, fam == SLIDE],
                        [ee_err, obj_err, obj_err, slide_err], rot_err)
        ok = err < tol
        return ok & ~((fam == PICK_PLACE) & self.grasped)

    def observe(self, rng=None):
        """(B, OBS_DIM) observations; with `rng`, object and goal positions carry noise."""
        obs = observation(self.ee_p, self.ee_R, self.gripper, self.obj_p, self.obj_yaw,
                          self.goal_p, self.goal_yaw, self.family)
        return obs if rng is None else add_perception_noise(obs, rng)

    def pose6(self):
        """(B, 6) end-effector position (m) and extrinsic xyz Euler angles (rad)."""
        return np.concatenate([self.ee_p, matrix_to_euler(self.ee_R)], axis=1)


_OBJ, _GOAL, _OBJ_REL, _GOAL_REL = slice(10, 13), slice(15, 18), slice(20, 23), slice(23, 26)
_REL_SCALE = POS_SCALE / 10.0


def add_perception_noise(obs, rng, sigma=OBS_NOISE):
    """Observations with Gaussian noise (sigma m) on the object and goal positions, and on the
    relative vectors derived from them (consistently)."""
    obs = np.array(obs, dtype=float)
    n_obj = rng.normal(0.0, sigma, obs.shape[:-1] + (3,))
    n_goal = rng.normal(0.0, sigma, obs.shape[:-1] + (3,))
    obs[..., _OBJ] += n_obj
    obs[..., _GOAL] += n_goal
    obs[..., _OBJ_REL] += n_obj * _REL_SCALE
    obs[..., _GOAL_REL] += (n_goal - n_obj) * _REL_SCALE
    return obs


def observation(ee_p, ee_R, gripper, obj_p, obj_yaw, goal_p, goal_yaw, family):
    family = np.asarray(family, dtype=int)
    onehot = np.eye(len(FAMILIES))[family]
    obs = np.concatenate([
        ee_p, ee_R[..., :, 0], ee_R[..., :, 1], np.asarray(gripper, float)[..., None],
        obj_p, np.cos(obj_yaw)[..., None], np.sin(obj_yaw)[..., None],
        goal_p, np.cos(goal_yaw)[..., None], np.sin(goal_yaw)[..., None],
        (obj_p - ee_p) * _REL_SCALE, (goal_p - obj_p) * _REL_SCALE,
        wrap(np.asarray(goal_yaw) - np.asarray(obj_yaw))[..., None], onehot], axis=-1)
    assert obs.shape[-1] == OBS_DIM
    return obs
