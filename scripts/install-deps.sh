#!/usr/bin/env bash
# Installs the Debian packages lungmps builds against, only those that are missing.
# Uses apt-get (with sudo when not root). Nothing is downloaded at configure or build time.
set -euo pipefail
PKGS=(cmake ninja-build g++ make pkg-config zlib1g-dev
      libinsighttoolkit5-dev libgdcm-tools
      libvtk9-dev libeigen3-dev nlohmann-json3-dev libgtest-dev
      libssl-dev librsvg2-dev libcairo2-dev fonts-dejavu-core   # SHA-256, the plots and pictures (PNG, text)
      libfftw3-dev
      plastimatch   # a second tool to check the exported displacement fields against (tests)
      python3-pydicom   # a second DICOM reader for the RTSTRUCT lungmps writes (tests/pipeline/check_rtstruct.py)
      snakemake     # the cohort workflow (workflow/Snakefile, make cohort)
      slurm-wlm munge   # a single-node SLURM for the cluster profile's test (scripts/slurm-local.sh)
      clang-format-14)   # the C++ layout check (.clang-format, scripts/check-format.sh)
# --fuzz: also clang with its libFuzzer/sanitizer runtime and OpenMP (make fuzz).
if [ "${1:-}" = "--fuzz" ]; then PKGS+=(clang libclang-rt-14-dev libomp-dev); fi
# One dpkg-query for all of them (make demo runs this every time: 0.05 s instead of 0.6).
# (dpkg-query exits 1 when a package is not known at all, as on a fresh machine: not an error here.)
installed=" $({ dpkg-query -W -f='${Package} ${Status}\n' "${PKGS[@]}" 2>/dev/null || true; } | awk '$NF == "installed" {printf "%s ", $1}')"
missing=()
for p in "${PKGS[@]}"; do
  case "$installed" in *" $p "*) ;; *) missing+=("$p") ;; esac
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PKGS[@]} packages present" >&2
  exit 0
fi
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
echo "install-deps: installing ${missing[*]}" >&2
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >&2
