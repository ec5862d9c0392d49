#!/usr/bin/python3
"""Runs every example command of README.md, shortened, and checks that each succeeds.

Usage: readme_examples_test.py APPS_DIR SOURCE_DIR

Code blocks are run in order in a scratch folder (with build/apps and datasets linked
into it, so the README's relative paths hold), a block's lines joined at trailing
backslashes. Inline `csslam_... --flags` examples are run too, unless they hold a
placeholder (FILE, DIR, ...). The shortening: csslam_run, csslam_bench and
csslam_device get --max_steps=3 and a private pseudo-ground-truth cache; csslam_generate
an --output when the example has none; the network examples a free port instead of
50051, and the TLS one 127.0.0.1 for server.lan (with --tls_server_name=server.lan).
"""
import atexit
import os
import re
import shlex
import shutil
import socket
import subprocess
import sys
import tempfile

apps, source = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
readme = open(os.path.join(source, "README.md")).read()
work = tempfile.mkdtemp(prefix="readme_examples_")
atexit.register(shutil.rmtree, work, ignore_errors=True)
os.makedirs(os.path.join(work, "build"))
os.symlink(os.path.abspath(apps), os.path.join(work, "build", "apps"))
os.symlink(os.path.join(source, "datasets"), os.path.join(work, "datasets"))
cache = os.path.join(work, "cache")
TOOL = re.compile(r"(?:\./build/apps/)?(csslam_(?:run|bench|batch|generate|device|server))\b")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def shorten(command, port):
    m = TOOL.search(command)
    if not m:
        return command
    tool = m.group(1)
    command = command.replace("50051", str(port))
    if "--server=server.lan:" in command:
        command = command.replace("--server=server.lan:", "--server=127.0.0.1:")
        command += " --tls_server_name=server.lan"
    if tool in ("csslam_run", "csslam_bench", "csslam_device"):
        command += " --max_steps=3 --cache_dir=" + shlex.quote(cache)
    if tool == "csslam_generate" and "--output=" not in command:
        command += " --output=generated.g2o"
    if not command.startswith("./build/apps/"):
        command = "./build/apps/" + command
    return command


def run(command):
    print("$ " + command, flush=True)
    done = subprocess.run(["bash", "-c", command], cwd=work, capture_output=True, text=True,
                          timeout=600)
    if done.returncode != 0:
        sys.exit("README example failed (exit %d): %s\n%s%s" %
                 (done.returncode, command, done.stdout[-2000:], done.stderr[-2000:]))


ran = 0
for block in re.findall(r"```[a-z]*\n(.*?)```", readme, re.S):
    if "csslam_" not in block:
        continue  # the main job and the test suite: what CI runs anyway
    if block.startswith("# fleet"):
        continue  # root, a database and HAProxy: scripts/readme_fleet_test.sh (ctest readme_fleet)
    port = free_port()
    lines = re.sub(r"\\\n\s*", " ", block).splitlines()
    background = []
    for line in lines:
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("kill "):
            for server in background:
                server.terminate()
                if server.wait(timeout=30) != 0:
                    sys.exit("the README's server did not exit 0 on SIGTERM")
            background = []
            continue
        command = line
        if command.endswith("&"):
            command = shorten(command[:-1].strip(), port)
            print("$ " + command + " &", flush=True)
            server = subprocess.Popen(["bash", "-c", "exec " + command], cwd=work,
                                      stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                      text=True)
            if "listening on" not in server.stdout.readline():
                sys.exit("the README's server did not start: " + command)
            background.append(server)
            continue
        run(shorten(command, port))
        ran += 1
    for server in background:
        server.terminate()
        server.wait(timeout=30)

# Inline examples: `csslam_run --device_condense_core=false` and the like.
for text in re.findall(r"`((?:\./build/apps/)?csslam_[a-z]+ --[^`]*)`", readme):
    text = " ".join(text.split())
    if re.search(r"\b[A-Z][A-Z_]+\b|=[A-Z]\b|\.\.\.|\|", text):
        continue  # a placeholder, not a command
    run(shorten(text, free_port()))
    ran += 1
print("%d README examples ran" % ran)
assert ran >= 10, ran
