"""The firmware images and their build (mk/firmware.mk) from a source checkout."""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

from ..errors import InputError

# the source tree the firmware is built from: this package's own checkout (an editable
# install), or the one STRAPDOWN_REPO names (an installed package has no firmware sources)
REPO = Path(os.environ.get("STRAPDOWN_REPO") or Path(__file__).resolve().parents[3])
# firmware image per mode (mk/firmware.mk): the default image holds mekf (its default
# mode); the paper's two filters, which do not fit the flash beside it, have their own
VARIANT = {"ekf": "paper", "ekf_rw": "paper"}


def fw_dir(mode: str) -> Path:
    v = VARIANT.get(mode, "")
    return REPO / "build" / ("firmware-" + v if v else "firmware")


def harness_cmd(mode: str, traj, uart_in, uart_out, *extra: str) -> list[str]:
    """The simulated board's command line (sim/hil): hil_sim with the image that has `mode`,
    the trajectory CSV, the PC's bytes from uart_in and the board's to uart_out."""
    d = fw_dir(mode)
    return [str(d / "hil_sim"), "--firmware", str(d / "strapdown_imu.elf"), "--traj", str(traj),
            "--uart-in", str(uart_in), "--uart-out", str(uart_out), *extra]


def harness_failed(stderr: str) -> InputError:
    """The one-line error of a harness run that failed (its last line of stderr)."""
    return InputError("simulator failed: " + (stderr.strip().splitlines() or ["?"])[-1])


def build(mode: str = "ekf") -> None:
    """make firmware hil-harness (incremental); clear errors for missing tools."""
    if not (REPO / "mk" / "firmware.mk").is_file():
        raise InputError(f"firmware sources not found under {REPO}: hil builds the firmware from a "
                         "source checkout; point STRAPDOWN_REPO at one (or pip install -e it)")
    for tool in ("make", "avr-gcc"):
        if shutil.which(tool) is None:
            raise InputError(f"{tool} not found: apt-get install gcc-avr avr-libc simavr "
                             "libsimavr-dev arduino-core-avr libelf-dev")
    cmd = ["make", "-s", "-C", str(REPO), "firmware", "hil-harness"]
    if mode in VARIANT:
        cmd.append(f"FW_VARIANT={VARIANT[mode]}")
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        import re
        # ld: past the chip's 32 KB; make firmware: past the room beside the bootloader
        over = re.search(r"region `text' overflowed by (\d+) bytes", r.stderr or "")
        near = re.search(r"over the (\d+) B beside the bootloader by (\d+) bytes", r.stderr or "")
        if over or near:
            image = VARIANT.get(mode, "default")
            room = int(near.group(1)) if near else 32256
            excess = int(near.group(2)) if near else int(over.group(1)) + 32768 - room
            raise InputError(f"the {image} firmware image does not fit the ATmega328P's flash "
                             f"({excess} B over the {room:,} B beside the "
                             f"bootloader); the {mode} filter runs on the host (strapdown.estimate)")
        tail = (r.stderr or r.stdout).strip().splitlines()[-3:]
        raise InputError("firmware build failed: " + " | ".join(tail))
