#!/usr/bin/env bash
# Source this at the start of a device-machine call, from the repository root:
#   . bench/device_setup.sh
# The device has JAX with CUDA but not xminigrid (nor, maybe, its dependencies) and no
# network: it installs the carried wheels of .whl/ whose module does not import there, and
# with .mjdev/ (bench/make_device_bundle.sh) the MuJoCo wheels and scene assets, and with
# xla-cache.tar the compile cache an earlier call packed.
site=/tmp/site
mkdir -p "$site"
need=()
for w in .whl/*.whl; do
  [ -e "$w" ] || continue
  dist=$(basename "$w" | cut -d- -f1 | tr 'A-Z' 'a-z')
  case "$dist" in
    absl_py) mod=absl ;; pyyaml) mod=yaml ;; markdown_it_py) mod=markdown_it ;;
    *) mod=$dist ;;
  esac
  python3 -c "import $mod" 2>/dev/null || need+=("$w")
done
bundle=.mjdev
[ -d "$bundle/whl" ] || { [ -d whl ] && [ -f assets.tar.xz ] && bundle=.; }  # sourced inside .mjdev/
if [ -d "$bundle/whl" ]; then
  need+=("$bundle"/whl/*.whl)
  mkdir -p /tmp/mj && tar xJf "$bundle/assets.tar.xz" -C /tmp/mj
  export LIMEN_MENAGERIE=/tmp/mj/assets/menagerie LIMEN_PLAYGROUND=/tmp/mj/assets/playground
fi
if [ ${#need[@]} -gt 0 ]; then
  echo "installing: ${need[*]##*/}"
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
    --target "$site" "${need[@]}" || return 1
fi
export PYTHONPATH=$site:$PWD PYTHONUNBUFFERED=1
# The last call's compile cache, if carried (bench/xla_cache.sh; end a call with
# `bash bench/xla_cache.sh pack $OUT` to bring it back).
[ -f xla-cache.tar ] && bash bench/xla_cache.sh unpack xla-cache.tar
# Candidates are traced behind bubblewrap (limen/safety/wall.py); the device has no package
# registry to install it from, so where it lacks bwrap the tracer runs unwalled (still its
# own process, with seccomp; the trainer never runs candidate code either way).
if ! command -v bwrap >/dev/null; then
  echo "no bwrap here: LIMEN_UNSAFE_NO_SANDBOX=1"
  export LIMEN_UNSAFE_NO_SANDBOX=1
fi
nvidia-smi -L
python3 -c "import jax; print('jax', jax.__version__, jax.devices())"
