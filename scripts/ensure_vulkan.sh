#!/usr/bin/env bash
# Make sure SAPIEN finds a Vulkan rendering device.
#
# 1. If SAPIEN already finds a device: nothing to do.
# 2. If an NVIDIA driver is present (nvidia-smi works): never touch the system; report and stop.
# 3. If this is Debian 12 (bookworm) with apt and root: enable bookworm-backports and install
#    mesa-vulkan-drivers (Mesa >= 24, lavapipe CPU Vulkan) from it (one apt-get update, of the
#    backports list alone where the system's lists exist), then check again.
# 4. Anything else: print exactly what the user must install and fail.
#
# Usage: scripts/ensure_vulkan.sh PYTHON
set -euo pipefail
PY="${1:-python3}"

probe() {
    # Exit 0 when SAPIEN can create a render system (i.e. a Vulkan device exists).
    timeout 120 "$PY" - <<'PYEOF' >/dev/null 2>&1
import sapien
sapien.render.RenderSystem()
PYEOF
}

if probe; then
    echo "[vulkan] SAPIEN finds a rendering device."
    exit 0
fi

if command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi >/dev/null 2>&1; then
    echo "[vulkan] An NVIDIA driver is present but SAPIEN finds no Vulkan device." >&2
    echo "[vulkan] Not touching the system. Install the NVIDIA Vulkan ICD that matches your driver" >&2
    echo "[vulkan] (e.g. the libnvidia-gl-<version> package) and make sure /usr/share/vulkan/icd.d/nvidia_icd.json exists." >&2
    exit 1
fi

codename=""
if [ -r /etc/os-release ]; then
    # shellcheck disable=SC1091
    . /etc/os-release
    codename="${VERSION_CODENAME:-}"
    distro="${ID:-}"
fi

if [ "${distro:-}" = "debian" ] && [ "$codename" = "bookworm" ] && command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
    echo "[vulkan] Debian 12 detected: installing mesa-vulkan-drivers (Mesa >= 24, lavapipe) from bookworm-backports."
    src=/etc/apt/sources.list.d/vs-lightning-backports.list
    if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
        echo "deb http://deb.debian.org/debian bookworm-backports main" > "$src"
    fi
    export DEBIAN_FRONTEND=noninteractive
    install_mesa() { apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers libvulkan1 >/dev/null; }
    # One `apt-get update`, of what is needed: where the system's lists are there already (apt ran
    # before), refresh only bookworm-backports' (the main archive's indices are the bulk of an
    # update); a fresh image without lists, or an install that fails on stale main lists, gets
    # the full update.
    if ls /var/lib/apt/lists/*_dists_bookworm_main_binary-*_Packages* >/dev/null 2>&1; then
        only=$(mktemp)
        echo "deb http://deb.debian.org/debian bookworm-backports main" > "$only"
        apt-get update -qq -o Dir::Etc::sourcelist="$only" -o Dir::Etc::sourceparts="-" -o APT::Get::List-Cleanup="0"
        rm -f "$only"
        if ! install_mesa 2>/dev/null; then
            echo "[vulkan] the installed package lists are stale: updating them all."
            apt-get update -qq
            install_mesa
        fi
    else
        apt-get update -qq
        install_mesa
    fi
    if probe; then
        echo "[vulkan] OK: SAPIEN now renders on the CPU via lavapipe ($(dpkg-query -W -f='${Version}' mesa-vulkan-drivers))."
        exit 0
    fi
    echo "[vulkan] mesa-vulkan-drivers from bookworm-backports was installed but SAPIEN still finds no device." >&2
    exit 1
fi

cat >&2 <<'MSG'
[vulkan] SAPIEN found no Vulkan rendering device, and this is not a Debian 12 machine where the
[vulkan] install can fix it automatically (or we are not root). Install a Vulkan driver yourself:
[vulkan]   - NVIDIA GPU: the NVIDIA driver with its Vulkan ICD (nvidia_icd.json).
[vulkan]   - CPU only: Mesa >= 24 with lavapipe, e.g.
[vulkan]       Ubuntu 24.04+:  sudo apt-get install mesa-vulkan-drivers libvulkan1
[vulkan]       Debian 12:      add bookworm-backports, then apt-get install -t bookworm-backports mesa-vulkan-drivers
[vulkan]       Fedora:         sudo dnf install mesa-vulkan-drivers vulkan-loader
[vulkan] Check with:  vulkaninfo --summary   (package vulkan-tools)
MSG
exit 1
