#!/usr/bin/env bash
# The integer kernels (crate sayzen-kernels) built for aarch64 and tested under qemu-user
# against the portable integers: once on an emulated CPU with `dotprod` (the `sdot` path)
# and once on a Cortex-A72 without it (the `smull` path).
#
#   scripts/test_arm64.sh            # needs rustup, and Debian's cross gcc and qemu-user
#
# Installs what it needs where it may (rustup's aarch64 standard library; with apt, as
# root: gcc-aarch64-linux-gnu, libc6-dev-arm64-cross, qemu-user). Exit 0 only when both
# runs pass, except that with SAYZEN_ARM64_OPTIONAL=1 (scripts/test.sh) a machine that
# cannot fetch rustup's aarch64 standard library says so and skips.
set -euo pipefail
cd "$(dirname "$0")/.."
target=aarch64-unknown-linux-gnu
if ! rustup target list --installed | grep -qx "$target"; then
    if ! rustup target add "$target"; then
        echo "test_arm64: SKIPPED, rustup could not fetch the $target standard library" >&2
        [ "${SAYZEN_ARM64_OPTIONAL:-0}" = 1 ] && exit 0
        exit 1
    fi
fi
if ! command -v aarch64-linux-gnu-gcc >/dev/null || ! command -v qemu-aarch64 >/dev/null; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        packages=(gcc-aarch64-linux-gnu libc6-dev-arm64-cross qemu-user)
        export DEBIAN_FRONTEND=noninteractive
        apt-get install -y -qq "${packages[@]}" >/dev/null ||
            { apt-get update -qq && apt-get install -y -qq "${packages[@]}" >/dev/null; }
    else
        echo "test_arm64: needs aarch64-linux-gnu-gcc and qemu-aarch64 (Debian: gcc-aarch64-linux-gnu libc6-dev-arm64-cross qemu-user)" >&2
        exit 1
    fi
fi
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
for cpu in max:1 cortex-a72:0; do
    export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER="qemu-aarch64 -L /usr/aarch64-linux-gnu -cpu ${cpu%%:*}"
    export SAYZEN_EXPECT_DOTPROD=${cpu##*:}
    echo "test_arm64: qemu -cpu ${cpu%%:*} (dotprod: $SAYZEN_EXPECT_DOTPROD)" >&2
    cargo test --locked --release --target "$target" -p sayzen-kernels
done
