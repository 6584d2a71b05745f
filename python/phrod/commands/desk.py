"""``phrod desk``: the simulated rig live in a browser (the control desk, issue 20)."""

from __future__ import annotations

import sys

from ..checks import check_integer, check_number
from ..desk import Desk
from ..desk import server as desk_server
from .common import add_robot_arguments, load_robot, robot_file_argument

#: The desk's default rod elements per axis: two axes of n = 10 keep a 10 kHz loop well
#: inside its period on a loaded 2-core machine (docs/validation.md, the desk's figures).
DESK_ELEMENTS = 10


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "desk", help="the rig live in a browser: plots, gains, setpoint, scan, record",
        description="Start the control desk: the embedded controller runs on the simulated rig "
        "(x and y, the port-Hamiltonian fibre on the tube) in the C++ core's own thread at the "
        "sample rate (10 kHz), and a local web server shows it live (decimated samples over a "
        "WebSocket) with start/stop, the law, its gains (a gain set the linear analysis calls "
        "unstable needs a confirmation), the setpoint, a scan pattern and recording. Prints "
        "the URL; Ctrl-C stops the loop and the server.")
    add_robot_arguments(parser)
    parser.add_argument("--rig", choices=["simulated"], default="simulated",
                        help="the rig: the simulated one (default; a shared-memory rig is not "
                        "implemented yet)")
    parser.add_argument("--host", default="127.0.0.1", metavar="ADDR",
                        help="bind address (default 127.0.0.1, this machine only; another "
                        "address exposes the rig to the network: a warning is printed)")
    parser.add_argument("--port", type=int, default=8765, help="TCP port (default 8765)")
    parser.add_argument("--elements", type=int, default=DESK_ELEMENTS,
                        help=f"rod elements per axis (default {DESK_ELEMENTS})")
    parser.add_argument("--controller", default=None,
                        help="the law: ida-pbc, collocated, observer (default: the robot's)")
    parser.add_argument("--gains", nargs=2, type=float, metavar=("KT", "BT"), default=None,
                        help="Kt (N/m), bt (N s/m) (default: the robot's for its law)")
    parser.add_argument("--frame-rate", type=float, default=50.0, metavar="HZ",
                        help="WebSocket frames per second (default 50; 1-200)")
    parser.add_argument("--record-dir", default="desk-records", metavar="DIR",
                        help="where recordings go (default ./desk-records)")
    parser.set_defaults(handler=run)


def run(args) -> int:
    port = check_integer("port", args.port, low=1, high=65535)
    frame_rate = check_number("frame_rate", args.frame_rate, "Hz", low=1.0, high=200.0)
    robot = load_robot(args)
    warning = desk_server.bind_warning(args.host)
    if warning:
        print(f"phrod desk: {warning}", file=sys.stderr)
    desk = Desk(robot, elements=args.elements, controller=args.controller, gains=args.gains,
                record_dir=args.record_dir, robot_source=robot_file_argument(args) or "",
                argv=getattr(args, "argv", None))
    host = f"[{args.host}]" if ":" in args.host else args.host
    print(f"phrod desk: http://{host}:{port}/ (law {desk.law}, n = {desk.elements} per axis, "
          f"{desk.sample_rate_hz:g} Hz; Ctrl-C to stop)", flush=True)
    desk_server.serve(desk, host=args.host, port=port, frame_rate_hz=frame_rate)
    return 0
