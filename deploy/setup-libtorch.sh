#!/usr/bin/env bash
# Assemble the libtorch that `server` (through tch / torch-sys) builds and runs against, and
# point <repo>/.libtorch at it (.cargo/config.toml sets LIBTORCH to that path).
#
# PyPI has no CPU-only torch wheel and tch's own download host is out of reach, so the folder
# is cut out of three pinned, hash-checked wheels: the torch wheel's headers and CPU libraries,
# plus the two CUDA runtime libraries that libtorch_cpu.so names as NEEDED (it loads and runs
# on a machine without a GPU). libtorch_cuda.so is left out: the result is CPU-only.
#
# Idempotent: a complete folder for this recipe is recognised by its marker and skipped.
# Atomic: the folder is assembled in a temporary directory beside its destination and renamed
# into place with the marker already inside, so a half-fetched folder is never taken for a
# whole one. The wheels are downloaded into that temporary directory and deleted with it (see
# "Wheels" below).
#
# Environment:
#   UAV_ISAC_CACHE  cache root, outside the checkout (default: $XDG_CACHE_HOME/uav-isac or
#                   ~/.cache/uav-isac); the folder lands in $UAV_ISAC_CACHE/libtorch-2.15.0
#   PYTHON          interpreter that runs pip (default: python3); only pip and zipfile are used
set -euo pipefail

TORCH_VERSION=2.15.0 # the version torch-sys 0.27 checks for
CUDA_VERSION=13.2.86 # nvidia-cuda-runtime / nvidia-cuda-cupti wheels matching torch 2.15.0+cu132

# Wheel file -> sha256. The platform tags are pinned below, so these exact files are fetched on
# every linux x86_64 machine, whatever its own Python version.
WHEELS=(
  "torch-${TORCH_VERSION}-cp311-cp311-manylinux_2_28_x86_64.whl 48c2d861134c0b5697c7602cb5ffa68f62a2989fdcd1717e593356f67996ca1e"
  "nvidia_cuda_runtime-${CUDA_VERSION}-py3-none-manylinux2014_x86_64.manylinux_2_17_x86_64.whl 3498247680dfddce31bad102af7e3e26fc795342a3cac64722bb0fa95e7f60f0"
  "nvidia_cuda_cupti-${CUDA_VERSION}-py3-none-manylinux_2_25_x86_64.whl 8fa29f15dd8336181f961764d9d95236fc6b931dd0c8fcf8cd70aab0c310b586"
)
REQUIREMENTS=(
  "torch==${TORCH_VERSION}"
  "nvidia-cuda-runtime==${CUDA_VERSION}"
  "nvidia-cuda-cupti==${CUDA_VERSION}"
)
# Shared libraries copied into lib/ (wheel member -> lib/<basename>); headers come from
# torch/include/ as a whole.
LIB_MEMBERS=(
  torch/lib/libtorch_cpu.so
  torch/lib/libtorch.so
  torch/lib/libc10.so
  torch/lib/libgomp.so.1
  nvidia/cu13/lib/libcudart.so.13
  nvidia/cu13/lib/libcupti.so.13
)
# First line of the marker: changing the recipe above must change it, so an older folder is
# rebuilt rather than trusted.
RECIPE="uav-isac libtorch recipe 1: torch==${TORCH_VERSION} nvidia-cuda-runtime==${CUDA_VERSION} nvidia-cuda-cupti==${CUDA_VERSION} cpu-only"
MARKER_NAME=.uav-isac-complete

die() {
  echo "setup-libtorch: error: $*" >&2
  exit 1
}
say() { echo "setup-libtorch: $*" >&2; }

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cache=${UAV_ISAC_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/uav-isac}
dest=$cache/libtorch-$TORCH_VERSION
link=$repo/.libtorch
python=${PYTHON:-python3}

case "$(uname -s)-$(uname -m)" in
  Linux-x86_64) ;;
  *) die "the pinned wheels are for Linux x86_64, this machine is $(uname -s) $(uname -m); set LIBTORCH to a libtorch ${TORCH_VERSION} folder yourself" ;;
esac

