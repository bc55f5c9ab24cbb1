#!/usr/bin/env bash
# Embree 4 check, for a Debian 12 machine whose system Embree is 3 (`.ci/run` runs it after the
# main test command). It
# 1. downloads Debian 13 (trixie)'s libembree-dev and libembree4-4 and their runtime dependencies
#    (glibc, libstdc++, TBB, ...) from the trixie suite of the machine's own Debian mirror, with a
#    private apt configuration under a temporary folder (the machine's apt state is not touched),
#    and unpacks them with dpkg-deb into target/embree4/trixie;
# 2. builds in target/embree4 (first seeded with a copy of the main build, so that only manylights
#    itself is compiled again) with EMBREE_DIR pointing there and runs the whole
#    `cargo test --release`, every test binary and the `manylights` binary the tests spawn patched
#    with patchelf to run under trixie's own ld-linux-x86-64.so.2 and libraries (interpreter and
#    RPATH; not a cargo runner, under which a test that spawns itself would spawn the loader);
# 3. renders the Cornell box with the Embree 3 build and the Embree 4 build and checks that the
#    EXRs are byte-identical (the EXR writer is deterministic, so equal bytes mean equal pixels).
# Needs patchelf, dpkg-deb and apt-get; no root. Any failure exits non-zero.
set -euo pipefail
cd "$(dirname "$0")/.."
suite=trixie
target=$(realpath -m "${CARGO_TARGET_DIR:-target}") # where the main test command built
target_dir=$target/embree4
root=$target_dir/$suite
say() { echo "embree4-check: $*"; }
die() { echo "embree4-check: $*" >&2; exit 1; }
start=$SECONDS

if [ -f /usr/include/embree4/rtcore.h ]; then
  say "the system's Embree is 4 already: the main test command has tested it; nothing to do"
  exit 0
fi
[ "$(dpkg --print-architecture)" = amd64 ] || die "written for amd64 (x86_64) only"
command -v patchelf >/dev/null || die "needs patchelf: apt-get install -y patchelf"

