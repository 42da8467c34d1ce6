#!/usr/bin/env bash
# Installs what panda-rl needs on Debian 12, only what is missing. Idempotent.
#   scripts/setup.sh            build and run dependencies
#   scripts/setup.sh --slurm    also a one-node Slurm (for the Slurm backend's tests)
#   scripts/setup.sh --sb3      also stable-baselines3 2.4.1 in .venv-sb3 (implementation: sb3)
# The flags combine (scripts/setup.sh --slurm --sb3).
# Also builds the panda_rl Python package (python/) into the virtualenv .venv (see README).
set -euo pipefail
cd "$(dirname "$0")/.."

slurm=0
sb3=0
for arg in "$@"; do
  case "$arg" in
    --slurm) slurm=1 ;;
    --sb3) sb3=1 ;;
    *) echo "setup: unknown option $arg (valid: --slurm, --sb3)" >&2; exit 2 ;;
  esac
done

packages=(
  build-essential pkg-config git
  curl ca-certificates         # rustup, when no Rust toolchain is installed
  libclang-dev                 # bindgen (MuJoCo FFI)
  libmujoco-dev                # MuJoCo 2.2.2
  libtorch-dev                 # LibTorch 1.13.1 for tch 0.10.3
  libopenblas0-openmp          # fast BLAS for LibTorch (the reference BLAS is ~30x slower)
  libegl1 libegl-mesa0 libgl1-mesa-dri libgl1  # headless offscreen rendering (runner replay --render)
  fonts-dejavu-core            # text in report figures
  python3 python3-venv         # the panda_rl Python package (python/), in .venv
  sshfs openssh-sftp-server    # tests/experiment/lock_fs.rs: the run-folder lock on a FUSE filesystem
  procps                       # pgrep: scripts/study-resume.sh finds a study's running sweep
)
if ((slurm)); then
  packages+=(slurmctld slurmd slurm-client munge)
fi
# SB3 2.4.1 accepts torch >= 1.13 and gymnasium 1.0. PyPI's torch wheels pull in CUDA (GBs), so
# PyTorch and numpy come from Debian; the venv .venv-sb3 sees them. `import stable_baselines3`
# also imports matplotlib and pandas (its logger), which python3-torch does not pull in.
if ((sb3)); then
  packages+=(python3-torch python3-numpy python3-typing-extensions python3-matplotlib python3-pandas)
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  sudo=""
  if [[ $(id -u) -ne 0 ]]; then
    if ! command -v sudo >/dev/null 2>&1; then
      echo "setup: installing packages needs root: run this as root, or install sudo" >&2
      exit 1
    fi
    sudo="sudo"
  fi
  $sudo apt-get update -q
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
else
  echo "setup: system packages present"
fi

# Rust: Debian's rustc is too old for the dependencies; rustup installs a current stable
# toolchain for this user (with rustfmt and clippy, which .ci/run uses).
if ! command -v cargo >/dev/null 2>&1 && [[ -x "$HOME/.cargo/bin/cargo" ]]; then
  export PATH="$HOME/.cargo/bin:$PATH"
fi
if ! command -v cargo >/dev/null 2>&1; then
  echo "setup: installing a stable Rust toolchain with rustup into ~/.cargo"
  installer=$(mktemp)
  if ! curl --proto '=https' --tlsv1.2 -sSf https://sh.rustup.rs -o "$installer"; then
    echo "setup: cannot download rustup from https://sh.rustup.rs: install a Rust toolchain" \
      "(https://rustup.rs) and rerun" >&2
    exit 1
  fi
  sh "$installer" -y --profile minimal --component rustfmt,clippy
  rm -f "$installer"
  export PATH="$HOME/.cargo/bin:$PATH"
elif command -v rustup >/dev/null 2>&1; then
  for c in rustfmt clippy; do
    if ! rustup component list --installed 2>/dev/null | grep -q "^$c"; then
      rustup component add "$c"
    fi
  done
fi

# The panda_rl Python package: a virtualenv on Debian's python3 with pinned build and test
# tools, and the package built from python/ (cargo reuses target/, so an unchanged tree
# rebuilds in seconds).
venv=.venv
if [[ ! -x "$venv/bin/python" ]]; then
  echo "setup: making the Python virtualenv $venv"
  /usr/bin/python3 -m venv "$venv"
fi
python_pins=(maturin==1.16.0 gymnasium==1.0.0 numpy==1.26.4 pytest==8.3.5 tensorboard==2.20.0 protobuf==7.37.1)
installed=$("$venv/bin/python" -m pip freeze 2>/dev/null | grep -cxF -f <(printf '%s\n' "${python_pins[@]}") || true)
if [[ "$installed" -ne ${#python_pins[@]} ]]; then
  echo "setup: installing ${python_pins[*]} into $venv"
  "$venv/bin/python" -m pip install -q --disable-pip-version-check "${python_pins[@]}"
fi
echo "setup: building the panda_rl Python package (python/) into $venv"
rm -rf target/wheels
"$venv/bin/maturin" build --release --quiet --auditwheel skip -m python/Cargo.toml -i "$venv/bin/python" --out target/wheels
"$venv/bin/python" -m pip install -q --disable-pip-version-check --force-reinstall --no-deps target/wheels/panda_rl-*.whl

if ((sb3)); then
  # python3-torch brings libopenblas0-pthread, whose BLAS outranks the OpenMP one LibTorch is
  # measured with: keep the OpenMP OpenBLAS the one the runtime links resolve to.
  for alt in libblas.so.3 liblapack.so.3 libopenblas.so.0; do
    want=$(update-alternatives --list "$alt-x86_64-linux-gnu" 2>/dev/null | grep /openblas-openmp/ || true)
    have=$(readlink -f "/etc/alternatives/$alt-x86_64-linux-gnu" 2>/dev/null || true)
    if [[ -n "$want" && "$have" != "$want" ]]; then
      sudo=""
      [[ $(id -u) -ne 0 ]] && sudo="sudo"
      $sudo update-alternatives --quiet --set "$alt-x86_64-linux-gnu" "$want"
    fi
  done
  venv_sb3=.venv-sb3
  if [[ ! -x "$venv_sb3/bin/python" ]]; then
    echo "setup: making the SB3 virtualenv $venv_sb3"
    /usr/bin/python3 -m venv --system-site-packages "$venv_sb3"
  fi
  # --no-deps: Debian's torch calls itself 1.13.0a0, which pip does not count as >= 1.13.
  sb3_pins=(stable-baselines3==2.4.1 gymnasium==1.0.0 farama-notifications==0.0.4 cloudpickle==3.1.3)
  installed=$("$venv_sb3/bin/python" -m pip freeze 2>/dev/null | tr "[:upper:]_" "[:lower:]-" | grep -cxF -f <(printf '%s\n' "${sb3_pins[@]}") || true)
  if [[ "$installed" -ne ${#sb3_pins[@]} ]]; then
    echo "setup: installing ${sb3_pins[*]} into $venv_sb3"
    "$venv_sb3/bin/python" -m pip install -q --disable-pip-version-check --no-deps "${sb3_pins[@]}"
  fi
  "$venv_sb3/bin/python" -m pip install -q --disable-pip-version-check --force-reinstall --no-deps target/wheels/panda_rl-*.whl
  "$venv_sb3/bin/python" -m panda_rl.sb3_train --check >/dev/null
  echo "setup: stable-baselines3 ready in $venv_sb3"
fi
