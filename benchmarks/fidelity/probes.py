"""World-fidelity probes (issue 13): the same scripted probes on either backend.

Run under the interpreter that has the backend installed; it writes one JSON file:

    /tmp/peer-venv/bin/python benchmarks/fidelity/probes.py --backend mujoco --out mujoco.json
    .venv/bin/python          benchmarks/fidelity/probes.py --backend mamic  --out mamic.json

`run.py` (next to this file) runs both and prints the joined table.

Backends (the only backend-specific code is `BACKENDS` and `versions()`):
- mujoco: Gymnasium-Robotics' FetchReach/Push/Slide/PickAndPlace-v4 (`gymnasium_robotics`).
- mamic:  mamic/Reach/Push/Slide/PickAndPlace-v0 (the installed `mamic` module).
Both are used through the gymnasium API only: `gym.make(id).unwrapped` (so that the
50-step TimeLimit of the Fetch ids does not cut the longer probes short; neither env
changes its physics after step 50), `reset(seed=...)` and `step(action)`.

What the probes read, all from the 25-dim observation, whose layout is Fetch's in both
(FETCH_SPEC.md section 1.7; mamic README "Scenes"):
    [0:3] grip position, [3:6] object position, [9:11] finger openings (r, l),
    [11:14] object Euler angles, [17:20] object angular velocity * dt,
    [20:23] grip velocity * dt, [23:25] finger velocities * dt;   dt = 0.04 s.
Speeds of the gripper and the object are finite differences of the positions
(displacement per step / 0.04 s), the same arithmetic on both backends, so that the
velocity *observations* are tested on their own (probe `fingers`/`gripper`).

How a known initial state is made without state-setting hooks (neither backend has
one through gymnasium; mamic's reset takes no options):
- Object placement: resets are drawn from a fixed range of seeds and only those whose
  object lies inside a stated box are kept (`pick_seeds`). The two backends draw
  different positions for the same seed, but every kept reset has its object in the
  same region, and every probe is defined relative to the object's measured position.
- Gripper placement: from the reset state (the gripper starts at Fetch's initial
  grip position in both) the gripper is scripted with a proportional controller
  (`move_to`): lifted 8 cm, carried above the target point, lowered, then held still
  until it has settled (< 1 mm per step). Table-height targets use the gripper's
  measured resting height at reset (it rests pressed on the table in Push/Slide).
The probes and their definitions are in the docstrings of the `probe_*` functions.
"""
import argparse
import json
import math
import os
import sys
import time

import numpy as np
import gymnasium as gym

DT = 0.04
ACTION_SCALE = 0.05

BACKENDS = {
    "mujoco": {
        "module": "gymnasium_robotics",
        "ids": {"reach": "FetchReach-v4", "push": "FetchPush-v4", "slide": "FetchSlide-v4",
                "pick": "FetchPickAndPlace-v4"},
    },
    "mamic": {
        "module": "mamic",
        "ids": {"reach": "mamic/Reach-v0", "push": "mamic/Push-v0", "slide": "mamic/Slide-v0",
                "pick": "mamic/PickAndPlace-v0"},
    },
}


def versions(backend):
    out = {"python": sys.version.split()[0], "gymnasium": gym.__version__, "numpy": np.__version__}
    if backend == "mujoco":
        import mujoco
        import gymnasium_robotics
        out["mujoco"] = mujoco.__version__
        out["gymnasium_robotics"] = gymnasium_robotics.__version__
    else:
        import mamic
        so = os.path.join(os.path.dirname(mamic.__file__), "_mamic.abi3.so")
        out["mamic"] = mamic.__version__
        out["mamic_module"] = os.path.dirname(mamic.__file__)
        if os.path.exists(so):
            out["mamic_so_mtime_utc"] = time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(os.path.getmtime(so)))
    return out


# ----------------------------------------------------------------------------- helpers

class Runner:
    """One backend's envs (one per task, re-used across resets) and a step counter."""

    def __init__(self, backend):
        self.backend = backend
        mod = __import__(BACKENDS[backend]["module"])
        if backend == "mujoco":
            gym.register_envs(mod)
        self.ids = BACKENDS[backend]["ids"]
        self.envs = {}
        self.steps = 0

    def env(self, task):
        if task not in self.envs:
            self.envs[task] = gym.make(self.ids[task]).unwrapped
        return self.envs[task]

    def reset(self, task, seed):
        o, _ = self.env(task).reset(seed=int(seed))
        return o

    def step(self, task, action):
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0).astype(np.float32)
        o, _, _, _, _ = self.env(task).step(a)
        self.steps += 1
        return o


