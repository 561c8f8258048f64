"""``navexec plc check`` and ``navexec sim plc``: commissioning the motion PLC.

``plc check`` connects, reads the PLC's state and device information and checks
that every GVL symbol the link needs exists with the right type, reporting each
problem in words. ``sim plc`` serves the PLC twin over ADS for a user's own
client or for ``navexec teleop``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from navexec.executive.profile_args import (
    add_robot_argument,
    ams_net_id_arg,
    deprecated_alias,
    host_arg,
    load_robot,
    port_arg,
)
from navexec.hardware.plc.symbols import SYMBOLS
from navexec.hardware.plc.transport import (
    ADS_TCP_PORT,
    AdsTransport,
    LinkError,
    NoRouterError,
    describe_ads_error,
    quiet_adslib,
)

ADS_STATES = {
    0: "INVALID", 1: "IDLE", 2: "RESET", 3: "INIT", 4: "START", 5: "RUN", 6: "STOP",
    7: "SAVECFG", 8: "LOADCFG", 9: "POWERFAILURE", 10: "POWERGOOD", 11: "ERROR",
    12: "SHUTDOWN", 13: "SUSPEND", 14: "RESUME", 15: "CONFIG", 16: "RECONFIG",
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plc", help="commission the motion PLC (check the ADS interface)")
    psub = p.add_subparsers(dest="plc_command", metavar="SUBCOMMAND")
    c = psub.add_parser(
        "check",
        help="connect, read state and device info, check every GVL symbol",
        description="Check that the PLC answers over ADS, is in RUN, and has every GVL "
        "symbol navexec needs with the right type.",
    )
    add_robot_argument(c)
    c.add_argument("--ip", type=host_arg, help="PLC IP address (overrides the profile)")
    c.add_argument("--ams-net-id", type=ams_net_id_arg,
                   help="PLC AMS Net ID a.b.c.d.1.1 (overrides the profile)")
    c.add_argument("--ads-port", type=port_arg, default=None, metavar="PORT",
                   help="ADS (AMS) port of the PLC program (default: the profile's plc.port, "
                   "851 on the reference robot)")
    deprecated_alias(c, "--port", "--ads-port", "ads_port", type=port_arg)
    c.add_argument("--tcp-port", type=port_arg, default=ADS_TCP_PORT, metavar="PORT",
                   help=f"TCP port of the ADS router at --ip (default {ADS_TCP_PORT}, "
                   "TwinCAT's)")
    c.add_argument("--json", action="store_true", help="print the report as JSON")
    c.set_defaults(func=_check)
    p.set_defaults(func=lambda a: (p.print_help(sys.stderr), 2)[1])


def check_plc(ip: str, ams_net_id: str, port: int = 851, timeout: float = 1.0,
              tcp_port: int = ADS_TCP_PORT) -> dict[str, Any]:
    """Talk to the PLC (ADS port ``port`` through the router at ``ip``:``tcp_port``) and
    list every problem found, in words; the ADS library's own log lines are kept off
    stderr meanwhile, since the report says what went wrong."""
    with quiet_adslib():
        return _check_plc(ip, ams_net_id, port, timeout, tcp_port)


def _check_plc(ip: str, ams_net_id: str, port: int, timeout: float,
               tcp_port: int) -> dict[str, Any]:
    report: dict[str, Any] = {
        "ip": ip, "ams_net_id": ams_net_id, "port": port, "tcp_port": tcp_port, "ok": False,
        "state": None, "device": None, "version": None, "symbols": {}, "problems": [],
    }
    problems: list[str] = report["problems"]
    transport = AdsTransport(ams_net_id, ip, port=port, timeout=timeout, tcp_port=tcp_port)
    try:
        transport.open()
        conn = transport.connection
        try:
            ads_state, _device_state = conn.read_state()
        except Exception as exc:
            problems.append(
                f"the PLC at {ip} does not answer ({describe_ads_error(exc)}); check the cable, "
                f"the IP address, and that the PLC has an ADS route for this computer"
            )
            return report
        report["state"] = ADS_STATES.get(ads_state, str(ads_state))
        if ads_state != 5:
            problems.append(
                f"PLC is not in RUN (state {report['state']}): start the PLC program in TwinCAT"
            )
        try:
            name, version = conn.read_device_info()
            report["device"] = name
            report["version"] = f"{version.version}.{version.revision}.{version.build}"
        except Exception as exc:
            problems.append(f"cannot read the device info: {describe_ads_error(exc)}")
        for sym in SYMBOLS.values():
            entry: dict[str, Any] = {"expected": sym.plc_type, "type": None, "ok": False}
            try:
                found = conn.get_symbol(sym.name)
                entry["type"] = found.symbol_type
                entry["ok"] = found.symbol_type == sym.plc_type
                if not entry["ok"]:
                    problems.append(
                        f"symbol {sym.name} has type {found.symbol_type}, navexec needs "
                        f"{sym.plc_type} ({sym.meaning})"
                    )
            except Exception as exc:
                problems.append(
                    f"symbol {sym.name} missing from the PLC program ({describe_ads_error(exc)}); "
                    f"navexec needs it: {sym.meaning}"
                )
            report["symbols"][sym.name] = entry
    except NoRouterError as exc:
        problems.append(str(exc))
    except LinkError as exc:
        problems.append(
            f"{exc}. Is the PLC on, reachable at {ip}, and does it have an ADS route for this "
            "computer's AMS Net ID?"
        )
    finally:
        transport.close()
    report["ok"] = not problems
    return report


def _check(args: argparse.Namespace) -> int:
    profile = load_robot(args)
    ip = args.ip or profile.plc.ip
    net_id = args.ams_net_id or profile.plc.ams_net_id
    port = args.ads_port or profile.plc.port
    report = check_plc(ip, net_id, port, tcp_port=args.tcp_port)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"PLC {net_id}:{port} at {ip}:{args.tcp_port}")
        print(f"  state:   {report['state'] or '-'}")
        print(f"  device:  {report['device'] or '-'} {report['version'] or ''}".rstrip())
        for name, s in report["symbols"].items():
            mark = "ok" if s["ok"] else "PROBLEM"
            print(f"  {name:<14} {s['type'] or 'missing':<6} {mark}")
        for p in report["problems"]:
            print(f"  problem: {p}")
        print("  all good" if report["ok"] else f"  {len(report['problems'])} problem(s)")
    return 0 if report["ok"] else 1


# -- navexec sim plc -----------------------------------------------------------------

def register_sim(sim_sub: argparse._SubParsersAction) -> None:
    """Add ``plc`` under ``navexec sim``."""
    p = sim_sub.add_parser(
        "plc",
        help="serve the PLC twin over ADS",
        description="Serve the simulated PLC over real ADS (TCP port 48898 by default) for "
        "teleop or your own ADS client. Clients reach it at --ip:--tcp-port with AMS Net ID "
        "<ip>.1.1, ADS port 851.",
    )
    add_robot_argument(p)
    p.add_argument("--ip", type=host_arg, default="127.0.0.1", help="loopback address to listen on")
    p.add_argument("--tcp-port", type=port_arg, default=ADS_TCP_PORT, metavar="PORT",
                   help=f"TCP port to listen on (default {ADS_TCP_PORT}, the ADS router's, "
                   "where TwinCAT clients look; the ADS port of the program is always 851)")
    deprecated_alias(p, "--port", "--tcp-port", "tcp_port", type=port_arg)
    p.add_argument("--seed", type=int, default=0, help="seed of the twin's wheel slip noise")
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    p.set_defaults(func=_sim_plc)


def _sim_plc(args: argparse.Namespace) -> int:
    from navexec.hardware.plc.ads_server import TwinAdsServer
    from navexec.hardware.plc.factory import twin_from_profile

    profile = load_robot(args)
    twin = twin_from_profile(profile, seed=args.seed)
    try:
        server = TwinAdsServer(twin, ip=args.ip, tcp_port=args.tcp_port).start()
    except OSError as exc:
        print(f"navexec: error: cannot listen on {args.ip}:{args.tcp_port}: {exc}",
              file=sys.stderr)
        return 2
    print(
        f"PLC twin serving ADS on {args.ip}:{args.tcp_port} (AMS Net ID {args.ip}.1.1, "
        "ADS port 851); "
        "Ctrl-C stops",
        flush=True,
    )
    end = None if args.duration is None else time.monotonic() + args.duration
    try:
        while end is None or time.monotonic() < end:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    pose = twin.true_pose
    print(
        f"stopped after {twin.time:.1f} s; true pose "
        f"({pose.x:.3f}, {pose.y:.3f}, {pose.theta:.3f})"
    )
    return 0