# What the marker says about a folder: the recipe, then the facts a complete folder has.
describe() {
  local dir=$1 member name
  echo "$RECIPE"
  echo "build-version $(cat "$dir/build-version" 2>/dev/null || echo missing)"
  echo "include-files $(find "$dir/include" -type f 2>/dev/null | wc -l)"
  for member in "${LIB_MEMBERS[@]}"; do
    name=lib/${member##*/}
    echo "$name $(stat -c %s "$dir/$name" 2>/dev/null || echo missing)"
  done
}

is_complete() {
  local dir=$1
  [ -f "$dir/$MARKER_NAME" ] && [ "$(cat "$dir/$MARKER_NAME")" = "$(describe "$dir")" ]
}

point_link() {
  if [ -L "$link" ] || [ ! -e "$link" ]; then
    ln -sfn "$dest" "$link" || die "cannot create the symlink $link -> $dest"
  else
    die "$link exists and is not a symlink; move it away (this script makes it a symlink to $dest)"
  fi
}

mkdir -p "$cache" || die "cannot create the cache folder $cache (set UAV_ISAC_CACHE to a writable place)"

# One assembler at a time per cache (two checkouts may share it); the others wait, then skip.
if command -v flock >/dev/null 2>&1; then
  exec 9>"$cache/.libtorch-$TORCH_VERSION.lock" || die "cannot open the lock file in $cache"
  flock 9 || die "cannot lock $cache/.libtorch-$TORCH_VERSION.lock"
  # Holding the lock, no other run owns a temporary folder: clear what a killed run left.
  rm -rf "$cache/.libtorch-$TORCH_VERSION".tmp.* "$cache/.libtorch-$TORCH_VERSION".stale.*
fi

if is_complete "$dest"; then
  point_link
  say "libtorch $TORCH_VERSION already complete at $dest (skipped)"
  exit 0
fi

if [ -e "$dest" ]; then
  say "$dest is incomplete or from another recipe; rebuilding it"
  stale=$(mktemp -d "$cache/.libtorch-$TORCH_VERSION.stale.XXXXXX")
  mv -T "$dest" "$stale/old" || die "cannot move the incomplete $dest aside"
  rm -rf "$stale"
fi

"$python" -m pip --version >/dev/null 2>&1 ||
  die "'$python -m pip' does not run; install Python 3 with pip (only used to download the pinned wheels)"

work=$(mktemp -d "$cache/.libtorch-$TORCH_VERSION.tmp.XXXXXX") || die "cannot create a temporary folder in $cache"
trap 'rm -rf "$work"' EXIT

# Wheels: fetched into the temporary folder and deleted with it. Keeping them would double the
# cache (553 MB beside 501 MB) to save a ~10 s download that is only needed again when the pin
# changes, and then the old wheels are useless. --no-cache-dir keeps pip from hiding a second
# copy in its own cache.
{
  for i in "${!REQUIREMENTS[@]}"; do
    printf '%s --hash=sha256:%s\n' "${REQUIREMENTS[$i]}" "${WHEELS[$i]#* }"
  done
} >"$work/requirements.txt"

say "downloading ${REQUIREMENTS[*]} (about 553 MB)"
start=$SECONDS
"$python" -m pip download --quiet --no-cache-dir --no-deps --only-binary=:all: --require-hashes \
  --implementation cp --python-version 3.11 \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_25_x86_64 \
  --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
  --dest "$work/wheels" -r "$work/requirements.txt" ||
  die "pip download of ${REQUIREMENTS[*]} failed (needs access to PyPI)"
for entry in "${WHEELS[@]}"; do
  [ -f "$work/wheels/${entry%% *}" ] || die "pip did not produce the expected wheel ${entry%% *}"
done
say "downloaded in $((SECONDS - start)) s; extracting"

out=$work/libtorch
"$python" - "$out" "$work/wheels" "${WHEELS[0]%% *}" "${LIB_MEMBERS[@]}" <<'PY' || die "extracting the wheels failed"
import os, re, shutil, sys, zipfile

out, wheel_dir, torch_wheel, lib_members = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
wanted = {m: os.path.join(out, "lib", os.path.basename(m)) for m in lib_members}
version = None
for wheel in sorted(os.listdir(wheel_dir)):
    with zipfile.ZipFile(os.path.join(wheel_dir, wheel)) as z:
        for info in z.infolist():
            name = info.filename
            if name.startswith("torch/include/") and not info.is_dir():
                target = os.path.join(out, "include", name[len("torch/include/"):])
            elif name in wanted:
                target = wanted.pop(name)
            elif wheel == torch_wheel and name == "torch/version.py":
                match = re.search(r"^__version__ = '([^']+)'", z.read(info).decode(), re.M)
                version = match and match.group(1)
                continue
            else:
                continue
            os.makedirs(os.path.dirname(target), exist_ok=True)
            with z.open(info) as src, open(target, "wb") as dst:
                shutil.copyfileobj(src, dst)
            if target.endswith((".so", ".so.1", ".so.13")):
                os.chmod(target, 0o755)
if wanted:
    sys.exit("members missing from the wheels: " + ", ".join(sorted(wanted)))
if not version:
    sys.exit("no __version__ in torch/version.py")
# torch-sys reads this file and checks the version, like in an official libtorch zip.
with open(os.path.join(out, "build-version"), "w") as f:
    f.write(version + "\n")
PY

case "$(cat "$out/build-version")" in
  "$TORCH_VERSION"+* | "$TORCH_VERSION") ;;
  *) die "the torch wheel says version $(cat "$out/build-version"), expected $TORCH_VERSION" ;;
esac
[ -f "$out/include/torch/csrc/api/include/torch/torch.h" ] || die "headers missing after extraction (no torch/torch.h)"

# The marker goes in last; then the whole folder appears at once.
describe "$out" >"$out/$MARKER_NAME" || die "cannot write the marker"
mv -T "$out" "$dest" || die "cannot move the assembled folder to $dest"
is_complete "$dest" || die "$dest does not match its marker after the move"
point_link
say "libtorch $(cat "$dest/build-version") ready at $dest ($(du -sm "$dest" | cut -f1) MB, $((SECONDS - start)) s); $link -> $dest"
