"""Regenerate the calibrations the shipped configs use (``model.calibration``).

A shipped config whose plant is not its model ships calibrated, as a real robot would be run:
``configs/ur5_mujoco.yaml`` (MuJoCo with rotor inertia and dry friction the URDF lacks) uses
``configs/calibrations/ur5_mujoco/``, written by ``smc-pin calibrate`` on that config's own plant
(the nominal model, its ``calibration`` section). Run from the repository's root:

    python scripts/calibrate_shipped.py            # rewrite every shipped calibration
    python scripts/calibrate_shipped.py --out DIR  # write them under DIR instead (a check)

``tests/test_shipped_calibrations.py`` regenerates them and compares with the shipped files.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

from smc_pin.apps.calibration import calibrate

REPO = Path(__file__).resolve().parents[1]

#: config -> the calibration folder it uses (relative to configs/)
SHIPPED = {"ur5_mujoco.yaml": "calibrations/ur5_mujoco"}


def regenerate(out_root: Path | None = None, progress: bool = True) -> dict[str, Path]:
    """Calibrate every shipped config's nominal model; returns config -> folder written."""
    written = {}
    for config, folder in SHIPPED.items():
        target = (out_root or REPO / "configs") / folder
        with tempfile.TemporaryDirectory() as tmp:
            staged = Path(tmp) / "calibration"
            calibrate(REPO / "configs" / config, staged, ["model.calibration=null"],
                      echo=lambda s: None, progress=progress)  # fmt: skip
            if target.exists():
                shutil.rmtree(target)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copytree(staged, target)
        written[config] = target
    return written


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, help="write under this folder instead of configs/")
    args = parser.parse_args()
    for config, folder in regenerate(args.out).items():
        print(f"{config}: {folder}")


if __name__ == "__main__":
    main()
