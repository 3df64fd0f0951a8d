#!/usr/bin/env bash
# The patched upstream crates under patches/, rebuilt from crates.io and their diffs (docs/development.md).
#
#   scripts/patches.sh check [CRATE...]   the committed tree of each patched crate is, byte for byte, crates.io's
#                                         source of the pinned version plus the diffs its `series` names
#   scripts/patches.sh apply [CRATE...]   rewrite each tree as crates.io's source plus the diffs (after a version
#                                         bump or an edited diff); refuses while the tree has uncommitted edits
#
# A patched crate is a folder patches/CRATE with a `series` file (its PATCH.md says what the diffs change and why):
#   package NAME VERSION   the crates.io package the tree is built from
#   diff FILE              a unified diff (paths a/… b/…, relative to the crate root), applied in the listed order
#   drop PATH              a file or folder of upstream's package that the tree leaves out
# The folder's own files (`PATCH.md`, `series`, the `*.diff` files) sit beside the tree and are not upstream's.
#
# The upstream source comes from cargo itself: a throw-away manifest under target/patches/ depends on
# `NAME = "=VERSION"`, and `cargo metadata` downloads the package from the configured registry and says where it
# unpacked it. Nothing is written outside target/patches/ except, for `apply`, the patched trees.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
work=$root/target/patches

die() {
    echo "patches.sh: $*" >&2
    exit 1
}

mode=${1:-}
case $mode in
    apply | check) shift ;;
    *) die "usage: scripts/patches.sh apply|check [CRATE...]" ;;
esac

