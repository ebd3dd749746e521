#!/usr/bin/env bash
# Installs what Penumbra needs from Debian 12 when it is missing:
# the Vulkan loader, lavapipe (Mesa's CPU Vulkan driver, preferring the
# bookworm-backports build), the Khronos validation layer, shaderc and glslang,
# and every tool and file the tests use (C/C++ compilers, fonts, Xvfb, xwd).
# A test that finds one missing skips with a notice and fails under CI.
# Runs apt through sudo when not root; otherwise prints the exact command.
set -euo pipefail

missing=()
have_file() { compgen -G "$1" >/dev/null; }

have_file "/usr/lib/*/libvulkan.so.1" || missing+=(libvulkan1)
have_file "/usr/share/vulkan/icd.d/lvp_icd*.json" || missing+=(mesa-vulkan-drivers)
have_file "/usr/share/vulkan/explicit_layer.d/VkLayer_khronos_validation.json" || missing+=(vulkan-validationlayers)
have_file "/usr/lib/*/libshaderc_combined.a" || missing+=(libshaderc-dev)
command -v glslangValidator >/dev/null || missing+=(glslang-tools)
# The benchmark's charts draw their text with DejaVu Sans (charts without text otherwise).
have_file "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf" || missing+=(fonts-dejavu-core)
command -v cc >/dev/null || missing+=(gcc)
command -v c++ >/dev/null || missing+=(g++)
# The viewer (`penumbra view`, winit on X11) and its test under a virtual X server.
command -v Xvfb >/dev/null || missing+=(xvfb)
# The viewer test's X screenshot of the presented window (xwd).
command -v xwd >/dev/null || missing+=(x11-apps)
have_file "/usr/lib/*/libX11.so.6" || missing+=(libx11-6)
have_file "/usr/lib/*/libX11-xcb.so.1" || missing+=(libx11-xcb1)
have_file "/usr/lib/*/libxcb.so.1" || missing+=(libxcb1)
have_file "/usr/lib/*/libXcursor.so.1" || missing+=(libxcursor1)
have_file "/usr/lib/*/libXrandr.so.2" || missing+=(libxrandr2)
have_file "/usr/lib/*/libXi.so.6" || missing+=(libxi6)
have_file "/usr/lib/*/libxkbcommon.so.0" || missing+=(libxkbcommon0)
have_file "/usr/lib/*/libxkbcommon-x11.so.0" || missing+=(libxkbcommon-x11-0)

if [ ${#missing[@]} -eq 0 ]; then
    exit 0
fi

echo "penumbra: installing missing system packages: ${missing[*]}" >&2

if [ "$(id -u)" -eq 0 ]; then
    SUDO=""
elif command -v sudo >/dev/null && sudo -n true 2>/dev/null; then
    SUDO="sudo"
else
    cat >&2 <<MSG
penumbra: cannot install packages (not root and no passwordless sudo).
Please run, as root:
  echo 'deb http://deb.debian.org/debian bookworm-backports main' > /etc/apt/sources.list.d/bookworm-backports.list
  apt-get update
  apt-get install -y -t bookworm-backports mesa-vulkan-drivers || apt-get install -y mesa-vulkan-drivers
  apt-get install -y ${missing[*]}
MSG
    exit 1
fi

export DEBIAN_FRONTEND=noninteractive
backports=/etc/apt/sources.list.d/bookworm-backports.sources
if grep -q 'bookworm' /etc/os-release 2>/dev/null && ! grep -rqs 'bookworm-backports' /etc/apt/sources.list /etc/apt/sources.list.d/; then
    $SUDO tee "$backports" >/dev/null <<SRC
Types: deb
URIs: http://deb.debian.org/debian
Suites: bookworm-backports
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
SRC
fi
$SUDO apt-get update -qq

for pkg in "${missing[@]}"; do
    if [ "$pkg" = mesa-vulkan-drivers ]; then
        # Mesa 25 (backports) runs more shadow-mapping workloads correctly than 22.3.
        $SUDO apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers \
            || $SUDO apt-get install -y -qq mesa-vulkan-drivers
    fi
done
rest=()
for pkg in "${missing[@]}"; do [ "$pkg" = mesa-vulkan-drivers ] || rest+=("$pkg"); done
if [ ${#rest[@]} -gt 0 ]; then
    $SUDO apt-get install -y -qq "${rest[@]}"
fi
echo "penumbra: system packages ready" >&2
