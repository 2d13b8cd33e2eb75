# Multi-stage image for lprnet-server, lprnet and lprnet-client on Debian 12.
# Build: docker/build.sh (podman, no registry needed), or from the repository root
#   docker build -f docker/Dockerfile -t lprnet .
FROM debian:12-slim AS build
WORKDIR /src
COPY . .
# The product only (no tests, benchmarks or test oracles); /ccache is the host's cache when
# docker/build.sh lends it, an empty folder otherwise.
ENV CCACHE_DIR=/ccache
RUN LPRNET_NO_TEST_ORACLES=1 \
    LPRNET_CMAKE_ARGS="-DLPRNET_BUILD_TESTS=OFF -DLPRNET_BUILD_BENCHMARKS=OFF" ./setup.sh \
 && rm -rf /var/lib/apt/lists/*

FROM debian:12-slim
# Runtime libraries only (what `ldd` lists for the three binaries and the modules, by package),
# without documentation, manual pages and translations (licences kept).
RUN printf '%s\n' 'path-exclude /usr/share/doc/*' 'path-include /usr/share/doc/*/copyright' \
      'path-exclude /usr/share/man/*' 'path-exclude /usr/share/info/*' \
      'path-exclude /usr/share/locale/*' 'path-include /usr/share/locale/locale.alias' \
      > /etc/dpkg/dpkg.cfg.d/lprnet-slim \
 && apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libgrpc++1.51 libprotobuf32 libpcl-io1.13 libpcl-common1.13 libpcl-features1.13 \
      libpcl-registration1.13 libpcl-filters1.13 libpcl-kdtree1.13 libpcl-search1.13 \
      libpcl-sample-consensus1.13 libgdal32 libproj25 proj-data libspdlog1.10 libfmt9 \
      libprometheus-cpp-core1.0 libtorch1.13 libopenblas0-openmp libpng16-16 ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /var/lib/lprnet lprnet \
 && mkdir -p /var/lib/lprnet/models \
 && chown -R lprnet:lprnet /var/lib/lprnet
COPY --from=build /src/build/server/lprnet-server /src/build/client/lprnet-client \
                  /src/build/core/cli/lprnet /usr/local/bin/
# The modules the binaries load on first use (PCD / baselines, GeoTIFF, the network).
COPY --from=build /src/build/modules/ /usr/local/lib/lprnet/
COPY models/default /usr/local/share/lprnet/models/default
COPY models/fmr /usr/local/share/lprnet/models/fmr
COPY models/pointnetlk /usr/local/share/lprnet/models/pointnetlk
COPY models/lk /usr/local/share/lprnet/models/lk
COPY models/fast /usr/local/share/lprnet/models/fast
ENV LPRNET_DEFAULT_MODEL=/usr/local/share/lprnet/models/default/5
USER lprnet
WORKDIR /var/lib/lprnet
# The model repository (<root>/<name>/<version>/, DEFAULT, training's .jobs/): a volume, so
# versions outlive the container and a training worker can share them with serving.
VOLUME /var/lib/lprnet/models
# gRPC, then Prometheus /metrics.
EXPOSE 50051 9090
HEALTHCHECK --interval=10s --timeout=5s --start-period=60s --retries=3 \
  CMD ["lprnet-client", "--server", "127.0.0.1:50051", "--timeout", "4", "health"]
ENTRYPOINT ["lprnet-server"]
CMD ["--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:9090", \
     "--model-root", "/var/lib/lprnet/models"]