def grip(o):
    return np.array(o["observation"][0:3], dtype=np.float64)


def obj(o):
    return np.array(o["observation"][3:6], dtype=np.float64)


def euler2mat(euler):
    """gymnasium_robotics.utils.rotations.euler2mat (the inverse of the obs' mat2euler)."""
    ai, aj, ak = -euler[2], -euler[1], -euler[0]
    si, sj, sk = math.sin(ai), math.sin(aj), math.sin(ak)
    ci, cj, ck = math.cos(ai), math.cos(aj), math.cos(ak)
    cc, cs, sc, ss = ci * ck, ci * sk, si * ck, si * sk
    return np.array([[cj * ci, cj * si, -sj],
                     [sj * cs - sc, sj * ss + cc, cj * sk],
                     [sj * cc + ss, sj * sc - cs, cj * ck]])


def rot_angle(e0, e1):
    """Angle (rad) of the rotation between two Euler-angle observations."""
    r = euler2mat(e0).T @ euler2mat(e1)
    return float(math.acos(max(-1.0, min(1.0, (np.trace(r) - 1.0) / 2.0))))


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def p_action(g, target, gain=10.0, g3=0.0):
    """Proportional position action: a = gain * (target - grip) [m], clipped to [-1, 1]."""
    a = np.clip(gain * (np.asarray(target) - g), -1.0, 1.0)
    return [a[0], a[1], a[2], g3]


def settle(r, task, o, g3=0.0, max_steps=15, hold=None):
    """Hold still (at `hold` if given, else zero action) until the grip moves < 1 mm/step."""
    for _ in range(max_steps):
        g0 = grip(o)
        a = p_action(g0, hold) if hold is not None else [0, 0, 0, g3]
        a[3] = g3
        o = r.step(task, a)
        if np.linalg.norm(grip(o) - g0) < 0.001:
            break
    return o


def move_to(r, task, o, target, tol=0.003, max_steps=60, gain=10.0, g3=0.0):
    for _ in range(max_steps):
        g = grip(o)
        if np.linalg.norm(np.asarray(target) - g) < tol:
            break
        o = r.step(task, p_action(g, target, gain, g3))
    return o


def place_gripper(r, task, o, target, lift=0.08, g3=0.0):
    """Lift, carry above `target`, lower onto it, settle. Returns the observation."""
    g = grip(o)
    o = move_to(r, task, o, [g[0], g[1], g[2] + lift], g3=g3)
    o = move_to(r, task, o, [target[0], target[1], target[2] + lift], g3=g3)
    o = move_to(r, task, o, target, tol=0.002, g3=g3)
    return settle(r, task, o, g3=g3, hold=target)


def pick_seeds(r, task, n, box, first=0, limit=4000):
    """The first `n` seeds from `first` whose reset puts the object inside `box`
    ((xmin, xmax), (ymin, ymax))."""
    out = []
    for s in range(first, first + limit):
        p = obj(r.reset(task, s))
        if box[0][0] <= p[0] <= box[0][1] and box[1][0] <= p[1] <= box[1][1]:
            out.append(s)
            if len(out) == n:
                return out
    raise RuntimeError(f"only {len(out)} resets of {task} put the object in {box}")


def fd_speeds(xy):
    """Speeds (m/s) between consecutive xy samples."""
    xy = np.asarray(xy)
    return np.linalg.norm(np.diff(xy, axis=0), axis=1) / DT


def fit_decel(speeds, lo, hi, after):
    """Minus the slope (m/s^2) of speed vs time over the samples after index `after`
    with lo < speed < hi; None with fewer than 3 such samples."""
    idx = [i for i in range(after + 1, len(speeds)) if lo < speeds[i] < hi]
    if len(idx) < 3:
        return None
    t = np.array(idx) * DT
    return float(-np.polyfit(t, speeds[idx], 1)[0])


def mean(xs):
    xs = [x for x in xs if x is not None]
    return float(np.mean(xs)) if xs else None


