"""The Staubli TX40 recording of FIGAROH's examples, as a log `smc-pin calibrate` reads.

The recording (github.com/thanhndv212/figaroh-examples, ``examples/staubli_TX40/``) is two files of
45 000 rows at 5 kHz, one column per motor: ``data/pos_read_data.csv`` (motor positions, rad) and
``data/curr_data.csv`` (motor torques, N·m), with the robot's URDF in ``urdf/``. This script
writes them as one CSV with a time column and smc-pin's column names (``q_<joint>``,
``tau_<joint>``: still the motors' values; ``calibration.transmission`` in ``tx40.yaml`` turns them
into the joints'), and copies the URDF beside it. Nothing is converted by hand here: the gear
ratios, the coupled wrist and the encoder offsets are in the config, where the calibration reads
and reports them.

    python examples/tx40/convert.py PATH/TO/figaroh-examples/examples/staubli_TX40
    smc-pin calibrate examples/tx40/tx40.yaml --from-log examples/tx40/data/tx40.csv --out runs/tx40
"""

from __future__ import annotations

import argparse
import csv
import shutil
from pathlib import Path

RATE_HZ = 5000.0  # the recording's sampling rate (FIGAROH's ts = 0.0002 s)
JOINTS = [f"joint_{i}" for i in range(1, 7)]


def read_columns(path: Path) -> list[list[float]]:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if [h.strip() for h in rows[0]] != [f"Joint_{i}" for i in range(1, 7)]:
        raise SystemExit(f"{path}: expected the header Joint_1..Joint_6, got {rows[0]}")
    return [[float(x) for x in row] for row in rows[1:]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path, help="figaroh-examples' examples/staubli_TX40")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "data")
    args = parser.parse_args()
    positions = read_columns(args.folder / "data" / "pos_read_data.csv")
    torques = read_columns(args.folder / "data" / "curr_data.csv")
    if len(positions) != len(torques):
        raise SystemExit(f"{len(positions)} position rows, {len(torques)} torque rows")
    args.out.mkdir(parents=True, exist_ok=True)
    target = args.out / "tx40.csv"
    with open(target, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(["t", *(f"q_{j}" for j in JOINTS), *(f"tau_{j}" for j in JOINTS)])
        for k, (q, tau) in enumerate(zip(positions, torques, strict=True)):
            writer.writerow([repr(k / RATE_HZ), *map(repr, q), *map(repr, tau)])
    urdf = args.folder / "urdf" / "tx40_mdh_modified.urdf"
    shutil.copyfile(urdf, args.out / "tx40.urdf")
    print(f"{len(positions)} rows -> {target}; URDF -> {args.out / 'tx40.urdf'}")


if __name__ == "__main__":
    main()
