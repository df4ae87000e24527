# The TT-VLA loop as containers, one service each (docs/DEPLOY.md). On one host:
#   docker-compose up -d sim inference reward learner
#   docker-compose run --rm eval          # baseline or TT-VLA episodes, results in ./out
# On one host the services talk over loopback and shared memory only. Across hosts run the same
# file on each host with only that host's services, secured: TTVLA_SECURITY_DIR plus the hosts in
# TTVLA_PEERS. The services refuse to reach other hosts without security unless TTVLA_INSECURE=1
# (then a discovery server may find them: `--profile discovery`, TTVLA_DISCOVERY_SERVER).
#
# Host networking and host IPC: DDS discovery and UDP need the host's interfaces, and services
# on one host exchange frames through shared memory (/dev/shm), which must be the host's.
version: "3.8"

x-service: &service
  image: ttvla:latest
  build:
    context: .
    dockerfile: deploy/Dockerfile
  network_mode: host
  ipc: host
  restart: unless-stopped
  environment:
    TTVLA_DOMAIN: "${TTVLA_DOMAIN:-7}"
    # ttvla_participant (SHM + UDP) on one host; ttvla_participant_udp across hosts.
    TTVLA_PARTICIPANT_PROFILE: "${TTVLA_PARTICIPANT_PROFILE:-ttvla_participant}"
    # Other hosts (common/dds/include/ttvla/dds/network.h): their addresses, comma-separated
    # (secured deployments), or a discovery server's ADDR:PORT (open ones only, TTVLA_INSECURE=1).
    TTVLA_PEERS: "${TTVLA_PEERS:-}"
    ROS_DISCOVERY_SERVER: "${TTVLA_DISCOVERY_SERVER:-}"
    TTVLA_INSECURE: "${TTVLA_INSECURE:-}"
    TTVLA_LOG_LEVEL: "${TTVLA_LOG_LEVEL:-info}"
    # DDS Security: "/opt/ttvla/security" with the files of deploy/security/make-security.sh in
    # TTVLA_SECURITY_FILES (each service takes its own identity); empty: no security.
    TTVLA_SECURITY_DIR: "${TTVLA_SECURITY_DIR:-}"
  volumes:
    # Other weights than the shipped ones: TTVLA_WEIGHTS_DIR with compact_vla.safetensors.
    - "${TTVLA_WEIGHTS_DIR:-./models}:/opt/ttvla/models:ro"
    - "${TTVLA_SECURITY_FILES:-./deploy/security}:/opt/ttvla/security:ro"

services:
  discovery:
    <<: *service
    profiles: ["discovery"]
    command: ["fast-discovery-server", "-i", "0", "-l", "${TTVLA_DISCOVERY_LISTEN:-127.0.0.1}", "-p", "11811"]

  sim:
    <<: *service
    command: ["ttvla-sim"]

  inference:
    <<: *service
    command: ["ttvla-inference", "--temperature", "1.0"]

  reward:
    <<: *service
    command: ["ttvla-reward", "--estimator", "learned"]

  learner:
    <<: *service
    command: ["ttvla-learner"]

  eval:
    <<: *service
    profiles: ["eval"]
    restart: "no"
    command: ["ttvla", "eval", "--services", "external", "--policy", "vla", "--arms", "ttvla",
              "--suite", "${TTVLA_SUITE:-unseen}", "--trials", "${TTVLA_TRIALS:-40}", "--resume",
              "--out", "/data/eval"]
    volumes:
      - "${TTVLA_WEIGHTS_DIR:-./models}:/opt/ttvla/models:ro"
      - "${TTVLA_SECURITY_FILES:-./deploy/security}:/opt/ttvla/security:ro"
      - "${TTVLA_RESULTS_DIR:-./out}:/data"