# ----------------------------------------------------------------------------- probes

def probe_gripper(r, cfg):
    """Free-air gripper kinematics (PickAndPlace, gripper at its reset height, moving
    along y, where neither arm meets a limit within 0.3 m; along x both slow down after
    5-6 steps): from rest, 8 steps at a = (0, -1, 0); after a fresh reset, from rest 15
    steps at a = (0, +0.1, 0). dx below is the grip's y travel per step.
    - travel per step at |a| = 1: mean |dx| over steps 3-8; top speed: max |dx| / dt;
    - first step from rest: |dx| of step 1;
    - grip-velocity observation / per-step travel: mean of |obs[21]| / |dx|, steps 3-8;
    - low-action gain: mean |dx| over steps 6-15 at |a| = 0.1, divided by 0.05 * 0.1."""
    res = {k: [] for k in ("travel", "top", "first", "velobs", "gain")}
    for seed in cfg["seeds_small"]:
        o = r.reset("pick", seed)
        o = settle(r, "pick", o, hold=grip(o))
        xs, vobs = [grip(o)[1]], []
        for _ in range(8):
            o = r.step("pick", [0, -1, 0, 0])
            xs.append(grip(o)[1])
            vobs.append(abs(o["observation"][21]))
        dx = np.abs(np.diff(xs))
        res["travel"].append(float(dx[2:].mean()))
        res["top"].append(float(dx.max() / DT))
        res["first"].append(float(dx[0]))
        res["velobs"].append(float(np.mean(np.array(vobs[2:]) / dx[2:])))
        o = r.reset("pick", seed)
        o = settle(r, "pick", o, hold=grip(o))
        xs = [grip(o)[1]]
        for _ in range(15):
            o = r.step("pick", [0, 0.1, 0, 0])
            xs.append(grip(o)[1])
        dx = np.abs(np.diff(xs))
        res["gain"].append(float(dx[5:].mean() / (ACTION_SCALE * 0.1)))
    return {
        "grip_travel_per_step": mean(res["travel"]),
        "grip_top_speed": mean(res["top"]),
        "grip_first_step": mean(res["first"]),
        "grip_velobs_fraction": mean(res["velobs"]),
        "grip_low_action_gain": mean(res["gain"]),
    }


def probe_fingers(r, cfg):
    """Fingers (PickAndPlace, gripper held still in the air at its reset position, the
    block >= 10 cm away): close for 6 steps (a3 = -1), open for 10 (a3 = +1), close for
    10 (a3 = -1). Width w = obs[9] + obs[10].
    - steps to open / close: the first step at which w has covered 95 % of the way to
      its value after the 10 steps;
    - finger-velocity observation while opening: the peak of obs[23] + obs[24] (m/step),
      and that peak over the width's largest per-step change (1 = the observation
      equals the travel)."""
    res = {k: [] for k in ("open", "close", "vpeak", "vfrac", "wopen")}
    for seed in cfg["seeds_small"]:
        o = r.reset("pick", seed)
        hold = grip(o)
        for _ in range(6):
            o = r.step("pick", p_action(grip(o), hold, g3=-1.0))
        for phase, g3 in (("open", 1.0), ("close", -1.0)):
            w = [o["observation"][9] + o["observation"][10]]
            v = []
            for _ in range(10):
                o = r.step("pick", p_action(grip(o), hold, g3=g3))
                w.append(o["observation"][9] + o["observation"][10])
                v.append(o["observation"][23] + o["observation"][24])
            w = np.array(w)
            goal = w[0] + 0.95 * (w[-1] - w[0])
            done = [i for i in range(1, 11) if (w[i] >= goal if g3 > 0 else w[i] <= goal)]
            res[phase].append(done[0] if done else None)
            if phase == "open":
                res["wopen"].append(float(w[-1]))
                vmax = float(np.max(np.abs(v)))
                res["vpeak"].append(vmax)
                dw = float(np.max(np.abs(np.diff(w))))
                res["vfrac"].append(vmax / dw if dw > 0 else None)
    return {
        "finger_steps_open": mean(res["open"]),
        "finger_steps_close": mean(res["close"]),
        "finger_velobs_peak_open": mean(res["vpeak"]),
        "finger_velobs_fraction_open": mean(res["vfrac"]),
        "finger_width_open": mean(res["wopen"]),
    }


