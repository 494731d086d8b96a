#!/usr/bin/python3
"""How the rollouts of evaluation files ended, and where the ones that never pressed went.

  scripts/analysis/rollouts.py EXPERT_DEMOS.h5 EVAL.h5 [EVAL.h5 ...]

Per file: successes, rollouts that never pressed (of them: how many touched the button, and the
median of their lowest fingertip height above the expert's median press height, mm), rollouts that
pressed without succeeding, protective stops. Measurement only; needs python3-h5py, python3-numpy.
"""
import sys

import h5py
import numpy as np


def main(demo_path, evals):
    D = h5py.File(demo_path, "r")["data"]
    z_press = np.median([D[k]["obs/eef_pos"][int(np.argmax(D[k]["obs/button_state"][:] > 0)), 2] for k in D])
    for path in evals:
        d = h5py.File(path, "r")["data"]
        ok = stops = pressed_fail = 0
        never, touched, lowest = 0, 0, []
        for k in d:
            a = d[k].attrs
            stops += int(a["protective_stop"])
            if a["success"]:
                ok += 1
            elif not a["pressed"]:
                never += 1
                touched += int(d[k]["obs/button_contact"][:].any())
                lowest.append((d[k]["obs/eef_pos"][:, 2].min() - z_press) * 1000)
            else:
                pressed_fail += 1
        low = f", lowest {np.median(lowest):.1f} mm above the press height" if lowest else ""
        print(f"{path}: success {ok}/{len(d)}; never pressed {never} (touched {touched}{low}); "
              f"pressed without success {pressed_fail}; protective stops {stops}")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2:])
