#!/usr/bin/env python3
"""Prints the csslam servers' states as HAProxy sees them, `s1=UP s2=DOWN ...`, read
from its admin socket (deploy/haproxy.cfg's CSSLAM_STATS_SOCKET).

Usage: python3 scripts/haproxy_servers.py SOCKET
The fleet scripts wait on it until every server is in the rotation."""
import socket
import sys

s = socket.socket(socket.AF_UNIX)
s.connect(sys.argv[1])
s.sendall(b"show stat\n")
data = b""
while chunk := s.recv(65536):
    data += chunk
rows = [l.split(",") for l in data.decode().splitlines() if l.startswith("csslam_servers,s")]
print(" ".join(f"{r[1]}={r[17]}" for r in rows))