crates=()
if [ $# -gt 0 ]; then
    for c in "$@"; do
        [ -f "patches/$c/series" ] || die "patches/$c/series: no such patched crate"
        crates+=("$c")
    done
else
    for s in patches/*/series; do
        [ -f "$s" ] || die "no patches/*/series found"
        c=${s#patches/}
        crates+=("${c%/series}")
    done
fi
command -v cargo >/dev/null || die "cargo is not on PATH"
command -v git >/dev/null || die "git is not on PATH (its \`git apply\` applies the diffs)"
command -v diff >/dev/null || die "diff is not on PATH"

# Parse every series before any work: package, diffs, drops; the diffs in the folder are exactly those named.
declare -A pkg_name pkg_version diffs drops
for c in "${crates[@]}"; do
    series=patches/$c/series
    n=0
    while read -r word arg extra; do
        n=$((n + 1))
        case $word in
            '' | '#'*) continue ;;
            package)
                [ -n "$arg" ] && [ -n "$extra" ] || die "$series:$n: expected \`package NAME VERSION\`"
                pkg_name[$c]=$arg
                pkg_version[$c]=$extra
                ;;
            diff)
                [ -n "$arg" ] && [ -z "$extra" ] || die "$series:$n: expected \`diff FILE\`"
                [[ $arg == *.diff && $arg != */* ]] || die "$series:$n: a diff is a FILE.diff beside series, not '$arg'"
                [ -f "patches/$c/$arg" ] || die "$series:$n: patches/$c/$arg does not exist"
                diffs[$c]+="$arg "
                ;;
            drop)
                [ -n "$arg" ] && [ -z "$extra" ] || die "$series:$n: expected \`drop PATH\`"
                [[ $arg != /* && $arg != *..* ]] || die "$series:$n: '$arg' is not a path inside the crate"
                drops[$c]+="$arg "
                ;;
            *) die "$series:$n: unknown line '$word' (package, diff, drop or # comment)" ;;
        esac
    done <"$series"
    [ -n "${pkg_name[$c]:-}" ] || die "$series: no \`package NAME VERSION\` line"
    for f in "patches/$c"/*.diff; do
        [ -e "$f" ] || continue
        [[ " ${diffs[$c]:-} " == *" ${f##*/} "* ]] || die "$f is not named in $series (a diff nothing applies)"
    done
done

# The upstream sources, through cargo.
mkdir -p "$work/probe/src"
: >"$work/probe/src/lib.rs"
{
    printf '# Written by scripts/patches.sh: fetches the pinned upstream packages of patches/*/series.\n'
    printf '[package]\nname = "focusdrive-patches-probe"\nversion = "0.0.0"\nedition = "2021"\npublish = false\n\n'
    printf '[workspace]\n\n[dependencies]\n'
    for c in "${crates[@]}"; do
        printf '%s = "=%s"\n' "${pkg_name[$c]}" "${pkg_version[$c]}"
    done
} >"$work/probe/Cargo.toml.tmp"
mv "$work/probe/Cargo.toml.tmp" "$work/probe/Cargo.toml"
metadata=$(cargo metadata --quiet --format-version 1 --manifest-path "$work/probe/Cargo.toml") ||
    die "cargo metadata could not fetch the upstream packages (is the registry reachable?)"

status=0
for c in "${crates[@]}"; do
    name=${pkg_name[$c]}
    version=${pkg_version[$c]}
    manifest=$(grep -o "\"manifest_path\":\"[^\"]*/$name-$version/Cargo.toml\"" <<<"$metadata" | head -n 1 |
        sed 's/^"manifest_path":"//; s/"$//') || true
    [ -n "$manifest" ] && [ -f "$manifest" ] || die "cargo metadata names no source of $name $version"
    upstream=$(dirname "$manifest")
    for own in PATCH.md series ${diffs[$c]:-}; do
        [ ! -e "$upstream/$own" ] || die "$name $version has its own '$own'; patches/$c/$own would hide it"
    done

    # Rebuild: upstream's package (less cargo's unpacking marker), the drops, the diffs, then the folder's files.
    built=$work/build/$c
    rm -rf "$built"
    mkdir -p "$built"
    (cd "$upstream" && tar --exclude=./.cargo-ok -cf - .) | (cd "$built" && tar -xf -)
    for d in ${drops[$c]:-}; do
        [ -e "$built/$d" ] || die "patches/$c/series: drop $d: $name $version has no such path"
        rm -rf "${built:?}/$d"
    done
    for d in ${diffs[$c]:-}; do
        # Outside any repository (the ceiling stops git's search), `git apply` is a strict `patch -p1`: no fuzz.
        (cd "$built" && GIT_CEILING_DIRECTORIES=$work/build git apply --whitespace=nowarn "$root/patches/$c/$d") ||
            die "patches/$c/$d does not apply to $name $version"
    done
    for own in PATCH.md series ${diffs[$c]:-}; do
        [ ! -e "patches/$c/$own" ] || cp "patches/$c/$own" "$built/$own"
    done

    listed=${diffs[$c]:-}
    listed=${listed% }
    case $mode in
        check)
            if diff -r -q "$built" "patches/$c" >"$work/$c.differences" 2>&1; then
                echo "patches/$c: the tree is $name $version plus ${listed:-no diffs}"
            else
                status=1
                echo "patches/$c: the tree is not $name $version plus its diffs; these differ:" >&2
                sed "s#$built#(upstream + diffs)#g" "$work/$c.differences" >&2
                echo "  (the tree is what is tested: regenerate the diff that names the file, e.g." \
                    "diff -u --label a/FILE --label b/FILE target/patches/build/$c/FILE patches/$c/FILE," \
                    "or add a diff or a drop to patches/$c/series)" >&2
            fi
            ;;
        apply)
            edited=$(git status --porcelain -- "patches/$c" |
                grep -v -E "^.. patches/$c/(PATCH\.md|series|[^/]*\.diff)\$" || true)
            [ -z "$edited" ] || die "the tree patches/$c has uncommitted changes (apply rewrites it; commit them," \
                "or turn them into a diff first):"$'\n'"$edited"
            find "patches/$c" -mindepth 1 -maxdepth 1 ! -name PATCH.md ! -name series ! -name '*.diff' \
                -exec rm -rf {} +
            (cd "$built" && tar -cf - .) | (cd "patches/$c" && tar -xf -)
            echo "patches/$c: rebuilt as $name $version plus ${listed:-no diffs}"
            ;;
    esac
done
exit $status
