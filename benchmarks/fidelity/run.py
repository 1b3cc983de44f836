"""World fidelity, side by side (issue 13): runs probes.py on MuJoCo Fetch v4 and on mamic,
then prints the joined table (quantity, MuJoCo, mamic, ratio, target, pass/fail, note).

    python3 benchmarks/fidelity/run.py [--quick] [--keep DIR]
    python3 benchmarks/fidelity/run.py --from-json mujoco.json mamic.json   # re-print only

Needs only the standard library: each backend runs in its own interpreter (`nice -n 19`,
one after the other): --mujoco-python (default /tmp/peer-venv/bin/python, see
shared/peer/README.md) and --mamic-python (default <repo>/.venv/bin/python).
The probes and their definitions are in probes.py; targets are issue 13's (those
marked "reading" are this suite's reading of a target the issue states in words, or a
quantity it lists without one).
"""
import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))


def rel(tol):
    """|mamic / MuJoCo - 1| <= tol."""
    def check(m, o, rm, ro):
        if m is None or o is None or m == 0:
            return None
        return abs(o / m - 1.0) <= tol
    return check


def at_least_ref(m, o, rm, ro):
    return None if m is None or o is None else o >= m


def at_most_ref(m, o, rm, ro):
    return None if m is None or o is None else o <= m


def zero(m, o, rm, ro):
    return None if o is None else o == 0


def abs_within(tol):
    def check(m, o, rm, ro):
        return None if m is None or o is None else abs(o - m) <= tol
    return check


def covers_pick_goals(m, o, rm, ro):
    return None if o is None else o >= ro["pick_goal_max_x"]


def covers_push_blocks(m, o, rm, ro):
    # the gripper must stand at block x + contact offset; blocks spawn up to x = 1.4955
    return None if o is None else o >= 1.4955 + ro["push_contact_offset"]


