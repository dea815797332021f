#!/usr/bin/env bash
# Installs the Debian 12 packages sand needs to build, test and run. Idempotent, quiet when all
# is present. Needs root (or sudo) only when something is missing.
#
#   tools/deps.sh            what building, testing and running need
#   tools/deps.sh --train    and the photographs tools/train_detector.sh renders training crops
#                            on (backgrounds and textures; see assets/ATTRIBUTION.md)
set -euo pipefail
packages=(
  build-essential cmake ninja-build pkg-config
  libvulkan-dev mesa-vulkan-drivers vulkan-validationlayers vulkan-tools glslang-tools
  libglm-dev libtinygltf-dev libopencv-dev libeigen3-dev doctest-dev libmeshoptimizer-dev
  libcli11-dev nlohmann-json3-dev libopen3d-dev
  python3 python3-dev python3-numpy python3-scipy python3-torch python3-torchvision
  pybind11-dev python3-pytest
)
if [ "${1:-}" = "--train" ]; then
  packages+=(mate-backgrounds gimp-data ukui-wallpapers lomiri-wallpapers-20.04)
elif [ -n "${1:-}" ]; then
  echo "tools/deps.sh: unknown option $1 (only --train)" >&2
  exit 2
fi
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
echo "tools/deps.sh: installing ${missing[*]}"
sudo=""
if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
