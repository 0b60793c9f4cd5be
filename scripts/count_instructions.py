"""Count the instructions a control sample costs, detection on and off, under valgrind.

    python scripts/count_instructions.py [--robots two_link,kinova,ur5,panda] [--samples 3000]

`smc-pin bench` times the control step in seconds, which a shared virtual machine moves by
±5-20% from run to run; an instruction count does not move (callgrind counts what the CPU
executes, whatever else the machine does). For each shipped config (exact model, no noise
beyond the config's own), the measured positions of a closed-loop run are recorded once; then
the controller alone is replayed on them in a fresh process under ``valgrind --tool=callgrind``,
``3000`` and ``3000 + samples`` samples, detection on and off: the difference over ``samples`` is
the control sample's count from t = 3 s on (past the thresholds' warm-up), set-up and imports
cancelled out. The replayed torques are the same
with detection on and off (no fault, no reaction). Instructions are a proxy for time, not a
time: a numpy call on a few joints costs several thousand of them whatever its arithmetic.

Needs valgrind (Debian: ``apt-get install valgrind``). It prints its figures; it asserts nothing.
"""

from __future__ import annotations

import argparse
import compileall
import gc
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from smc_pin.apps.bench import _config_setup  # noqa: E402

#: samples replayed before the counted ones (both runs make them: they cancel out); past the
#: shipped configs' warm-up (thresholds learnt over [0.5, 1.5] s at 1 kHz, the two-link's over
#: [1.5, 2.5] s)
FIRST = 3000


def record(robot: str, samples: int, out: Path) -> None:
    """The measured positions of ``samples`` closed-loop samples of ``robot``'s config."""
    setup = _config_setup(robot, ["model.error=0"])
    setup.settings.duration = (samples + 10) * setup.settings.control_dt
    loop = setup.closed_loop()
    for k in range(samples):
        loop.advance_plant(k, loop.control(k))
    q = loop.log["q_meas"] if loop.log.get("q_meas") is not None else loop.log["q"]
    np.save(out, np.asarray(q[:samples]))


def replay(robot: str, detection: str, samples: int, positions: Path) -> None:
    """The controller of ``robot``'s config (detection on or off) on the recorded positions."""
    setup = _config_setup(robot, ["model.error=0", f"detection.enabled={detection}"])
    setup.settings.duration = 1.0
    oc = setup.closed_loop().controller  # reset by the loop
    q, T = np.load(positions), setup.settings.control_dt
    u = np.zeros(q.shape[1])
    gc.disable()  # as the simulation loop runs (a collection's cost depends on the whole heap)
    for k in range(samples):
        u = oc.update(k * T, q[k])
    gc.enable()
    print(f"replayed {samples} samples, |u| sum {float(np.abs(u).sum()):.12g}")


def counted(robot: str, detection: str, samples: int, positions: Path) -> tuple[int, str]:
    """valgrind's instruction count of a replay of ``samples`` samples, and what it printed."""
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable,
           __file__, "--replay", robot, detection, str(samples), str(positions)]  # fmt: skip
    # one string hash for every process: dict and set layouts (and their cost) the same; one
    # BLAS thread (OpenBLAS's idle threads spin, and valgrind counts their instructions: the
    # same replay measured 10 k instructions per sample apart without this)
    env = {**os.environ, "PYTHONHASHSEED": "0", "OPENBLAS_NUM_THREADS": "1",
           "OMP_NUM_THREADS": "1"}  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env)
    found = re.search(r"Collected : (\d+)", out.stderr)
    if found is None:
        raise RuntimeError(f"valgrind printed no count:\n{out.stderr[-2000:]}")
    return int(found.group(1)), out.stdout.strip()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default="two_link,kinova,ur5,panda")
    parser.add_argument("--samples", type=int, default=3000)
    parser.add_argument("--replay", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.replay:
        robot, detection, samples, positions = args.replay
        replay(robot, detection, int(samples), Path(positions))
        return
    if shutil.which("valgrind") is None:
        sys.exit("count_instructions: valgrind not found (Debian: apt-get install valgrind)")
    if args.samples < 1:
        sys.exit(f"--samples: at least 1, got {args.samples}")
    print(f"{'robot':10s} {'on':>10s} {'off':>10s} {'on/off':>7s}   (instructions per sample)")
    # every module compiled first: a replay under valgrind that compiles a changed module (and
    # writes its .pyc) counts the compiling in its run, not in the other's
    compileall.compile_dir(str(REPO / "smc_pin"), quiet=1)
    with tempfile.TemporaryDirectory() as tmp:
        for robot in [r for r in args.robots.split(",") if r]:
            positions = Path(tmp) / f"{robot}.npy"
            record(robot, FIRST + args.samples, positions)
            per: dict[str, float] = {}
            torques = set()
            for detection in ("true", "false"):
                short, _ = counted(robot, detection, FIRST, positions)
                long, said = counted(robot, detection, FIRST + args.samples, positions)
                per[detection] = (long - short) / args.samples
                torques.add(said)
            same = "" if len(torques) == 1 else "  (the torques differ: not the same samples)"
            print(f"{robot:10s} {per['true']:10.0f} {per['false']:10.0f} "
                  f"{per['true'] / per['false']:7.3f}{same}")  # fmt: skip


if __name__ == "__main__":
    main()
