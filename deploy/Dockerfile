# The graspd image: graspd and graspctl on Debian 12 with only the shared libraries they load.
# Build it with deploy/build-image.sh (podman, --format docker so that HEALTHCHECK is kept); by hand:
#   podman build --isolation chroot --format docker -f deploy/Dockerfile \
#       --build-arg BASE_IMAGE=docker.io/library/debian:bookworm-slim -t graspd .
# The context is the repository's top; only the sources graspd and graspctl are built from are copied.
ARG BASE_IMAGE=docker.io/library/debian:bookworm-slim

# --- build: the -dev packages (deploy/install-deps.sh, the one list), then graspd and graspctl -----
FROM ${BASE_IMAGE} AS build
SHELL ["/bin/bash", "-o", "pipefail", "-euc"]
ENV DEBIAN_FRONTEND=noninteractive
# Only the package list first, so that a change of the sources keeps this layer cached.
COPY deploy/install-deps.sh /src/deploy/install-deps.sh
RUN /src/deploy/install-deps.sh && rm -rf /var/lib/apt/lists/*

COPY CMakeLists.txt /src/
COPY core /src/core
COPY proto /src/proto
COPY client /src/client
COPY server /src/server
ARG BUILD_JOBS=2
RUN cmake -S /src -B /build -DCMAKE_BUILD_TYPE=Release \
        -DGRASP_BUILD_TESTS=OFF -DGRASP_BUILD_BENCHMARKS=OFF -DGRASP_BUILD_SERVICE=ON \
 && cmake --build /build -j "${BUILD_JOBS}" --target graspd graspctl \
 && mkdir -p /out \
 && cp /build/server/graspd /build/client/graspctl /out/

# The Debian packages owning every shared library the two binaries load (ldd), into
# /out/runtime-packages.txt. With usr-merge a library may be found under /lib but known to dpkg
# under /usr/lib (or the other way round), and alternatives (BLAS, LAPACK) are symlinks owned by no
# package: try the path as found and its real path, each with and without /usr.
RUN for bin in /out/graspd /out/graspctl; do \
      if ldd "$bin" | grep -q 'not found'; then ldd "$bin" >&2; echo "unresolved library of $bin" >&2; exit 1; fi; \
      ldd "$bin" | awk '$2 == "=>" && $3 ~ /^\// { print $3 } $1 ~ /^\// { print $1 }'; \
    done | sort -u > /out/runtime-libraries.txt \
 && while read -r lib; do \
      pkg=""; \
      for p in "$lib" "$(realpath "$lib")"; do \
        for c in "$p" "${p#/usr}" "/usr$p"; do \
          pkg="$(dpkg-query -S "$c" 2>/dev/null | grep -v '^diversion' | head -n 1 | sed 's/[:,].*//')" || true; \
          [ -n "$pkg" ] && break 2; \
        done; \
      done; \
      if [ -z "$pkg" ]; then echo "no Debian package owns $lib ($(realpath "$lib"))" >&2; exit 1; fi; \
      echo "$pkg"; \
    done < /out/runtime-libraries.txt | sort -u > /out/runtime-packages.txt \
 && if grep -E -- '-dev$' /out/runtime-packages.txt; then echo "a -dev package among the runtime packages" >&2; exit 1; fi \
 && echo "runtime packages:" $(cat /out/runtime-packages.txt)

# --- runtime: those packages, the two binaries, a non-root user ----------------------------------
FROM ${BASE_IMAGE} AS runtime
SHELL ["/bin/bash", "-o", "pipefail", "-euc"]
COPY --from=build /out/runtime-packages.txt /usr/local/share/graspplan/runtime-packages.txt
RUN export DEBIAN_FRONTEND=noninteractive \
 && apt-get -o Acquire::Retries=3 update -qq \
 && xargs -a /usr/local/share/graspplan/runtime-packages.txt \
        apt-get -o Acquire::Retries=3 install -y -qq --no-install-recommends \
 && apt-get clean \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/*.bin /var/log/apt/* /var/log/dpkg.log
# A fixed numeric UID/GID, so that Kubernetes' runAsNonRoot can verify it from USER.
RUN groupadd --gid 10001 graspd \
 && useradd --uid 10001 --gid 10001 --no-create-home --home-dir /nonexistent \
        --shell /usr/sbin/nologin graspd
COPY --from=build /out/graspd /out/graspctl /usr/local/bin/

ARG BASE_IMAGE
ARG VERSION=unknown
ARG VCS_REF=unknown
LABEL org.opencontainers.image.title="graspd" \
      org.opencontainers.image.description="graspplan: gRPC service planning robot-hand grasps (graspd, graspctl; built-in hand bh3)" \
      org.opencontainers.image.version="${VERSION}" \
      org.opencontainers.image.revision="${VCS_REF}" \
      org.opencontainers.image.base.name="${BASE_IMAGE}"

USER 10001:10001
WORKDIR /
# gRPC (graspplan.v1, health, reflection); Prometheus metrics (graspd --metrics-listen).
EXPOSE 50051 9464
HEALTHCHECK --interval=10s --timeout=5s --start-period=5s --retries=3 \
    CMD ["/usr/local/bin/graspctl", "--server", "127.0.0.1:50051", "--timeout", "2", "health"]
# graspd handles SIGTERM/SIGINT itself (drains, exits 0) and starts no children: it can be PID 1.
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/graspd"]
# Serves what it EXPOSEs: gRPC and the metrics endpoint.
CMD ["--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:9464"]
