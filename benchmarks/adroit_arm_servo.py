"""How closely do the Adroit's arm servos follow a moving target? Step and ramp responses per ``adroit_arm``.

One arm joint at a time, in free space (contacts off), every other servo holding its start: a step of
``--step`` (m or rad) and a ramp of ``--step`` per second, the targets updated every 20 ms control step.
Prints per arm variant and joint: the step's error after 0.2 s, its overshoot and 5% settling time, and the
ramp's lag after 0.5 and 1.0 s. TCDM's arm trails a ramp by about damping / kp times its speed.

    python benchmarks/adroit_arm_servo.py [--joints ARTz,ARRx] [--step 0.1] [--out FILE]
"""

from __future__ import annotations

import argparse

import numpy as np

from myodex.bench import servo_response, write_record
from myodex.physics import AdroitArm, PhysicsConfig, load_model
from myodex.tasks import CONTROL_DT

DURATION = 1.5  # s


def measure(arm: str, joint: str, amplitude: float) -> dict:
    model = load_model("duck", PhysicsConfig(adroit_arm=arm), "adroit")
    t, step = servo_response(model, joint, amplitude, ramp=False, duration=DURATION, control_dt=CONTROL_DT)
    _, ramp = servo_response(model, joint, amplitude, ramp=True, duration=DURATION, control_dt=CONTROL_DT)

    def at(errors: np.ndarray, time: float) -> float:
        return float(errors[np.argmin(np.abs(t - time))])

    outside = np.flatnonzero(np.abs(step) > 0.05 * abs(amplitude))
    return {"arm": arm, "joint": joint, "step_error_0.2s": at(step, 0.2),
            "overshoot": float(max(0.0, (-np.sign(amplitude) * step).max())),  # past the target
            "settling_s": float(t[outside[-1]]) if len(outside) else 0.0,
            "ramp_error_0.5s": at(ramp, 0.5), "ramp_error_1.0s": at(ramp, 1.0)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--joints", default="ARTz,ARRx")
    parser.add_argument("--step", type=float, default=0.1, help="step size and ramp speed per second (m or rad)")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    rows = [measure(arm, joint, args.step) for joint in args.joints.split(",") for arm in AdroitArm.__args__]
    print(f"Adroit arm servos, free space: a {args.step} step and a {args.step}/s ramp (mm for slides, mrad for hinges)")
    print(f"{'joint':6s} {'adroit_arm':10s} {'step err 0.2 s':>15s} {'overshoot':>10s} {'settling (5%)':>14s} "
          f"{'ramp lag 0.5 s':>15s} {'ramp lag 1.0 s':>15s}")
    for row in rows:
        print(f"{row['joint']:6s} {row['arm']:10s} {1000 * row['step_error_0.2s']:15.1f} {1000 * row['overshoot']:10.1f} "
              f"{row['settling_s']:13.2f}s {1000 * row['ramp_error_0.5s']:15.1f} {1000 * row['ramp_error_1.0s']:15.1f}")
    write_record(args.out, {"settings": vars(args), "rows": rows})


if __name__ == "__main__":
    main()