def probe_slide(r, cfg):
    """Slide stroke (Slide, low-friction puck): the gripper is placed at table height
    10 cm behind the puck's centre (x - 0.10, same y), then 5 steps at a = (+1, 0, 0),
    then a = 0 for the rest; the puck is followed for `slide_steps` steps from the start
    of the stroke. Resets kept: puck x in [0.92, 1.04] (so that the stroke ends inside
    both grippers' reach).
    - gripper speed: max finite-difference grip speed during the stroke;
    - launch speed: max puck speed; decelerations: minus the slope of puck speed vs time
      after the peak, over the samples above 0.3 m/s and over 0.05-0.25 m/s;
    - creep speed: mean puck speed over the last 10 steps followed (steps 90-100; 50-60
      with --quick): 0 = stopped (MuJoCo's puck keeps creeping at a constant speed);
    - travel by step 50: |puck xy(50) - puck xy(0)|; coast: puck travel from the peak
      to the last step (used for the longest shot);
    - contact offset: min over the stroke of puck x - grip x;
    - rest drift: puck xy travel over 40 zero-action steps from the reset (first 3
      kept seeds, before the stroke episode)."""
    keys = ("gripv", "launch", "dec_fast", "dec_slow", "creep", "travel50", "coast", "offset", "stop", "disturbed")
    res = {k: [] for k in keys}
    seeds = pick_seeds(r, "slide", cfg["n_slide"], ((0.92, 1.04), (0.0, 2.0)), first=1000)
    drift = []
    for seed in seeds[:3]:
        o = r.reset("slide", seed)
        p0 = obj(o)
        for _ in range(40):
            o = r.step("slide", [0, 0, 0, 0])
        drift.append(float(np.linalg.norm(obj(o)[:2] - p0[:2])))
    for seed in seeds:
        o = r.reset("slide", seed)
        z0 = grip(o)[2]
        p0 = obj(o)
        o = place_gripper(r, "slide", o, [p0[0] - 0.10, p0[1], z0])
        p_start = obj(o)
        res["disturbed"].append(float(np.linalg.norm(p_start[:2] - p0[:2])))
        puck, gr = [p_start[:2]], [grip(o)[:2]]
        for t in range(cfg["slide_steps"]):
            a = [1, 0, 0, 0] if t < 5 else [0, 0, 0, 0]
            o = r.step("slide", a)
            puck.append(obj(o)[:2])
            gr.append(grip(o)[:2])
        puck, gr = np.array(puck), np.array(gr)
        sp = fd_speeds(puck)
        gs = fd_speeds(gr[:7])
        peak = int(np.argmax(sp))
        res["gripv"].append(float(gs.max()))
        res["launch"].append(float(sp[peak]))
        res["dec_fast"].append(fit_decel(sp, 0.3, 10.0, peak))
        res["dec_slow"].append(fit_decel(sp, 0.05, 0.25, peak))
        res["creep"].append(float(sp[-10:].mean()))
        res["travel50"].append(float(np.linalg.norm(puck[50] - puck[0])))
        res["coast"].append(float(np.linalg.norm(puck[-1] - puck[peak + 1])))
        res["offset"].append(float(np.min(puck[:8, 0] - gr[:8, 0])))
        stopped = [i for i in range(peak, len(sp)) if sp[i] < 0.01]
        res["stop"].append(stopped[0] + 1 if stopped else None)
    return {
        "slide_seeds": seeds,
        "slide_grip_speed": mean(res["gripv"]),
        "slide_launch_speed": mean(res["launch"]),
        "slide_decel_fast": mean(res["dec_fast"]),
        "slide_decel_slow": mean(res["dec_slow"]),
        "slide_creep_speed": mean(res["creep"]),
        "slide_travel50": mean(res["travel50"]),
        "slide_coast": mean(res["coast"]),
        "slide_contact_offset": mean(res["offset"]),
        "slide_stop_step": mean(res["stop"]),
        "slide_setup_disturbance": max(res["disturbed"]),
        "slide_rest_drift": mean(drift),
        "slide_per_seed_launch": res["launch"],
        "slide_per_seed_travel50": res["travel50"],
        "slide_per_seed_creep": res["creep"],
    }


