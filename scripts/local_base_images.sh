#!/usr/bin/env bash
# Local stand-ins for the Dockerfile's base images, for a machine with a Debian mirror and a
# crates.io route but no container registry (how the image was built and smoke-tested here; with
# Docker Hub reachable you do not need this: `docker build -t demcal .` pulls the real ones).
#
#   scripts/local_base_images.sh [WORKDIR]     # default /tmp/demcal-base; needs root, podman,
#                                              # debootstrap, and a host Rust toolchain (rustup)
#
# debian:bookworm-slim  debootstrap --variant=minbase bookworm from $MIRROR, docs/man/locales
#                       removed and excluded as in the official slim image, `podman import`ed.
# rust:1-bookworm       that image + build-essential, pkg-config, ca-certificates, curl, git + the
#                       host's stable toolchain (without its 800 MB of HTML docs) under
#                       RUSTUP_HOME=/usr/local/rustup, CARGO_HOME=/usr/local/cargo with the binaries
#                       on PATH, as in the official image (no rustup binary), + the host's extra CA
#                       certificates from /usr/local/share/ca-certificates (a TLS-intercepting
#                       egress proxy here), so cargo inside reaches index.crates.io as the host's does.
# Both are tagged docker.io/library/..., so the Dockerfile's FROM lines resolve without a registry
# (build with `podman build --pull=never`).
set -euo pipefail

WORK=${1:-/tmp/demcal-base}
MIRROR=${MIRROR:-http://deb.debian.org/debian}
TOOLCHAIN=${TOOLCHAIN:-$(rustc --print sysroot)}
RUST_VERSION=$("$TOOLCHAIN/bin/rustc" --version | awk '{print $2}')
mkdir -p "$WORK"

# ---- debian:bookworm-slim ----
R=$WORK/slim
if [ ! -x "$R/bin/sh" ]; then
    debootstrap --variant=minbase bookworm "$R" "$MIRROR"
fi
rm -rf "$R"/var/cache/apt/archives/*.deb "$R"/var/lib/apt/lists/* "$R"/var/log/* \
    "$R"/usr/share/doc/* "$R"/usr/share/man/* "$R"/usr/share/info/*
find "$R/usr/share/locale" -mindepth 1 -maxdepth 1 ! -name locale.alias -exec rm -rf {} +
cat > "$R/etc/dpkg/dpkg.cfg.d/docker" <<'EOF'
# as in the official debian:*-slim images
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/groff/*
path-exclude /usr/share/info/*
path-exclude /usr/share/lintian/*
path-exclude /usr/share/linda/*
path-exclude /usr/share/locale/*
path-include /usr/share/locale/locale.alias
EOF
cat > "$R/etc/apt/apt.conf.d/docker-clean" <<'EOF'
DPkg::Post-Invoke { "rm -f /var/cache/apt/archives/*.deb /var/cache/apt/archives/partial/*.deb /var/cache/apt/*.bin || true"; };
APT::Update::Post-Invoke { "rm -f /var/cache/apt/archives/*.deb /var/cache/apt/archives/partial/*.deb /var/cache/apt/*.bin || true"; };
Dir::Cache::pkgcache "";
Dir::Cache::srcpkgcache "";
EOF
: > "$R/etc/hostname"
rm -f "$R/etc/resolv.conf"
tar --numeric-owner -C "$R" -c . | podman import \
    --change 'CMD ["bash"]' \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    - docker.io/library/debian:bookworm-slim

# ---- rust:1-bookworm ----
C=$WORK/rust-ctx
rm -rf "$C" && mkdir -p "$C/certs" "$C/toolchain"
cp -a "$TOOLCHAIN/bin" "$TOOLCHAIN/lib" "$TOOLCHAIN/libexec" "$TOOLCHAIN/etc" "$C/toolchain/"
rm -f "$C"/toolchain/lib/rustlib/manifest-rust-docs-*
cp /usr/local/share/ca-certificates/*.crt "$C/certs/" 2>/dev/null || true
cat > "$C/Containerfile" <<EOF
FROM docker.io/library/debian:bookworm-slim
RUN apt-get update \\
    && apt-get install -y --no-install-recommends build-essential pkg-config ca-certificates curl git \\
    && rm -rf /var/lib/apt/lists/*
COPY certs/ /usr/local/share/ca-certificates/
RUN update-ca-certificates
ENV RUSTUP_HOME=/usr/local/rustup \\
    CARGO_HOME=/usr/local/cargo \\
    PATH=/usr/local/cargo/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \\
    RUST_VERSION=$RUST_VERSION
COPY toolchain/ /usr/local/rustup/toolchains/$RUST_VERSION-x86_64-unknown-linux-gnu/
RUN mkdir -p /usr/local/cargo/bin \\
    && for b in cargo rustc rustdoc cargo-clippy clippy-driver cargo-fmt rustfmt; do \\
         ln -s /usr/local/rustup/toolchains/$RUST_VERSION-x86_64-unknown-linux-gnu/bin/\$b /usr/local/cargo/bin/\$b; \\
       done \\
    && chmod -R a+w /usr/local/cargo \\
    && rustc --version && cargo --version
EOF
podman build --pull=never --network host -t docker.io/library/rust:1-bookworm -f "$C/Containerfile" "$C"
podman images --filter reference=docker.io/library/debian --filter reference=docker.io/library/rust
