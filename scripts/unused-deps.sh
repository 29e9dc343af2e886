#!/usr/bin/env bash
# Fails naming every dependency a crate declares but whose name none of its sources
# mentions (`name::`, `use name`, `extern crate name`): a dependency that is not used
# only costs build time. Normal dependencies are looked for in src/ and build.rs, dev
# dependencies in every source of the crate.
set -euo pipefail
cd "$(dirname "$0")/.."
status=0
for manifest in crates/*/Cargo.toml; do
  crate=$(dirname "$manifest")
  section=""
  while IFS= read -r line; do
    case "$line" in
      "["*) section="$line"; continue ;;
    esac
    case "$section" in
      "[dependencies]") places="$crate/src" ;;
      "[dev-dependencies]") places="$crate" ;;
      *) continue ;;
    esac
    name=$(printf '%s\n' "$line" | sed -nE 's/^([A-Za-z0-9_-]+)(\.workspace)? *=.*/\1/p')
    [ -n "$name" ] || continue
    ident=${name//-/_}
    [ -f "$crate/build.rs" ] && places="$places $crate/build.rs"
    # shellcheck disable=SC2086
    if ! grep -rqE "(\b${ident}::|use ${ident}\b|extern crate ${ident}\b|\b${ident}!)" $places --include='*.rs' 2>/dev/null; then
      echo "$manifest: $name (${section}) is declared but not used" >&2
      status=1
    fi
  done < "$manifest"
done
exit $status
