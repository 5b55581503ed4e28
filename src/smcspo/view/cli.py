"""``smcspo view RUN_DIR [--port P] [--host H]``: the console's page on a run directory."""

from __future__ import annotations

import argparse
import time

#: Where the console serves unless told otherwise: this machine only.
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080


def _main(a: argparse.Namespace) -> int:
    from smcspo.errors import SmcspoError
    from smcspo.view.replay import load_run

    if not 0 < a.port < 65536:
        raise SmcspoError(f"--port {a.port}: expected 1 to 65535")
    run = load_run(a.run_dir)
    try:
        from smcspo.view.server import Console
    except ImportError as exc:
        raise SmcspoError(f"smcspo view needs viser ({exc.name} not installed): "
                          "pip install 'smcspo[view]'") from None
    try:
        console = Console(run, host=a.host, port=a.port)
    except OSError as exc:
        raise SmcspoError(f"cannot serve on {a.host}:{a.port}: {exc.strerror or exc}") from None
    print(f"smcspo console: http://{a.host}:{console.port}/ (Ctrl-C ends it)", flush=True)
    try:
        while True:
            time.sleep(1.0)
    finally:
        console.close()


def add_cli(sub) -> None:
    from smcspo.cli import examples

    p = sub.add_parser(
        "view", help="replay a run directory in the browser (the operator console)",
        description="Serve the operator console on a run directory (the --out folder of "
                    "'smcspo simulate' or 'smcspo teleop'): a 3-D view of the slave and "
                    "the ghosted master with the obstacles and the reaction torques, "
                    "plots of the angles, error and torques, a time slider with play/"
                    "pause and speed, and the safety state with engage/stop/reset. "
                    "Open the address it prints; every asset comes from the package "
                    "(viser), nothing from the internet.",
        **examples("smcspo simulate paper/link2-contact --set duration_s=45 --out runs/l2",
                   "smcspo view runs/l2                  # then open http://127.0.0.1:8080/",
                   "smcspo view teleop-out --port 8090"))
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"TCP port (default {DEFAULT_PORT})")
    p.add_argument("--host", default=DEFAULT_HOST,
                   help=f"address to serve on (default {DEFAULT_HOST}: this machine only; "
                        "0.0.0.0 serves every network the machine is on)")
    p.set_defaults(handler=_main)