# --- The machine's own Debian mirror, as its apt sources name it ---------------------------
# Prints "URI KEYRING" for every deb source of the suite $1 (KEYRING: a Signed-By file, or "").
sources_of_suite() {
  local f
  for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
    [ -f "$f" ] || continue
    awk -v want="$1" '
      /^[ \t]*deb[ \t]/ {
        key = ""
        if (match($0, /\[[^]]*\]/)) {
          opts = substr($0, RSTART + 1, RLENGTH - 2)
          if (match(opts, /signed-by=[^ \t]+/)) key = substr(opts, RSTART + 10, RLENGTH - 10)
          sub(/\[[^]]*\]/, "")
        }
        if ($3 == want) print $2, key
      }' "$f"
  done
  for f in /etc/apt/sources.list.d/*.sources; do
    [ -f "$f" ] || continue
    awk -v want="$1" 'BEGIN { RS = ""; FS = "\n" }
      {
        types = uris = suites = key = ""; enabled = "yes"
        for (i = 1; i <= NF; i++) {
          if ($i ~ /^[ \t]*#/ || $i ~ /^[ \t]/) continue  # comments, continuation lines
          n = index($i, ":"); if (n == 0) continue
          k = tolower(substr($i, 1, n - 1)); v = substr($i, n + 1)
          gsub(/^[ \t]+|[ \t]+$/, "", v)
          if (k == "types") types = v; else if (k == "uris") uris = v
          else if (k == "suites") suites = v; else if (k == "signed-by") key = v
          else if (k == "enabled") enabled = tolower(v)
        }
        if (enabled != "no" && (" " types " ") ~ / deb / && (" " suites " ") ~ (" " want " ")) {
          split(uris, u, " "); print u[1], key
        }
      }' "$f"
  done
}
# shellcheck source=/dev/null
codename=$(. /etc/os-release && echo "${VERSION_CODENAME:-}")
read -r mirror keyring < <(sources_of_suite "$codename"; echo) || true
[ -n "$mirror" ] || die "found no apt source for suite '$codename' in /etc/apt/sources.list{,.d}"
case "$keyring" in /*) [ -f "$keyring" ] || keyring= ;; *) keyring= ;; esac
say "$suite from $mirror (the mirror of this machine's $codename)"

# --- A private apt for trixie: lists, cache and downloads under a temporary folder ---------
tmp=$(mktemp -d) # also holds the renders of step 4
trap 'rm -rf "$tmp"' EXIT
chmod 755 "$tmp" # apt downloads as the _apt user when run as root
mkdir -p "$tmp/sources.list.d" "$tmp/preferences.d" "$tmp/state/lists/partial" \
  "$tmp/cache/archives/partial" "$tmp/debs"
echo "deb [${keyring:+signed-by=$keyring }target=Packages] $mirror $suite main" >"$tmp/sources.list"
: >"$tmp/status"
apt_opts=(
  -o "Dir::Etc::SourceList=$tmp/sources.list"
  -o "Dir::Etc::SourceParts=$tmp/sources.list.d"
  -o "Dir::Etc::Preferences=$tmp/preferences"
  -o "Dir::Etc::PreferencesParts=$tmp/preferences.d"
  -o "Dir::State=$tmp/state"
  -o "Dir::State::status=$tmp/status"
  -o "Dir::Cache=$tmp/cache"
)
apt-get "${apt_opts[@]}" -qq update
# The headers and libembree4.so, and libembree4-4 with everything it needs at run time: running
# under trixie's ld.so, every library must be trixie's.
mapfile -t packages < <(apt-cache "${apt_opts[@]}" depends --recurse --no-recommends \
  --no-suggests --no-conflicts --no-breaks --no-replaces --no-enhances libembree4-4 |
  grep -v '^[ <]' | sort -u)
[ ${#packages[@]} -gt 0 ] || die "apt-cache found no libembree4-4 in $suite"
packages+=(libembree-dev)
if [ "$(id -u)" -eq 0 ] && id _apt >/dev/null 2>&1; then chown _apt "$tmp/debs"; fi
(cd "$tmp/debs" && apt-get "${apt_opts[@]}" -qq download "${packages[@]}")
rm -rf "$root"
mkdir -p "$root"
for deb in "$tmp"/debs/*.deb; do
  dpkg-deb -x "$deb" "$root"
  echo "  $(dpkg-deb -f "$deb" Package) $(dpkg-deb -f "$deb" Version)"
done
lib=$root/usr/lib/x86_64-linux-gnu
ld_so=$lib/ld-linux-x86-64.so.2
for f in "$root/usr/include/embree4/rtcore.h" "$lib/libembree4.so.4" "$ld_so"; do
  [ -e "$f" ] || die "the unpacked packages have no $f"
done

# --- Build against Embree 4 and run the whole test suite under trixie's loader -------------
export EMBREE_DIR=$root/usr
bin=$target_dir/release/manylights
# Only manylights itself depends on the Embree found: on a first run, start from a copy (not
# hard links: patchelf below edits in place) of the main build's dependencies instead of
# building them again. cargo's fingerprints hold paths relative to the target directory.
if [ ! -d "$target_dir/release" ] && [ -d "$target/release" ]; then
  mkdir -p "$target_dir"
  cp -a "$target/release" "$target_dir/release"
fi
cargo test --release --target-dir "$target_dir" --no-run
# Every test binary, and the binary the tests spawn (env!("CARGO_BIN_EXE_manylights")), gets
# trixie's interpreter and DT_RPATH (not RUNPATH, so that libembree4's own dependencies are
# trixie's too). patchelf edits in place, so the hard-linked copies cargo runs are patched too;
# their fingerprints do not change, so `cargo test` below runs them as they are.
mapfile -t executables < <(cargo test --release --target-dir "$target_dir" --no-run 2>&1 |
  sed -n 's/^ *Executable .*(\(.*\))$/\1/p')
[ ${#executables[@]} -gt 5 ] || die "found only ${#executables[@]} test binaries"
for exe in "$bin" "${executables[@]}"; do
  patchelf --set-interpreter "$ld_so" --force-rpath --set-rpath "$lib" "$exe"
done
patchelf --print-needed "$bin" | grep -qx 'libembree4.so.4' || die "$bin does not link libembree4.so.4"
# Every library the binary loads must come from the unpacked trixie packages.
loaded=$(LD_TRACE_LOADED_OBJECTS=1 "$bin")
if grep '=>' <<<"$loaded" | grep -v "=> $lib/"; then
  die "$bin loads the libraries above from outside $lib"
fi
cargo test --release --target-dir "$target_dir"

# --- The Cornell box, Embree 3 against Embree 4: the same bytes ----------------------------
unset EMBREE_DIR
# The binary the main `cargo test --release` tested (`cargo build` would build other features of
# the dependencies, without the dev-dependencies', and so rebuild them).
cargo test --release --no-run
bin3=$target/release/manylights
patchelf --print-needed "$bin3" | grep -qx 'libembree3.so.3' || die "$bin3 does not link libembree3.so.3"
render=(render scenes/cornell-box/cornell-box.toml --backend embree --resolution 128x128
  --no-png --no-heatmap --quiet)
for method in brute sampling-recovery; do
  "$bin3" "${render[@]}" --method "$method" --out "$tmp/embree3-$method.exr"
  "$bin" "${render[@]}" --method "$method" --out "$tmp/embree4-$method.exr"
  if ! cmp "$tmp/embree3-$method.exr" "$tmp/embree4-$method.exr"; then
    "$bin3" compare "$tmp/embree4-$method.exr" "$tmp/embree3-$method.exr" || true
    die "the Cornell box ($method) differs between Embree 3 and Embree 4"
  fi
  say "Cornell box, $method: Embree 4 and Embree 3 EXRs are byte-identical"
done
say "passed in $((SECONDS - start)) s"
