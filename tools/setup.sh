#!/usr/bin/env bash
# Installs what svm-insert needs on a fresh Debian/Ubuntu machine (run as root or with sudo):
# the lavapipe software Vulkan driver (or any Vulkan driver), Chromium for the study-page test,
# libtorch for tch, and the Rust components used by CI.
# Safe to run again: it only installs what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

SUDO=""
if [ "$(id -u)" != 0 ] && command -v sudo >/dev/null; then SUDO=sudo; fi

need_apt=()
# chromium: the headless browser that tests the A/B study page (tests/study_browser.rs).
for pkg in mesa-vulkan-drivers libvulkan1 chromium; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need_apt+=("$pkg")
done
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "setup: installing ${need_apt[*]}" >&2
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi

if command -v rustup >/dev/null; then
  rustup component list --installed 2>/dev/null | grep -q '^clippy' || rustup component add clippy rustfmt >&2 || true
fi

# libtorch 2.13.0 for tch (a small venv under $HOME/.cache/svm-insert, ~30 s once), linked as .libtorch
# where .cargo/config.toml points LIBTORCH.
libtorch="$(tools/install-libtorch.sh | tail -n1)"
ln -sfn "$libtorch" .libtorch
echo "setup: libtorch at $libtorch (linked as .libtorch)" >&2
