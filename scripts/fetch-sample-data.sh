#!/usr/bin/env bash
# Fetches two real flow datasets from Debian's archive and converts them into OpenVDB
# files for the scenes scenes/disk.json and scenes/grads.json (docs/sample-data.md):
#
#   data/disk.vdb   ParaView's rotating-disk reactor CFD solution (disk_out_ref.ex2,
#                   shipped in the mayavi2 package), resampled with VTK:
#                   Vec3SGrid "V" + FloatGrid "mask" + FloatGrid "Temp".
#   data/grads.vdb  GrADS's example model output (model.ctl/model.dat, grads package),
#                   first time step: Vec3SGrid "wind" = raw (U, V, 0), undefined
#                   value -2.56e33 kept, + FloatGrid "mask".
#
# Idempotent: installs only missing packages, downloads only missing sources, and
# converts only where an output is missing or older than its inputs or converter
# (--force converts again). The .deb files are downloaded with `apt-get download`
# into a temporary folder and never installed; everything lands under data/, which
# is git-ignored. Needs root (or sudo) only to install packages.
set -euo pipefail
shopt -s inherit_errexit
cd "$(dirname "$0")/.."

force=0
for a in "$@"; do
  case "$a" in
    --force) force=1 ;;
    -h|--help) sed -n '2,/^set /{/^#/p}' "$0"; exit 0 ;;
    *) echo "fetch-sample-data: unknown argument $a (use --force or --help)" >&2; exit 2 ;;
  esac
done

# Debian's interpreter: the python3 first on PATH may be another one without
# Debian's dist-packages (vtk, pyopenvdb).
PY=/usr/bin/python3
export PYTHONDONTWRITEBYTECODE=1  # no __pycache__ in scripts/sample-data/
HELPERS=scripts/sample-data
DATA=data
SRC=$DATA/src
mkdir -p "$SRC"

log() { echo "fetch-sample-data: $*"; }

sudo=""
if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
apt_updated=0
apt_update() {
  if [ $apt_updated -eq 0 ]; then
    $sudo apt-get -o DPkg::Lock::Timeout=600 update -qq
    apt_updated=1
  fi
}

# 1. Packages the conversion needs.
packages=(python3-vtk9 python3-openvdb python3-numpy)
missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -gt 0 ]; then
  if [ -n "$sudo" ] && ! command -v sudo >/dev/null; then
    echo "fetch-sample-data: need root or sudo to install: ${missing[*]}" >&2
    exit 1
  fi
  log "installing ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt_update
  $sudo apt-get -o DPkg::Lock::Timeout=600 install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
else
  log "packages present: ${packages[*]}"
fi
[ -x "$PY" ] || { echo "fetch-sample-data: $PY not found" >&2; exit 1; }

# Downloads PKG's .deb into a fresh temporary folder (not installing it) and
# extracts it under $tmp/root; prints $tmp. The caller removes it.
download_deb() {
  local pkg=$1 tmp
  tmp=$(mktemp -d "${TMPDIR:-/tmp}/vlic-sample-XXXXXX")
  # As root, apt downloads as the _apt user: let it write there.
  if [ "$(id -u)" -eq 0 ] && id _apt >/dev/null 2>&1; then chown _apt "$tmp"; fi
  if ! (cd "$tmp" && apt-get download -qq "$pkg" >/dev/null 2>&1); then
    apt_update
    (cd "$tmp" && apt-get download -qq "$pkg" >&2)
  fi
  mkdir "$tmp/root"
  dpkg-deb -x "$tmp"/"${pkg}"_*.deb "$tmp/root" >&2
  echo "$tmp"
}

# 2. Dataset A source: disk_out_ref.ex2 from mayavi2's .deb.
disk_src=$SRC/disk_out_ref.ex2
if [ ! -s "$disk_src" ]; then
  log "downloading mayavi2 (apt-get download, not installed) for disk_out_ref.ex2"
  tmp=$(download_deb mayavi2)
  found=$(find "$tmp/root" -type f -name disk_out_ref.ex2 | head -n 1)
  if [ -z "$found" ]; then
    rm -rf "$tmp"
    echo "fetch-sample-data: disk_out_ref.ex2 not found in mayavi2's package" >&2
    exit 1
  fi
  log "found ${found#"$tmp/root"} ($(stat -c %s "$found") bytes)"
  cp "$found" "$disk_src.tmp" && mv "$disk_src.tmp" "$disk_src"
  deb=$(basename "$tmp"/mayavi2_*.deb)
  echo "$deb ${found#"$tmp/root"}" > "$SRC/disk_out_ref.origin"
  rm -rf "$tmp"
