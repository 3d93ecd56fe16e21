"""The listening sockets of Ray's processes (tests/test_ray.py, tests/test_ray_cluster.py):
a Ray instance or cluster that repro starts or tests must listen on the loopback interface only
(its ports are unauthenticated)."""

from __future__ import annotations

import ipaddress

import psutil


def listening(processes) -> set[tuple[str, str, int]]:
    """(process name, address, port) of every TCP socket on which one of `processes` listens."""
    found = set()
    for proc in processes:
        try:
            for conn in proc.net_connections(kind="inet"):
                if conn.status == psutil.CONN_LISTEN:
                    found.add((proc.name(), conn.laddr.ip, conn.laddr.port))
        except psutil.Error:
            pass
    return found


def is_loopback(ip: str) -> bool:
    """Whether `ip` is a loopback address (an IPv4-mapped IPv6 one included)."""
    address = ipaddress.ip_address(ip)
    mapped = getattr(address, "ipv4_mapped", None)
    return (mapped or address).is_loopback


def of_this_process() -> set[tuple[str, str, int]]:
    """The listening sockets of this process and of all its descendants."""
    me = psutil.Process()
    return listening([me, *me.children(recursive=True)])
