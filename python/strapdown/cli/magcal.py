"""`strapdown magcal IN -o cal.json [--header cal.h] [--send PORT]`: magnetometer hard
iron, soft iron and mounting rotation from a log in which the sensor is turned through
many orientations (calibrated = rotation @ soft_iron @ (raw - hard_iron)); the rotation
comes from the accelerometer in the same log (the angle between gravity and the field
is constant at rest), so it aligns the magnetometer with the accelerometer's axes.
--send puts the full 3x3 and the offset on the board (CALIB frame, EEPROM), keeping its
gyro and accelerometer calibration; optionally the gyroscope bias from the initial rest
period."""
from __future__ import annotations

import sys

import numpy as np

from .inputs import add_input_options, load_from_args
from .. import io
from ..errors import InputError
from ..io.atomic import write_text
from .messages import render


def add_parser(sub) -> None:
    p = sub.add_parser("magcal", help="magnetometer calibration (hard and soft iron)",
                       description="Ellipsoid fit: calibrated = soft_iron (raw - hard_iron). Turn the "
                       "sensor through as many orientations as you can while logging.")
    p.add_argument("input", help="log to calibrate from")
    p.add_argument("-o", "--output", required=True, help="calibration JSON")
    p.add_argument("--header", metavar="H", help="also write a C header for the firmware")
    p.add_argument("--model", choices=["ellipsoid", "sphere"], default="ellipsoid",
                   help="ellipsoid: hard + symmetric soft iron (default); sphere: hard iron only")
    p.add_argument("--field-ut", type=float, metavar="UT",
                   help="radius of the calibrated sphere, uT (default: the data's own scale)")
    p.add_argument("--lat", type=float, help="with --lon: use the model's total intensity as radius")
    p.add_argument("--lon", type=float)
    p.add_argument("--alt", type=float, default=0.0, help="km")
    p.add_argument("--date", help="YYYY-MM-DD (default today)")
    p.add_argument("--gyro-bias", action="store_true",
                   help="also estimate the gyroscope bias from the initial rest period")
    p.add_argument("--rest", type=float, metavar="S",
                   help="length of the initial rest period, s (default: detected)")
    p.add_argument("--force", action="store_true", help="fit even with poor coverage (unreliable)")
    p.add_argument("--no-rotation", action="store_true",
                   help="no mounting rotation (symmetric soft iron only)")
    p.add_argument("--send", metavar="PORT",
                   help="send the calibration to the board on this serial port (saved in EEPROM)")
    p.add_argument("--baud", type=int, default=115200)
    add_input_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..calibration import gyro_bias, magcal
    rec = load_from_args(args)
    print(io.summary(rec), file=sys.stderr)
    radius = args.field_ut
    if args.lat is not None or args.lon is not None:
        if args.lat is None or args.lon is None:
            raise InputError("--lat and --lon go together")
        from ..calibration.field import reference_field
        radius = reference_field(args.lat, args.lon, args.alt, args.date).total / 1000.0
    cal = magcal.fit(rec.mag, field_uT=radius, model=args.model, force=args.force)
    if not args.no_rotation:
        try:
            cal = magcal.align(cal, rec.acc, rec.mag)
        except InputError as e:
            cal.warnings.append(f"{e}; the matrix is the symmetric soft iron only")
    cal.meta["input"] = str(args.input)
    if args.gyro_bias or args.rest is not None:
        gb = gyro_bias.estimate(rec.t, rec.gyr, rec.acc, rest_s=args.rest)
        cal.meta["gyro_bias"] = gb.to_dict()
    magcal.save(cal, args.output)
    q = cal.quality
    print(f"{q['distinct_samples']} distinct samples ({q['samples']} rows), {q['outliers']} outliers")
    print(f"hard iron     {' '.join(f'{v:8.3f}' for v in cal.hard_iron)} uT")
    for i, row in enumerate(cal.soft_iron):
        print(f"{'soft iron' if i == 0 else '':13s} {' '.join(f'{v:8.4f}' for v in row)}")
    if "rotation_deg" in q:
        print(f"mounting      {q['rotation_deg']:.2f} deg (field-gravity angle spread "
              f"{q['dip_spread_deg_before']:.2f} -> {q['dip_spread_deg']:.2f} deg over "
              f"{q['static_samples']} static samples)")
        for i, row in enumerate(cal.matrix):
            print(f"{'mag matrix' if i == 0 else '':13s} {' '.join(f'{v:8.4f}' for v in row)}")
    print(f"field radius  {cal.field_uT:.3f} uT")
    print(f"norm residual {q['norm_residual_pct_raw']:.2f} % raw -> {q['norm_residual_pct']:.2f} % "
          f"calibrated; sphere coverage {q['coverage']:.0%}")
    if "gyro_bias" in cal.meta:
        g = cal.meta["gyro_bias"]
        b = np.degrees(g["bias"])
        print(f"gyro bias     {' '.join(f'{v:8.4f}' for v in b)} deg/s over {g['rest_s']:.2f} s "
              f"of rest")
    for w in cal.warnings:
        print(f"warning: {render(w)}", file=sys.stderr)
    print(f"calibration -> {args.output}")
    if args.header:
        write_text(args.header, magcal.c_header(cal))
        print(f"C header -> {args.header}")
    if args.send:
        from ..board.link import open_board
        board, port = open_board(args.send, args.baud)
        with port:
            cur = board.current_calib()
            new = dict(cur, mag_offset=[float(v) for v in cal.hard_iron],
                       mag_matrix=[float(v) for v in cal.matrix.ravel()])
            ack = board.send_calib(new, save=True)
        print(f"board: calibration {ack['hash']:04x} acknowledged, saved in EEPROM")
    return 0
