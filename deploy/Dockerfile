# ttvla on Debian 12: the project's packages (deploy/install-deps.sh), built in Release, with the
# shipped weights, assets and DDS profiles. One image runs every service; docker-compose.yml picks
# the command. Build from the repository root:
#   docker build -f deploy/Dockerfile -t ttvla .
FROM debian:12

ENV DEBIAN_FRONTEND=noninteractive LANG=C.UTF-8
WORKDIR /opt/ttvla
COPY deploy/install-deps.sh deploy/install-deps.sh
RUN ./deploy/install-deps.sh && rm -rf /var/lib/apt/lists/*

COPY . .
# A portable SIMD level: the image may run on other machines than the one that built it.
RUN rm -rf build && ./scripts/build.sh -DTTVLA_SIMD=x86-64-v3

# Where the services find their files; /data is the volume for results and recordings.
ENV PATH=/opt/ttvla/build/bin:$PATH \
    TTVLA_BIN_DIR=/opt/ttvla/build/bin \
    TTVLA_DEPLOY=/opt/ttvla/deploy \
    TTVLA_ASSETS=/opt/ttvla/assets \
    TTVLA_MODELS=/opt/ttvla/models
VOLUME ["/data"]
CMD ["ttvla", "up"]