def reach_line(r, task, y):
    """Max grip x when driven along +x at table height (the reset resting height) at
    world y, from the reset x (a = +1 in x, P-control holding y and z), 40 steps."""
    # a reset whose object is out of the line's way (> 7 cm from it in y, or behind)
    for seed in range(2000, 4000):
        o = r.reset(task, seed)
        g, p = grip(o), obj(o)
        if abs(p[1] - y) > 0.07 or p[0] < g[0] - 0.08:
            break
    z0 = g[2]
    o = place_gripper(r, task, o, [g[0], y, z0])
    xmax, dz = grip(o)[0], 0.0
    for _ in range(40):
        gg = grip(o)
        a = p_action(gg, [gg[0], y, z0])
        a[0] = 1.0
        o = r.step(task, a)
        xmax = max(xmax, grip(o)[0])
        dz = max(dz, abs(grip(o)[2] - z0))
    return float(xmax), float(dz)


def probe_reach(r, cfg):
    """Reach.
    - table-height reach on the slide and push tables: reach_line at several y (the
      goal/object y range); the reach at other y is interpolated linearly;
    - pick-and-place free reach: max grip x driving +x at the reset height (z 0.535),
      y 0.749, 40 steps."""
    out = {}
    for task, ys in (("slide", cfg["slide_ys"]), ("push", cfg["push_ys"])):
        xs, dzs = zip(*[reach_line(r, task, y) for y in ys])
        out[f"{task}_reach_ys"] = list(ys)
        out[f"{task}_reach_xs"] = list(xs)
        out[f"{task}_reach_dz"] = float(max(dzs))
    o = r.reset("pick", 0)
    g = grip(o)
    xmax = g[0]
    for _ in range(40):
        gg = grip(o)
        a = p_action(gg, [gg[0], g[1], g[2]])
        a[0] = 1.0
        o = r.step("pick", a)
        xmax = max(xmax, grip(o)[0])
    out["pick_reach_x"] = float(xmax)
    out["slide_reach_x_mid"] = float(np.interp(0.749, out["slide_reach_ys"], out["slide_reach_xs"]))
    out["push_reach_x_mid"] = float(np.interp(0.749, out["push_reach_ys"], out["push_reach_xs"]))
    return out


def probe_push(r, cfg):
    """Pushing the 5 cm block (Push): the gripper is placed at table height 7 cm behind
    the block's centre (x - 0.07) and `off` to its +y side, then pushes 15 steps at
    a_x = +0.5 (P-control holding y and z), then 5 steps at rest. Resets kept: block x in
    [1.20, 1.28], y in [0.65, 0.85].
    - yaw: change of obs[13] (unwrapped) from the start to the end;
    - slide along the pusher: |change of (block y - grip y)|;
    - advance: block x travel;
    - centred push (off = 0) also: rocking = max |roll|, |pitch| (obs[11:13]) during the
      push; peak angular velocity = max |obs[17:20]| (rad/step); block speed ratio =
      block dx / grip dx over push steps 11-15; contact offset = min block x - grip x."""
    seeds = pick_seeds(r, "push", cfg["n_push"], ((1.20, 1.28), (0.65, 0.85)), first=5000)
    out = {"push_seeds": seeds}
    for off in (0.0, 0.015, 0.02, 0.03):
        rows = {k: [] for k in ("yaw", "slide", "adv", "rock", "angv", "ratio", "offset")}
        for seed in seeds:
            o = r.reset("push", seed)
            z0 = grip(o)[2]
            b0 = obj(o)
            o = place_gripper(r, "push", o, [b0[0] - 0.07, b0[1] + off, z0])
            b1, e1 = obj(o), o["observation"][11:14].copy()
            y_hold = grip(o)[1]
            rel0 = b1[1] - grip(o)[1]
            yaw_prev, yaw_acc = e1[2], 0.0
            bx, gx, rock, angv, gap = [b1[0]], [grip(o)[0]], 0.0, 0.0, []
            for t in range(20):
                gg = grip(o)
                a = p_action(gg, [gg[0], y_hold, z0])
                a[0] = 0.5 if t < 15 else 0.0
                o = r.step("push", a)
                ob = o["observation"]
                yaw_acc += wrap(ob[13] - yaw_prev)
                yaw_prev = ob[13]
                if t < 15:
                    bx.append(ob[3])
                    gx.append(ob[0])
                    rock = max(rock, abs(wrap(ob[11] - e1[0])), abs(wrap(ob[12] - e1[1])))
                    angv = max(angv, float(np.linalg.norm(ob[17:20])))
                    gap.append(ob[3] - ob[0])
            b2 = obj(o)
            rows["yaw"].append(yaw_acc)
            rows["slide"].append(abs((b2[1] - grip(o)[1]) - rel0))
            rows["adv"].append(float(b2[0] - b1[0]))
            rows["rock"].append(rock)
            rows["angv"].append(angv)
            bx, gx = np.array(bx), np.array(gx)
            rows["ratio"].append(float((bx[15] - bx[10]) / (gx[15] - gx[10])))
            rows["offset"].append(float(min(gap)))
        tag = f"{int(round(off * 1000))}mm"
        out[f"push_yaw_{tag}"] = mean(rows["yaw"])
        out[f"push_slide_{tag}"] = mean(rows["slide"])
        out[f"push_advance_{tag}"] = mean(rows["adv"])
        out[f"push_per_seed_yaw_{tag}"] = rows["yaw"]
        if off == 0.0:
            out["push_rocking"] = mean(rows["rock"])
            out["push_peak_angvel"] = mean(rows["angv"])
            out["push_speed_ratio"] = mean(rows["ratio"])
            out["push_contact_offset"] = mean(rows["offset"])
    return out