# (key, label, format, target text, check or None, note)
SECTIONS = [
    ("1. Slide (puck, friction 0.1)", [
        ("slide_grip_speed", "gripper speed in the stroke (m/s)", "{:.3f}", "-", None, ""),
        ("slide_launch_speed", "puck launch speed, 10 cm run-up + 5 steps at +1 (m/s)", "{:.3f}", "within 10%", rel(0.10), ""),
        ("slide_travel50", "puck travel by step 50 of the stroke (m)", "{:.3f}", "within 15%", rel(0.15), ""),
        ("slide_decel_fast", "puck deceleration above 0.3 m/s (m/s^2)", "{:.3f}", "within 20% (reading)", rel(0.20), ""),
        ("slide_decel_slow", "puck deceleration at 0.05-0.25 m/s (m/s^2)", "{:.3f}", "alike: within 20% (reading)", rel(0.20), ""),
        ("slide_creep_speed", "puck creep speed, last 10 steps followed (m/s)", "{:.3f}", "alike: within 20% (reading)", rel(0.20),
         "MuJoCo's puck does not come to rest within 100 steps"),
        ("slide_reach_x_mid", "gripper reach at table height, slide table, y 0.75 (m x)", "{:.3f}", "within 10% (reading)", rel(0.10), ""),
        ("slide_goals_gripper_reachable", "slide goals the gripper can reach itself (share)", "{:.1%}", "within 10% (reading)", rel(0.10),
         "goal x <= table-height reach at goal y"),
        ("slide_goals_beyond_longest_shot", "slide goals beyond the longest shot (share)", "{:.1%}", "<= MuJoCo (reading)", at_most_ref,
         "derived: reach + contact offset + coast + 5 cm"),
    ]),
    ("2. Pushing the block (friction 1): 15 steps at a_x = 0.5 from 7 cm behind", [
        ("push_yaw_15mm", "block yaw, pusher 1.5 cm off centre (rad)", "{:+.3f}", "within 30%", rel(0.30), ""),
        ("push_yaw_20mm", "block yaw, pusher 2 cm off centre (rad)", "{:+.3f}", "within 30%", rel(0.30), ""),
        ("push_yaw_30mm", "block yaw, pusher 3 cm off centre (rad)", "{:+.3f}", "within 30%", rel(0.30), ""),
        ("push_slide_15mm", "block slide along the pusher, 1.5 cm (m)", "{:.4f}", "within 30%", rel(0.30), ""),
        ("push_slide_20mm", "block slide along the pusher, 2 cm (m)", "{:.4f}", "within 30%", rel(0.30), ""),
        ("push_slide_30mm", "block slide along the pusher, 3 cm (m)", "{:.4f}", "within 30%", rel(0.30), ""),
        ("push_advance_15mm", "block advance, 1.5 cm (m)", "{:.3f}", "within 30% (reading)", rel(0.30), ""),
        ("push_advance_20mm", "block advance, 2 cm (m)", "{:.3f}", "within 30% (reading)", rel(0.30), ""),
        ("push_advance_30mm", "block advance, 3 cm (m)", "{:.3f}", "within 30% (reading)", rel(0.30), ""),
        ("push_advance_0mm", "block advance, centred (m)", "{:.3f}", "-", None, ""),
        ("push_rocking", "centred push: block rocking, max roll/pitch (rad)", "{:.4f}", "within 30% (reading)", rel(0.30), ""),
        ("push_peak_angvel", "centred push: peak angular velocity obs (rad/step)", "{:.4f}", "within 30% (reading)", rel(0.30),
         "observation obs[17:20]"),
    ]),
    ("3. Reach", [
        ("pick_reach_x", "max gripper x, pick-and-place reset height z 0.535 (m)", "{:.3f}", ">= max pick goal x", covers_pick_goals, ""),
        ("push_reach_x_mid", "gripper reach at table height, push table, y 0.75 (m x)", "{:.3f}", ">= max block x + offset", covers_push_blocks,
         "blocks up to x 1.4955"),
        ("push_detour_share", "push resets: block too far to push back (share)", "{:.1%}", "0", zero,
         "block x + contact offset > reach at its y"),
        ("pick_goals_out_of_reach", "pick goals out of reach, grip never within 5 cm (share)", "{:.1%}", "0", zero, ""),
        ("pick_goals_not_exact", "pick goals the grip never gets within 1 cm of (share)", "{:.1%}", "-", None, ""),
    ]),
    ("4. Perching", [
        ("perch_reached_share", "fast open approach (gain 15) reaches 3 cm above the block (share)", "{:.1%}", ">= MuJoCo", at_least_ref,
         "within 5 mm in 50 steps"),
        ("perch_mean_steps", "steps taken by those that reach it", "{:.1f}", "-", None, ""),
    ]),
    ("5. Fingers and velocity observations", [
        ("finger_steps_close", "steps to close (95% of the way)", "{:.1f}", "within 20%", rel(0.20), ""),
        ("finger_steps_open", "steps to open (95% of the way)", "{:.1f}", "within 20%", rel(0.20), ""),
        ("finger_velobs_peak_open", "finger-velocity obs while opening, peak of r+l (m/step)", "{:.4f}", "within 20%", rel(0.20), ""),
        ("finger_velobs_fraction_open", "  the same over the width's largest per-step change", "{:.2f}", "within 20%", rel(0.20), ""),
        ("grip_velobs_fraction", "grip-velocity obs / per-step travel at a = 1", "{:.3f}", "within 20%", rel(0.20), ""),
        ("grip_first_step", "first step from rest at a = 1, travel (m)", "{:.4f}", "within 20%", rel(0.20), ""),
        ("held_turned_share", "held cube turning > 45 deg in the grasp (share of seeds)", "{:.1%}", "within 0.10 (reading)", abs_within(0.10),
         "those that turn go to ~90 deg"),
        ("held_max_rot_deg", "  mean max rotation while held (deg)", "{:.1f}", "-", None, ""),
    ]),
    ("Faithful today (hold)", [
        ("grip_travel_per_step", "gripper travel per step at full action, a = 1 (m)", "{:.4f}", "within 10%", rel(0.10), ""),
        ("grip_top_speed", "gripper top speed (m/s)", "{:.3f}", "within 10%", rel(0.10), ""),
        ("grip_low_action_gain", "low-action gain at a = 0.1 (travel / 0.05 a)", "{:.3f}", "within 10%", rel(0.10), ""),
        ("push_solved_at_reset", "push episodes solved at reset (share)", "{:.2%}", "within 10%", rel(0.10), ""),
        ("push_speed_ratio", "centred push: block speed / gripper speed", "{:.3f}", "within 10%", rel(0.10), ""),
    ]),
    ("Context (no target)", [
        ("demo_success", "baselines scripted pick-and-place demo, success (share)", "{:.1%}", "-", None,
         "FETCH_SPEC: 0.96 on MuJoCo"),
        ("demo_descended", "  the demo's descent reached its 5 mm tolerance (share)", "{:.1%}", "-", None, ""),
        ("slide_contact_offset", "puck centre - grip x in contact (m)", "{:.4f}", "-", None, ""),
        ("push_contact_offset", "block centre - grip x in contact (m)", "{:.4f}", "-", None, ""),
        ("slide_coast", "puck coast after its peak speed (m)", "{:.3f}", "-", None, ""),
        ("slide_rest_drift", "puck drift at rest, 40 zero-action steps from reset (m)", "{:.4f}", "-", None, ""),
        ("push_yaw_0mm", "centred push: block yaw (rad)", "{:+.4f}", "-", None, "sign varies by seed"),
    ]),
]


def fmt(f, v):
    if v is None:
        return "n/a"
    return f.format(v)


