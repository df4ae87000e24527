#!/usr/bin/env python3
"""Checks docker-compose.yml without docker: the file validates (`docker-compose config -q`), every
service runs a program this build has (or Fast DDS's discovery server), the image is built from
deploy/Dockerfile, and the settings that make DDS work in containers are there (host network and
IPC, the domain, the network and security settings, none of them open by default). Usage: check_compose.py SOURCE_DIR BINARY_DIR"""
import os
import shutil
import subprocess
import sys

import yaml

source, binary = sys.argv[1], sys.argv[2]
compose = os.path.join(source, "docker-compose.yml")
if not shutil.which("docker-compose"):
    sys.exit("docker-compose is not installed: run deploy/install-deps.sh")
subprocess.run(["docker-compose", "-f", compose, "config", "-q"], check=True)
config = yaml.safe_load(subprocess.run(["docker-compose", "-f", compose, "--profile", "eval", "--profile", "discovery", "config"],
                                       check=True, capture_output=True, text=True).stdout)
errors = []
expected = {"discovery", "sim", "inference", "reward", "learner", "eval"}
if set(config["services"]) != expected:
    errors.append(f"services {sorted(config['services'])}, expected {sorted(expected)}")
for name, service in config["services"].items():
    program = service["command"][0]
    if not (os.access(os.path.join(binary, "bin", program), os.X_OK) or shutil.which(program)):
        errors.append(f"{name}: runs '{program}', which is neither built nor installed")
    if service.get("network_mode") != "host" or service.get("ipc") != "host":
        errors.append(f"{name}: needs network_mode host and ipc host (DDS discovery, shared memory)")
    env = service.get("environment", {})
    for key in ("TTVLA_DOMAIN", "ROS_DISCOVERY_SERVER", "TTVLA_PARTICIPANT_PROFILE", "TTVLA_PEERS",
                "TTVLA_SECURITY_DIR", "TTVLA_INSECURE"):
        if key not in env:
            errors.append(f"{name}: no {key} in its environment")
    # Unset, every service stays on its host: no other host, and nothing runs open.
    for key in ("ROS_DISCOVERY_SERVER", "TTVLA_PEERS", "TTVLA_INSECURE"):
        if env.get(key):
            errors.append(f"{name}: {key} is '{env[key]}' by default; it must be empty (one host, nothing open)")
    if service["build"]["dockerfile"] != "deploy/Dockerfile":
        errors.append(f"{name}: built from {service['build']['dockerfile']}, not deploy/Dockerfile")
if not os.path.exists(os.path.join(source, "deploy", "Dockerfile")):
    errors.append("deploy/Dockerfile is missing")
if errors:
    sys.exit("docker-compose.yml:\n  " + "\n  ".join(errors))
print(f"docker-compose.yml: {len(config['services'])} services ok")
