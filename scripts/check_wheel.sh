#!/usr/bin/env bash
# The packaging check (CI runs it; issue 15): what a user gets from an sdist and a wheel.
#
# From a clean clone of the committed HEAD (never the working tree's build/ or .venv), in a venv
# holding only `build`: `python -m build` makes the sdist and then the wheel from that sdist in an
# isolated environment, so a file the build needs but the sdist lacks fails here. The build venv is
# deleted; the wheel goes into a fresh venv, and its commands run from an empty directory.
# Fails on: a tracked file missing from the sdist (other than sdist.exclude's docs/ and .ci/), a
# RUNPATH in the wheel that is not relative to the file ($ORIGIN), a build-tree path written into
# the wheel, a dependency missing from the wheel's metadata, a command that does not run.
#
#   bash scripts/check_wheel.sh           # the wheel (what CI runs)
#   bash scripts/check_wheel.sh --all     # and `pip install <sdist>`, `pip install git+file://<clone>`
#                                         # each into its own fresh venv (two more full builds)
# PYTHON picks the interpreter (default python3); CMAKE_BUILD_PARALLEL_LEVEL defaults to 2.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
py="${PYTHON:-python3}"
all=0
case "${1:-}" in
  --all) all=1 ;;
  "") ;;
  *) echo "check_wheel: unknown argument '$1' (expected --all or nothing)" >&2; exit 2 ;;
esac
export CMAKE_BUILD_PARALLEL_LEVEL="${CMAKE_BUILD_PARALLEL_LEVEL:-2}"
work="$(mktemp -d "${TMPDIR:-/tmp}/holdsite-wheel.XXXXXX")"
trap 'rm -rf "$work"' EXIT
say() { echo "check_wheel: $*"; }
fail() { echo "check_wheel: FAIL: $*" >&2; exit 1; }
logged() {  # logged LOG CMD...: run quietly, show the log's tail on failure
  local log="$1"; shift
  "$@" >"$log" 2>&1 || { tail -40 "$log" >&2; fail "$* (log above)"; }
}

git clone -q --no-local "$repo" "$work/src"
say "clean clone of $(git -C "$work/src" log -1 --format='%h %s' | cut -c1-70)"

"$py" -m venv "$work/build-venv"
logged "$work/pip-build.log" "$work/build-venv/bin/python" -m pip install -q build
t0=$SECONDS
logged "$work/build.log" "$work/build-venv/bin/python" -m build --outdir "$work/dist" "$work/src"
say "python -m build (sdist, then the wheel from it): $((SECONDS - t0)) s"
rm -rf "$work/build-venv"
sdist=$(ls "$work"/dist/*.tar.gz)
wheel=$(ls "$work"/dist/*.whl)
say "built $(basename "$sdist") $(basename "$wheel")"

# The sdist: every tracked file but the excluded docs and CI glue.
top="$(basename "$sdist" .tar.gz)"
tar -tzf "$sdist" | sed "s|^$top/||" | sort >"$work/sdist.txt"
git -C "$work/src" ls-files | grep -v -E '^(docs|\.ci)/' | sort >"$work/tracked.txt"
missing=$(comm -13 "$work/sdist.txt" "$work/tracked.txt")
[ -z "$missing" ] || fail "tracked files missing from the sdist: $(echo $missing | head -c 600)"
say "sdist: $(wc -l <"$work/tracked.txt") tracked files present"

# The wheel: metadata, RUNPATHs, no build paths.
mkdir "$work/whl"
(cd "$work/whl" && "$py" -m zipfile -e "$wheel" .)
meta=$(ls "$work"/whl/*.dist-info/METADATA)
for dep in numpy matplotlib tqdm lcm; do
  grep -q -E "^Requires-Dist: $dep\b" "$meta" || fail "the wheel does not require $dep"
done
elves=0
while IFS= read -r f; do
  readelf -h "$f" >/dev/null 2>&1 || continue
  elves=$((elves + 1))
  rp=$(readelf -d "$f" | sed -n -E 's/.*\((RUNPATH|RPATH)\).*\[(.*)\]/\2/p')
  IFS=: read -r -a entries <<<"$rp"
  for e in "${entries[@]}"; do
    case "$e" in '$ORIGIN'|'$ORIGIN/'*) ;; *) fail "${f#"$work/whl/"}: RUNPATH entry '$e' is not \$ORIGIN-relative" ;; esac
  done
  say "  ${f#"$work/whl/"}: RUNPATH ${rp:-(none)}"
done < <(find "$work/whl" -type f ! -name '*.py' ! -name '*.pyc')
((elves >= 3)) || fail "expected _core and the two daemons in the wheel, found $elves ELF files"
# Build trees were under $work (the clone) and python -m build's temporary directories.
if grep -r -l -a -E "$work|build-via-sdist-|build-env-|pip-build-env-" "$work/whl" >"$work/paths.txt"; then
  fail "build paths written into: $(tr '\n' ' ' <"$work/paths.txt")"
fi

exercise() {  # exercise VENV: the installed commands, from an empty directory
  local v="$1" d
  d="$(mktemp -d "$work/run.XXXXXX")"
  (
    cd "$d"
    "$v/bin/holdsited" --version
    "$v/bin/holdsite-sim" --version
    "$v/bin/holdsite" render --seed 3 --parts connecting_rod:3 bin.png
    "$v/bin/holdsite" detect --json bin.png >detect.json
    "$v/bin/python" -c 'import json, sys; d = json.load(open("detect.json")); n = len(d["holdsites"]); print(f"detect: {n} holdsites"); sys.exit(n == 0)'
    "$v/bin/holdsite" run --parts connecting_rod:3 --out run --quiet
    "$v/bin/python" -c 'import json, sys; s = json.load(open("run/summary.json")); print("run: summary.json", sorted(s)[:6]); sys.exit(not s)'
    # The daemons as processes, found through the package (holdsite run --processes), on a port
    # of this check's own so no other session's traffic mixes in.
    "$v/bin/holdsite" run --processes --parts connecting_rod:3 --out run-p --quiet \
      --lcm-url "udpm://239.255.76.67:$((20000 + $$ % 20000))?ttl=0"
    test -s run-p/summary.json
  ) >"$d.log" 2>&1 || { tail -40 "$d.log" >&2; fail "the commands of $v (log above)"; }
  sed 's/^/check_wheel:   /' "$d.log" | grep -v -E '^check_wheel:   *$' | head -12
}

"$py" -m venv "$work/run-venv"
t0=$SECONDS
logged "$work/pip-wheel.log" "$work/run-venv/bin/python" -m pip install -q "$wheel"
say "pip install <wheel> into a fresh venv: $((SECONDS - t0)) s"
exercise "$work/run-venv"
rm -rf "$work/run-venv"

if ((all)); then
  "$py" -m venv "$work/sdist-venv"
  t0=$SECONDS
  logged "$work/pip-sdist.log" "$work/sdist-venv/bin/python" -m pip install -q "$sdist"
  say "pip install <sdist> into a fresh venv: $((SECONDS - t0)) s"
  exercise "$work/sdist-venv"
  rm -rf "$work/sdist-venv"

  "$py" -m venv "$work/git-venv"
  t0=$SECONDS
  logged "$work/pip-git.log" "$work/git-venv/bin/python" -m pip install -q "git+file://$work/src"
  say "pip install git+file://<clone> into a fresh venv: $((SECONDS - t0)) s"
  exercise "$work/git-venv"
fi
say "ok"