def table(mj, mm):
    rm, ro = mj["results"], mm["results"]
    lines = ["| quantity | MuJoCo | mamic | ratio | target | pass | note |", "|---|---|---|---|---|---|---|"]
    passed = failed = 0
    for title, rows in SECTIONS:
        lines.append(f"| **{title}** | | | | | | |")
        for key, label, f, target, check, note in rows:
            m, o = rm.get(key), ro.get(key)
            ratio = "n/a" if m in (None, 0) or o is None else f"{o / m:.2f}"
            verdict = "-"
            if check is not None:
                ok = check(m, o, rm, ro)
                verdict = "n/a" if ok is None else ("PASS" if ok else "FAIL")
                passed += ok is True
                failed += ok is False
            lines.append(f"| {label} | {fmt(f, m)} | {fmt(f, o)} | {ratio} | {target} | {verdict} | {note} |")
    lines.append("")
    lines.append(f"{passed} pass, {failed} fail (ratio = mamic / MuJoCo).")
    return "\n".join(lines)


def cpu_line():
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        d = {}
        for line in out.splitlines():
            if ":" in line:
                k, v = line.split(":", 1)
                d.setdefault(k.strip(), v.strip())
        return (f"{d.get('Model name', '?')}, family {d.get('CPU family', '?')}, model {d.get('Model', '?')}, "
                f"{os.cpu_count()} CPUs")
    except OSError:
        return platform.processor() or "?"


def header(mj, mm, quick):
    vm, vo = mj["versions"], mm["versions"]
    cm, co = mj["config"], mm["config"]
    lines = [
        f"mode: {'quick' if quick else 'full'}; CPU: {cpu_line()}",
        f"MuJoCo side: mujoco {vm.get('mujoco')}, gymnasium-robotics {vm.get('gymnasium_robotics')}, "
        f"gymnasium {vm.get('gymnasium')}, numpy {vm.get('numpy')}, python {vm.get('python')}",
        f"mamic side: mamic {vo.get('mamic')} ({vo.get('mamic_module')}, _mamic built {vo.get('mamic_so_mtime_utc')} UTC), "
        f"gymnasium {vo.get('gymnasium')}, numpy {vo.get('numpy')}, python {vo.get('python')}",
        f"counts: slide strokes {cm['n_slide']}, pushes {cm['n_push']} per offset, resets {cm['n_resets']} "
        f"(push solved-at-reset {cm['n_push_solved']}), pick goals {cm['n_pick_goals']}, perch seeds {cm['n_perch']}, "
        f"held-cube seeds {cm['n_turn']}, demo seeds {cm['n_demo']}",
        "seconds: MuJoCo " + ", ".join(f"{k} {v['seconds']}" for k, v in mj["timings"].items()),
        "seconds: mamic  " + ", ".join(f"{k} {v['seconds']}" for k, v in mm["timings"].items()),
        f"slide seeds: MuJoCo {mj['results'].get('slide_seeds')}, mamic {mm['results'].get('slide_seeds')}; "
        f"push seeds: MuJoCo {mj['results'].get('push_seeds')}, mamic {mm['results'].get('push_seeds')}",
        f"setup check: puck moved by the gripper's placement at most {mj['results'].get('slide_setup_disturbance', 0) * 1000:.1f} mm "
        f"(MuJoCo), {mm['results'].get('slide_setup_disturbance', 0) * 1000:.1f} mm (mamic)",
    ]
    return "\n".join(lines)


def run_backend(python, backend, out, quick):
    cmd = ["nice", "-n", "19", python, os.path.join(HERE, "probes.py"), "--backend", backend, "--out", out]
    if quick:
        cmd.append("--quick")
    t0 = time.time()
    proc = subprocess.run(cmd, cwd="/tmp", capture_output=True, text=True)
    sys.stderr.write("".join(l + "\n" for l in proc.stderr.splitlines() if l.startswith("[")))
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr)
        raise SystemExit(f"{backend} probes failed ({' '.join(cmd)})")
    sys.stderr.write(f"[{backend}] total {time.time() - t0:.1f} s\n")
    with open(out) as f:
        return json.load(f)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer seeds (about a tenth of the time)")
    ap.add_argument("--mujoco-python", default="/tmp/peer-venv/bin/python")
    ap.add_argument("--mamic-python", default=os.path.join(REPO, ".venv", "bin", "python"))
    ap.add_argument("--keep", metavar="DIR", help="write mujoco.json and mamic.json there")
    ap.add_argument("--from-json", nargs=2, metavar=("MUJOCO_JSON", "MAMIC_JSON"))
    args = ap.parse_args()
    if args.from_json:
        with open(args.from_json[0]) as f:
            mj = json.load(f)
        with open(args.from_json[1]) as f:
            mm = json.load(f)
    else:
        d = args.keep or tempfile.mkdtemp(prefix="fidelity-")
        os.makedirs(d, exist_ok=True)
        mj = run_backend(args.mujoco_python, "mujoco", os.path.join(d, "mujoco.json"), args.quick)
        mm = run_backend(args.mamic_python, "mamic", os.path.join(d, "mamic.json"), args.quick)
    print(header(mj, mm, mj.get("quick")))
    print()
    print(table(mj, mm))


if __name__ == "__main__":
    main()
