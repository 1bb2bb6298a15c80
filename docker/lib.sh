# Shared by docker/test.sh and docker/slurm/test.sh (sourced, not run).

# install_missing <what needs them> <package>...: apt-get installs the Debian packages that are
# not installed yet (root only; CI runs as root).
install_missing() {
  local who=$1 p
  shift
  local need=()
  for p in "$@"; do
    dpkg-query -W -f '${Status}' "$p" 2> /dev/null | grep -q 'install ok installed' || need+=("$p")
  done
  [ ${#need[@]} -eq 0 ] && return 0
  if [ "$(id -u)" != 0 ]; then
    echo "$who: missing ${need[*]}; installing them needs root" >&2
    return 1
  fi
  echo "$who: installing ${need[*]} (apt-get)"
  DEBIAN_FRONTEND=noninteractive apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}" > /dev/null
}

# on_exit <function>: runs it when the script ends, whether it finishes, fails or gets HUP, INT,
# PIPE or TERM (a signal exits through the EXIT trap; the function runs with them ignored, and
# $? is still the script's exit status when it starts).
on_exit() {
  # shellcheck disable=SC2064
  trap "on_exit_rc=\$?; set +e; trap '' HUP INT PIPE TERM; (exit \$on_exit_rc); $1" EXIT
  trap 'exit 129' HUP
  trap 'exit 130' INT
  trap 'exit 141' PIPE
  trap 'exit 143' TERM
}

# seconds_between <start> <end>: "12.3" from two `date +%s.%N` stamps.
seconds_between() { awk "BEGIN { printf \"%.1f\", $2 - $1 }"; }