def probe_resets(r, cfg, reach):
    """Reset statistics over seeds 0..n_resets-1 (resets only, no steps).
    - push solved at reset: share with |achieved - desired| < 0.05 (seeds
      0..n_push_solved-1: a ~7 % share needs many resets for a 10 % comparison);
    - push resets needing a detour: block x + contact offset (the gripper must stand on
      the block's far side to push it back towards the robot) beyond the table-height
      reach at the block's y;
    - slide goals the gripper can reach itself: goal x <= table-height reach at goal y;
    - slide goals beyond the longest shot: goal x - 0.05 > reach + contact offset + coast
      (a derived bound: the full-speed stroke's coast added at the reach limit);
    - pick goals: kept for the pick-reach probe (max goal x reported)."""
    n = cfg["n_resets"]
    push_solved = push_detour = 0
    for s in range(cfg["n_push_solved"]):
        o = r.reset("push", s)
        if np.linalg.norm(o["achieved_goal"] - o["desired_goal"]) < 0.05:
            push_solved += 1
    for s in range(n):
        o = r.reset("push", s)
        p = obj(o)
        lim = np.interp(p[1], reach["push_reach_ys"], reach["push_reach_xs"])
        if p[0] + reach["push_contact_offset"] > lim:
            push_detour += 1
    slide_own = slide_beyond = 0
    for s in range(n):
        o = r.reset("slide", s)
        gx, gy = o["desired_goal"][0], o["desired_goal"][1]
        lim = np.interp(gy, reach["slide_reach_ys"], reach["slide_reach_xs"])
        if gx <= lim:
            slide_own += 1
        if gx - 0.05 > lim + reach["slide_contact_offset"] + reach["slide_coast"]:
            slide_beyond += 1
    return {
        "push_solved_at_reset": push_solved / cfg["n_push_solved"],
        "n_push_solved": cfg["n_push_solved"],
        "push_detour_share": push_detour / n,
        "slide_goals_gripper_reachable": slide_own / n,
        "slide_goals_beyond_longest_shot": slide_beyond / n,
        "n_resets": n,
    }


def carrier_reset(r, task, point, first=9000, clear=0.09):
    """A reset whose object is more than `clear` (xy) from `point`, so that it cannot
    stand in the gripper's way there (goals do not depend on the reset's object)."""
    for s in range(first, first + 500):
        o = r.reset(task, s)
        if np.linalg.norm(obj(o)[:2] - np.asarray(point)[:2]) > clear:
            return o
    raise RuntimeError("no carrier reset")