else
  log "have $disk_src"
fi

# 3. Dataset B source: model.ctl + its data file from grads' .deb.
grads_dir=$SRC/grads
if [ ! -s "$grads_dir/model.ctl" ] || [ ! -s "$grads_dir/model.dat" ]; then
  log "downloading grads (apt-get download, not installed) for model.ctl/model.dat"
  tmp=$(download_deb grads)
  ctl=$(find "$tmp/root" -type f \( -name model.ctl -o -name model.ctl.gz \) | head -n 1)
  if [ -z "$ctl" ]; then
    rm -rf "$tmp"
    echo "fetch-sample-data: model.ctl not found in grads' package" >&2
    exit 1
  fi
  case "$ctl" in *.gz) gunzip -f "$ctl"; ctl=${ctl%.gz} ;; esac
  dir=$(dirname "$ctl")
  if [ ! -f "$dir/model.dat" ]; then
    for z in "$dir/model.dat.gz" "$dir/model.dat.bz2" "$dir/model.dat.xz"; do
      [ -f "$z" ] || continue
      case "$z" in
        *.gz) gunzip -f "$z" ;;
        *.bz2) bunzip2 -f "$z" ;;
        *.xz) unxz -f "$z" ;;
      esac
    done
  fi
  if [ ! -f "$dir/model.dat" ]; then
    rm -rf "$tmp"
    echo "fetch-sample-data: model.dat not found beside ${ctl#"$tmp/root"}" >&2
    exit 1
  fi
  log "found ${ctl#"$tmp/root"} and model.dat ($(stat -c %s "$dir/model.dat") bytes)"
  mkdir -p "$grads_dir.tmp"
  cp "$ctl" "$dir/model.dat" "$grads_dir.tmp/"
  rm -rf "$grads_dir" && mv "$grads_dir.tmp" "$grads_dir"
  deb=$(basename "$tmp"/grads_*.deb)
  echo "$deb ${ctl#"$tmp/root"}" > "$SRC/grads.origin"
  rm -rf "$tmp"
else
  log "have $grads_dir/model.ctl and model.dat"
fi

# Converts when OUT is missing or older than any of the given inputs.
stale() {
  local out=$1; shift
  [ $force -eq 1 ] && return 0
  [ -s "$out" ] || return 0
  local f
  for f in "$@"; do [ "$f" -nt "$out" ] && return 0; done
  return 1
}

written=()
convert() {
  local name=$1 out=$2 script=$3 input=$4; shift 4
  local summary=$DATA/$name.summary.txt
  if stale "$out" "$script" "$HELPERS/vdb_common.py" "$@" "$input"; then
    log "converting $name -> $out"
    "$PY" "$script" "$input" "$out" | tee "$summary.tmp"
    mv "$summary.tmp" "$summary"
    written+=("$out" "$summary")
  else
    log "$out is up to date (--force converts again); its summary:"
    cat "$summary" 2>/dev/null || true
  fi
}

# 4. Conversions.
convert disk "$DATA/disk.vdb" "$HELPERS/convert_disk.py" "$disk_src"
convert grads "$DATA/grads.vdb" "$HELPERS/convert_grads.py" "$grads_dir/model.ctl" \
  "$HELPERS/grads_ctl.py" "$grads_dir/model.dat"

if [ ${#written[@]} -gt 0 ]; then
  log "wrote: ${written[*]}"
else
  log "nothing to do: $DATA/disk.vdb and $DATA/grads.vdb are up to date"
fi
log "files: $(stat -c '%n (%s bytes)' "$DATA/disk.vdb" "$DATA/grads.vdb" | paste -sd ' ')"
log "bake the scenes with:"
echo "  build/bin/vlic-server bake scenes/disk.json"
echo "  build/bin/vlic-server bake scenes/grads.json"
