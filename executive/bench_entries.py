"""The bench entries: one function per hot path (see :mod:`executive.bench`)."""

from __future__ import annotations

from navexec.executive.bench import entry


@entry(
    "link.cycle",
    repeats=500,
    quick_repeats=100,
    description="one PLC link cycle (sum write + sum read) over loopback ADS",
)
def _link_cycle():
    from navexec.hardware.plc.ads_server import TwinAdsServer
    from navexec.hardware.plc.link import PlcLink
    from navexec.hardware.plc.transport import AdsTransport, quiet_adslib
    from navexec.nav_stack.clock import WallClock

    # a TCP port the OS picks: the ADS router's own (48898) may be taken by a real
    # router, a `navexec sim plc` or another bench
    server = TwinAdsServer(ip="127.0.0.1", tcp_port=0).start()
    port = server.bound_port
    link = PlcLink(lambda: AdsTransport("127.0.0.1.1.1", "127.0.0.1", tcp_port=port),
                   WallClock())
    link.begin()
    clock = link.clock
    end = clock.now() + 5.0
    while not link.status.ready and clock.now() < end:
        link.step()
        clock.sleep(0.01)
    if not link.status.ready:
        server.stop()
        raise RuntimeError(f"link.cycle: PLC twin not ready ({link.status.last_error})")

    def cycle() -> None:
        link.command(0.0, 0.0)
        link.step()

    def teardown() -> None:
        with quiet_adslib():  # no "Info: connection closed by remote" amid the results
            link.stop()
            server.stop()

    return cycle, teardown