def probe_pick_goals(r, cfg):
    """Pick goals out of reach (PickAndPlace): the goals of resets 0..n_pick_goals-1 are
    each tried from a carrier reset whose block is > 9 cm away from the goal (so the
    block cannot obstruct); the gripper is steered (P gain 10) to the goal's xy at
    max(goal z, 0.55), then to the goal, 40 steps in all. Out of reach: the grip never
    comes within 5 cm of the goal (the success threshold; a held block sits at the
    grip); 'not exact': never within 1 cm."""
    far = inexact = 0
    gmax = 0.0
    n = cfg["n_pick_goals"]
    for s in range(n):
        goal = np.array(r.reset("pick", s)["desired_goal"])
        gmax = max(gmax, goal[0])
        o = carrier_reset(r, "pick", goal)
        o = move_to(r, "pick", o, [goal[0], goal[1], max(goal[2], 0.55)], tol=0.01, max_steps=20)
        best = np.linalg.norm(grip(o) - goal)
        for _ in range(20):
            o = r.step("pick", p_action(grip(o), goal))
            best = min(best, np.linalg.norm(grip(o) - goal))
            if best < 0.005:
                break
        far += int(best >= 0.05)
        inexact += int(best >= 0.01)
    return {"pick_goals_out_of_reach": far / n, "pick_goals_not_exact": inexact / n,
            "pick_goal_max_x": float(gmax)}


def probe_perch(r, cfg):
    """Perching (PickAndPlace, seeds 0..n_perch-1): a fast open approach, a = 15 *
    (block + (0, 0, 0.03) - grip), a3 = +1, re-aimed every step at the block's current
    position; reached if the grip comes within 5 mm of that point (the baselines demo's
    tolerance) within 50 steps (the rest perch on the block or stall). Also the mean
    steps taken by the reached ones."""
    n = cfg["n_perch"]
    reached, steps = 0, []
    for s in range(n):
        o = r.reset("pick", s)
        for t in range(50):
            target = obj(o) + np.array([0, 0, 0.03])
            if np.linalg.norm(target - grip(o)) < 0.005:
                reached += 1
                steps.append(t)
                break
            o = r.step("pick", p_action(grip(o), target, gain=15.0, g3=1.0))
    return {"perch_reached_share": reached / n, "perch_mean_steps": mean(steps)}


def probe_held_turn(r, cfg):
    """A held cube turning in the grasp (PickAndPlace, seeds 0..n_turn-1): open, to 3 cm
    above the block (P gain 10, a3 = +1, tol 5 mm, <= 25 steps), down to the block's
    centre (open, tol 4 mm, <= 10 steps), close hard (a3 = -1, 4 steps held still), lift
    15 cm (P gain 15) for 8 steps, then carry at that height towards the goal's xy (P
    gain 15) for 27 steps, a3 = -1 throughout. Turned = the block's rotation from its
    reset orientation (from the Euler-angle observation) exceeds 45 deg at a step while
    it is off the table (z > rest + 1 cm); on MuJoCo those that turn go to ~90 deg, a
    quarter turn. Also: episodes still holding the block at the end (z > rest + 10 cm)
    and the mean of the max rotation while held (deg)."""
    n = cfg["n_turn"]
    turned, kept, rot = 0, 0, []
    for s in range(n):
        o = r.reset("pick", s)
        e0 = o["observation"][11:14].copy()
        z_rest = obj(o)[2]
        o = move_to(r, "pick", o, obj(o) + [0, 0, 0.03], tol=0.005, max_steps=25, g3=1.0)
        o = move_to(r, "pick", o, obj(o), tol=0.004, max_steps=10, g3=1.0)
        for _ in range(4):
            o = r.step("pick", p_action(grip(o), grip(o), g3=-1.0))
        g0 = grip(o)
        maxrot = 0.0
        for t in range(35):
            g = grip(o)
            goal = o["desired_goal"]
            tgt = [g0[0], g0[1], g0[2] + 0.15] if t < 8 else [goal[0], goal[1], g0[2] + 0.15]
            o = r.step("pick", p_action(g, tgt, gain=15.0, g3=-1.0))
            if obj(o)[2] > z_rest + 0.01:
                maxrot = max(maxrot, rot_angle(e0, o["observation"][11:14]))
        kept += int(obj(o)[2] > z_rest + 0.10)
        turned += int(maxrot > math.radians(45))
        rot.append(math.degrees(maxrot))
    return {"held_turned": turned, "held_kept": kept, "held_n": n,
            "held_turned_share": turned / n, "held_max_rot_deg": mean(rot)}


def probe_demo(r, cfg):
    """The baselines scripted pick-and-place demo (fetch_data_generation.py) as written:
    gain 6; to 3 cm above the block with a3 = +0.05 (tol 5 mm); down to the block with
    a3 = -0.005 (tol 5 mm); to the goal with a3 = -0.005 (tol 1 cm); 50 steps, seeds
    0..n_demo-1. Success = |achieved - desired| < 0.05 at the last step (FETCH_SPEC 1.8:
    0.96 on MuJoCo v4). Also the share that ever finished the descent (phase 2)."""
    n = cfg["n_demo"]
    success, descended = 0, 0
    for s in range(n):
        o = r.reset("pick", s)
        phase = 0
        for t in range(50):
            rel = o["observation"][6:9]
            if phase == 0:
                aim = rel + np.array([0, 0, 0.03])
                if np.linalg.norm(aim) < 0.005:
                    phase = 1
            if phase == 1:
                aim = rel
                if np.linalg.norm(aim) < 0.005:
                    phase = 2
            if phase >= 2:
                aim = np.array(o["desired_goal"]) - obj(o)
                if np.linalg.norm(aim) < 0.01:
                    aim = np.zeros(3)
            a = np.clip(6.0 * aim, -1, 1)
            g3 = 0.05 if phase == 0 else -0.005
            o = r.step("pick", [a[0], a[1], a[2], g3])
        success += int(np.linalg.norm(o["achieved_goal"] - o["desired_goal"]) < 0.05)
        descended += int(phase >= 2)
    return {"demo_success": success / n, "demo_descended": descended / n}


CONFIGS = {
    "full": dict(seeds_small=[0, 1, 2], n_slide=10, slide_steps=100, n_push=8, n_resets=2000,
                 n_push_solved=10000, n_pick_goals=400, n_perch=300, n_turn=40, n_demo=50,
                 slide_ys=[0.45, 0.6, 0.75, 0.9, 1.05], push_ys=[0.6, 0.7, 0.8, 0.9]),
    "quick": dict(seeds_small=[0], n_slide=3, slide_steps=60, n_push=2, n_resets=500,
                  n_push_solved=1000, n_pick_goals=60, n_perch=50, n_turn=10, n_demo=20,
                  slide_ys=[0.45, 0.75, 1.05], push_ys=[0.6, 0.75, 0.9]),
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--backend", choices=sorted(BACKENDS), required=True)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", required=True)
    ap.add_argument("--only", default="", help="comma-separated probe names (debugging)")
    args = ap.parse_args()
    cfg = CONFIGS["quick" if args.quick else "full"]
    r = Runner(args.backend)
    only = set(filter(None, args.only.split(",")))
    results, timings = {}, {}

    def run(name, fn, *a):
        if only and name not in only:
            return {}
        t0, s0 = time.time(), r.steps
        out = fn(r, cfg, *a)
        timings[name] = {"seconds": round(time.time() - t0, 2), "steps": r.steps - s0}
        print(f"[{args.backend}] {name}: {timings[name]['seconds']} s, {timings[name]['steps']} steps",
              file=sys.stderr, flush=True)
        results.update(out)
        return out

    run("gripper", probe_gripper)
    run("fingers", probe_fingers)
    slide = run("slide", probe_slide)
    push = run("push", probe_push)
    reach = run("reach", probe_reach)
    if not only or "resets" in only:
        reach = dict(reach, push_contact_offset=push.get("push_contact_offset"),
                     slide_contact_offset=slide.get("slide_contact_offset"),
                     slide_coast=slide.get("slide_coast"))
        run("resets", probe_resets, reach)
    run("pick_goals", probe_pick_goals)
    run("perch", probe_perch)
    run("held_turn", probe_held_turn)
    run("demo", probe_demo)
    doc = {"backend": args.backend, "quick": args.quick, "config": cfg, "versions": versions(args.backend),
           "timings": timings, "results": results}
    with open(args.out, "w") as f:
        json.dump(doc, f, indent=1, default=lambda x: x.item() if hasattr(x, "item") else str(x))


if __name__ == "__main__":
    main()
